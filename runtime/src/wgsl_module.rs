//! Assembly of a kernel's complete WGSL module from the body that `#[kernel]` generated:
//! the dimension prelude, the SPH kernel function library, the `#[func]` helpers, the
//! bindings (explicit, in a fixed order) and the entry point. Deterministic byte for byte.
//!
//! Naming contract with the macro: the uniform struct is `params` with the particle count
//! `n` and one member `p_<name>` per `Param`; a buffer parameter is the global `f_<name>`;
//! neighbour set k binds `nb_off_<k>` and `nb_list_<k>`; a reduction writes `reduce_out[i]`;
//! the signed distance primitives are `sdf_prims` and the values of distance grids `sdf_grid`.

use crate::kernel_meta::{ElemType, KernelMeta, ParamKind};
use crate::sph_kernel::SphKernelKind;
use std::fmt::Write;

/// Threads per workgroup of every generated kernel.
pub const WORKGROUP_SIZE: u32 = 64;

/// What a binding slot holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingRole {
    /// The uniform parameter block (always binding 0).
    Params,
    /// The buffer of kernel parameter `k`.
    Arg(usize),
    /// Offsets of neighbour set `k`.
    NeighborOffsets(usize),
    /// Indices of neighbour set `k`.
    NeighborList(usize),
    /// The signed distance primitives.
    Sdf,
    /// The values of the distance-grid primitives (`sdf_grid`, f32).
    SdfGrid,
    /// One value per particle, reduced by the backend afterwards.
    ReduceOut,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BindingSlot {
    pub binding: u32,
    pub role: BindingRole,
    /// `var<uniform>` (only the parameter block).
    pub uniform: bool,
    /// `var<storage, read>` as opposed to `read_write`.
    pub read_only: bool,
}

/// The bindings of a kernel, in binding order.
pub fn bindings(meta: &KernelMeta) -> Vec<BindingSlot> {
    let mut out = vec![BindingSlot {
        binding: 0,
        role: BindingRole::Params,
        uniform: true,
        read_only: true,
    }];
    let mut push = |role, read_only| {
        let binding = out.len() as u32;
        out.push(BindingSlot {
            binding,
            role,
            uniform: false,
            read_only,
        })
    };
    for (k, p) in meta.params.iter().enumerate() {
        if p.kind.is_buffer() {
            push(BindingRole::Arg(k), !p.kind.writes());
        }
    }
    for k in 0..meta.neighbor_sets.len() {
        push(BindingRole::NeighborOffsets(k), true);
        push(BindingRole::NeighborList(k), true);
    }
    if meta.uses_sdf {
        push(BindingRole::Sdf, true);
        push(BindingRole::SdfGrid, true);
    }
    if meta.reduce.is_some() {
        push(BindingRole::ReduceOut, false);
    }
    out
}

/// One member of the uniform parameter block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UniformMember {
    /// `None` for the particle count `n`, `Some(k)` for kernel parameter `k`.
    pub param: Option<usize>,
    pub ty: ElemType,
    pub offset: u32,
}

/// Layout of the uniform parameter block under WGSL's uniform address-space rules.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UniformLayout {
    pub members: Vec<UniformMember>,
    /// Size in bytes, a multiple of 16.
    pub size: u32,
}

fn align_size(ty: ElemType, dim: u32) -> (u32, u32) {
    match (ty, dim) {
        (ElemType::Vec, 2) => (8, 8),
        (ElemType::Vec, _) => (16, 12),
        _ => (4, 4),
    }
}

pub fn uniform_layout(meta: &KernelMeta, dim: u32) -> UniformLayout {
    let mut members = vec![UniformMember {
        param: None,
        ty: ElemType::U32,
        offset: 0,
    }];
    let mut end = 4u32;
    for (k, p) in meta.params.iter().enumerate() {
        if p.kind == ParamKind::Param {
            let (align, size) = align_size(p.ty, dim);
            let offset = end.div_ceil(align) * align;
            members.push(UniformMember {
                param: Some(k),
                ty: p.ty,
                offset,
            });
            end = offset + size;
        }
    }
    UniformLayout {
        members,
        size: end.div_ceil(16) * 16,
    }
}

/// The WGSL spelling of an element type (`Vec` is an alias set by the prelude).
pub fn wgsl_type(ty: ElemType) -> &'static str {
    match ty {
        ElemType::Real => "f32",
        ElemType::Vec => "Vec",
        ElemType::U32 => "u32",
        ElemType::I32 => "i32",
    }
}

/// The dimension prelude: the `Vec` alias, `DIM` and the vector helpers of the DSL.
pub fn prelude(dim: u32) -> String {
    let d = if dim == 2 { 2 } else { 3 };
    format!(
        "alias Vec = vec{d}<f32>;\n\
         const DIM: u32 = {d}u;\n\
         const PI: f32 = 3.14159265358979;\n\
         fn vec_zero() -> Vec {{ return Vec(0.0); }}\n\
         fn length_squared(v: Vec) -> f32 {{ return dot(v, v); }}\n\
         fn normalize_safe(v: Vec) -> Vec {{ let l = length(v); if (l > 0.0) {{ return v / l; }} return vec_zero(); }}\n\
         fn min_image(r: Vec, period: Vec) -> Vec {{ return select(r, r - period * floor(r / period + 0.5), period > Vec(0.0)); }}\n\
         fn component(v: Vec, k: u32) -> f32 {{ if (k < DIM) {{ return v[k]; }} return 0.0; }}\n"
    )
}

/// The complete WGSL module of `meta` for dimension `dim` and SPH kernel function `sph`.
pub fn assemble(meta: &KernelMeta, dim: u32, sph: SphKernelKind) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// adasph kernel `{}` ({}-D), generated from {}",
        meta.name, dim, meta.source
    );
    s.push_str(&prelude(dim));
    s.push_str(&crate::sph_kernel::wgsl_library(sph, dim));
    if meta.uses_sdf {
        s.push_str(crate::sdf::WGSL_LIBRARY);
    }
    for f in meta.all_funcs() {
        s.push_str(f.wgsl);
        s.push('\n');
    }
    let layout = uniform_layout(meta, dim);
    s.push_str("struct Params {\n    n: u32,\n");
    for m in &layout.members[1..] {
        let k = m.param.expect("only the count has no parameter");
        let _ = writeln!(s, "    p_{}: {},", meta.params[k].name, wgsl_type(m.ty));
    }
    s.push_str("}\n");
    for b in bindings(meta) {
        let decl = match b.role {
            BindingRole::Params => "var<uniform> params: Params".to_string(),
            BindingRole::Arg(k) => {
                let p = &meta.params[k];
                let access = if b.read_only { "read" } else { "read_write" };
                format!("var<storage, {access}> f_{}: array<{}>", p.name, wgsl_type(p.ty))
            }
            BindingRole::NeighborOffsets(k) => format!("var<storage, read> nb_off_{k}: array<u32>"),
            BindingRole::NeighborList(k) => format!("var<storage, read> nb_list_{k}: array<u32>"),
            BindingRole::Sdf => "var<storage, read> sdf_prims: array<SdfPrim>".to_string(),
            BindingRole::SdfGrid => "var<storage, read> sdf_grid: array<f32>".to_string(),
            BindingRole::ReduceOut => {
                let ty = meta.reduce.map(|r| r.ty).unwrap_or(ElemType::Real);
                format!("var<storage, read_write> reduce_out: array<{}>", wgsl_type(ty))
            }
        };
        let _ = writeln!(s, "@group(0) @binding({}) {decl};", b.binding);
    }
    let _ = writeln!(
        s,
        "@compute @workgroup_size({WORKGROUP_SIZE})\n\
         fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {{\n    \
         let i: u32 = gid.x + gid.y * nwg.x * {WORKGROUP_SIZE}u;\n    \
         if (i >= params.n) {{ return; }}"
    );
    s.push_str(meta.wgsl_body);
    s.push_str("}\n");
    s
}
