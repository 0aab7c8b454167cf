//! Every generated shader: an insta snapshot of its WGSL (tests/tests/snapshots/), naga
//! validation, translation to SPIR-V, MSL, HLSL and GLSL, deterministic text, and the
//! bindings and uniform layout that naga reflects equal to the ones the runtime binds by.
//!
//! New or changed snapshots: `INSTA_UPDATE=always cargo test --release -p adasph-tests --test
//! shaders`, then read every diff (`git diff tests/tests/snapshots`) before committing. CI
//! (`CI=true`) never writes snapshots and fails on a missing or different one.

use adasph_backends::shader_translate::{translate, validate};
use adasph_runtime::wgsl_module::{self, BindingRole, assemble, uniform_layout};
use adasph_runtime::{ElemType, KernelMeta, SphKernelKind};
use adasph_tests::{all_kernels, kernel_named, kernels_declared_in, workspace_path};
use naga::{AddressSpace, ArraySize, ScalarKind, StorageAccess, TypeInner, VectorSize};

const DIMS: [u32; 2] = [2, 3];
const SPH_KINDS: [SphKernelKind; 2] = [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline];

/// The SPIR-V magic number (first word of every module).
const SPIRV_MAGIC: u32 = 0x0723_0203;

#[test]
fn registry_lists_every_kernel_declared_in_solvers() {
    let declared = kernels_declared_in(&workspace_path("solvers"), "adasph_solvers");
    assert!(
        declared.len() >= 8,
        "the source scan found only {declared:?}: is the `#[kernel]` pattern still recognised?"
    );
    let mut registered: Vec<String> = all_kernels().iter().map(|k| k.source.to_string()).collect();
    registered.sort();
    let mut unique = registered.clone();
    unique.dedup();
    assert_eq!(
        unique, registered,
        "a kernel is listed twice in adasph_tests::all_kernels"
    );
    let missing: Vec<&String> = declared.iter().filter(|d| !registered.contains(d)).collect();
    let stale: Vec<&String> = registered.iter().filter(|r| !declared.contains(r)).collect();
    assert!(
        missing.is_empty() && stale.is_empty(),
        "adasph_tests::all_kernels (tests/src/lib.rs) is out of date:\n  declared in solvers/src but not registered: \
         {missing:?}\n  registered but not declared in solvers/src: {stale:?}"
    );
}

#[test]
fn kernel_scan_reads_attributes_not_comments() {
    // The scanner behind the registry check, on a crate made up here.
    let dir = std::env::temp_dir().join(format!("adasph_kernel_scan_{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("inner")).unwrap();
    std::fs::write(
        src.join("lib.rs"),
        "//! Mentions `#[kernel]` in a doc comment.\npub mod inner;\n/// A kernel.\n#[kernel]\npub fn top(x: Field<Real>) {}\n",
    )
    .unwrap();
    std::fs::write(
        src.join("inner").join("mod.rs"),
        "pub mod leaf;\n#[kernel(reduce = max)]\n/// doc after the attribute\n#[allow(unused)]\npub fn biggest(\n    h: Field<Real>,\n) -> Real { h[i] }\n",
    )
    .unwrap();
    std::fs::write(
        src.join("inner").join("leaf.rs"),
        "// #[kernel] in a comment\n#[adasph_runtime::kernel]\nfn private_one(a: Out<u32>) {}\n#[func]\npub fn helper(v: u32) -> u32 { v }\n",
    )
    .unwrap();
    let found = kernels_declared_in(&dir, "fake");
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(
        found,
        vec!["fake::inner::biggest", "fake::inner::leaf::private_one", "fake::top"]
    );
}

#[test]
fn wgsl_snapshots() {
    for k in all_kernels() {
        for dim in DIMS {
            let wgsl = assemble(k, dim, SphKernelKind::default());
            assert!(wgsl.contains("@compute"), "{}: no compute entry point", k.name);
            insta::assert_snapshot!(format!("{}_{}d", k.name, dim), wgsl);
        }
    }
}

#[test]
fn every_snapshot_belongs_to_a_kernel() {
    // A kernel that was renamed or removed leaves its snapshots behind: they must go too.
    let dir = workspace_path("tests/tests/snapshots");
    let expected: Vec<String> = all_kernels()
        .iter()
        .flat_map(|k| DIMS.map(|d| format!("shaders__{}_{}d.snap", k.name, d)))
        .collect();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if name.starts_with("shaders__") && name.ends_with(".snap") {
            assert!(
                expected.contains(&name),
                "{}/{name} belongs to no kernel of the registry",
                dir.display()
            );
        }
    }
}

#[test]
fn wgsl_is_deterministic() {
    for k in all_kernels() {
        for dim in DIMS {
            for sph in SPH_KINDS {
                let a = assemble(k, dim, sph);
                let b = assemble(k, dim, sph);
                assert_eq!(
                    a.as_bytes(),
                    b.as_bytes(),
                    "{} {dim}-D {sph:?}: two assemblies differ",
                    k.name
                );
            }
        }
    }
}

#[test]
fn wgsl_validates_and_translates_to_every_target() {
    let mut checked = 0;
    for k in all_kernels() {
        for dim in DIMS {
            for sph in SPH_KINDS {
                let wgsl = assemble(k, dim, sph);
                let what = format!("{} {dim}-D {sph:?}", k.name);
                if let Err(e) = validate(&wgsl) {
                    panic!("{what}: {e}\n--- WGSL ---\n{wgsl}");
                }
                let t = translate(&wgsl).unwrap_or_else(|e| panic!("{what}: {e}"));
                assert!(t.spirv.len() > 5, "{what}: empty SPIR-V");
                assert_eq!(t.spirv[0], SPIRV_MAGIC, "{what}: SPIR-V magic number");
                assert!(!t.msl.trim().is_empty(), "{what}: empty MSL");
                assert!(t.msl.contains("kernel"), "{what}: MSL without a kernel function");
                assert!(!t.hlsl.trim().is_empty(), "{what}: empty HLSL");
                assert!(t.hlsl.contains("numthreads"), "{what}: HLSL without [numthreads]");
                assert!(!t.glsl.trim().is_empty(), "{what}: empty GLSL");
                assert!(t.glsl.starts_with("#version 450"), "{what}: GLSL without #version 450");
                assert!(t.glsl.contains("local_size_x = 64"), "{what}: GLSL workgroup size");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, all_kernels().len() * 4);
}

/// The WGSL a parameter's storage array holds, as naga's type.
fn expect_elem(ty: ElemType, dim: u32) -> (Option<VectorSize>, ScalarKind) {
    match ty {
        ElemType::Real => (None, ScalarKind::Float),
        ElemType::Vec => (
            Some(if dim == 2 { VectorSize::Bi } else { VectorSize::Tri }),
            ScalarKind::Float,
        ),
        ElemType::U32 => (None, ScalarKind::Uint),
        ElemType::I32 => (None, ScalarKind::Sint),
    }
}

fn elem_of(module: &naga::Module, inner: &TypeInner) -> (Option<VectorSize>, ScalarKind) {
    match inner {
        TypeInner::Scalar(s) => {
            assert_eq!(s.width, 4);
            (None, s.kind)
        }
        TypeInner::Vector { size, scalar } => {
            assert_eq!(scalar.width, 4);
            (Some(*size), scalar.kind)
        }
        TypeInner::Array { base, .. } => elem_of(module, &module.types[*base].inner),
        other => panic!("unexpected element type {other:?}"),
    }
}

/// naga's reflection of the module equals the runtime's binding table and uniform layout,
/// which the GPU backend builds its bind groups and uniform blocks from.
fn check_reflection(k: &KernelMeta, dim: u32) {
    let what = format!("{} {dim}-D", k.name);
    let wgsl = assemble(k, dim, SphKernelKind::default());
    let (module, _) = validate(&wgsl).unwrap_or_else(|e| panic!("{what}: {e}"));

    // The uniform block: member names and offsets, and the size the backend allocates.
    let layout = uniform_layout(k, dim);
    let (_, params) = module
        .types
        .iter()
        .find(|(_, t)| t.name.as_deref() == Some("Params"))
        .unwrap_or_else(|| panic!("{what}: no struct Params"));
    let TypeInner::Struct { members, span } = &params.inner else {
        panic!("{what}: Params is not a struct");
    };
    let reflected: Vec<(String, u32)> = members.iter().map(|m| (m.name.clone().unwrap(), m.offset)).collect();
    let expected: Vec<(String, u32)> = layout
        .members
        .iter()
        .map(|m| match m.param {
            None => ("n".to_string(), m.offset),
            Some(p) => (format!("p_{}", k.params[p].name), m.offset),
        })
        .collect();
    assert_eq!(reflected, expected, "{what}: uniform member offsets (naga, runtime)");
    for (m, u) in members.iter().zip(&layout.members) {
        assert_eq!(
            elem_of(&module, &module.types[m.ty].inner),
            expect_elem(u.ty, dim),
            "{what}: type of uniform member {:?}",
            m.name
        );
    }
    assert_eq!(
        layout.size,
        span.div_ceil(16) * 16,
        "{what}: uniform block size (naga span {span})"
    );

    // The bindings: number, address space, access and element type, in the runtime's order.
    let mut globals: Vec<(u32, &naga::GlobalVariable)> = module
        .global_variables
        .iter()
        .filter_map(|(_, g)| g.binding.as_ref().map(|b| (b, g)))
        .map(|(b, g)| {
            assert_eq!(b.group, 0, "{what}: {:?} in group {}", g.name, b.group);
            (b.binding, g)
        })
        .collect();
    globals.sort_by_key(|(b, _)| *b);
    let slots = wgsl_module::bindings(k);
    assert_eq!(globals.len(), slots.len(), "{what}: number of bindings");
    for ((binding, g), slot) in globals.iter().zip(&slots) {
        let name = g.name.clone().unwrap_or_default();
        assert_eq!(*binding, slot.binding, "{what}: binding of {name}");
        let (want_name, want_elem) = match slot.role {
            BindingRole::Params => ("params".to_string(), None),
            BindingRole::Arg(p) => (
                format!("f_{}", k.params[p].name),
                Some(expect_elem(k.params[p].ty, dim)),
            ),
            BindingRole::NeighborOffsets(s) => (format!("nb_off_{s}"), Some((None, ScalarKind::Uint))),
            BindingRole::NeighborList(s) => (format!("nb_list_{s}"), Some((None, ScalarKind::Uint))),
            BindingRole::Sdf => ("sdf_prims".to_string(), None),
            BindingRole::SdfGrid => ("sdf_grid".to_string(), Some((None, ScalarKind::Float))),
            BindingRole::ReduceOut => (
                "reduce_out".to_string(),
                Some(expect_elem(k.reduce.expect("a reduction").ty, dim)),
            ),
        };
        assert_eq!(name, want_name, "{what}: binding {binding}");
        match g.space {
            AddressSpace::Uniform => assert!(slot.uniform, "{what}: {name} is uniform in WGSL only"),
            AddressSpace::Storage { access } => {
                assert!(
                    !slot.uniform,
                    "{what}: {name} is storage in WGSL, uniform in the runtime"
                );
                assert_eq!(
                    !access.contains(StorageAccess::STORE),
                    slot.read_only,
                    "{what}: access of {name}"
                );
            }
            other => panic!("{what}: {name} in address space {other:?}"),
        }
        if let Some(elem) = want_elem {
            let inner = &module.types[g.ty].inner;
            assert!(
                matches!(
                    inner,
                    TypeInner::Array {
                        size: ArraySize::Dynamic,
                        ..
                    }
                ),
                "{what}: {name} is not a runtime-sized array"
            );
            assert_eq!(elem_of(&module, inner), elem, "{what}: element type of {name}");
            if let TypeInner::Array { stride, .. } = inner {
                // The GPU backend's buffer layout: Vec is 8 bytes in 2-D, 16 in 3-D.
                let want = match (elem.0, dim) {
                    (Some(_), 2) => 8,
                    (Some(_), _) => 16,
                    _ => 4,
                };
                assert_eq!(*stride, want, "{what}: array stride of {name}");
            }
        }
    }
}

#[test]
fn reflected_bindings_and_uniform_layout_match_the_runtime() {
    for k in all_kernels() {
        for dim in DIMS {
            check_reflection(k, dim);
        }
    }
}

#[test]
fn uniform_layout_of_vec_and_real_params_in_3d() {
    // neighbor_cells: n: u32, origin: Vec, cell_size: Vec, grid_max: Vec, wrap, shift,
    // cells, by_cell, use_dense: u32. In 3-D a vec3 is 16-aligned and 12 bytes, so `wrap`
    // packs into the last 4 bytes of `grid_max`'s 16 and `shift` starts at the next 16.
    let k = kernel_named("neighbor_cells");
    let offsets = |dim| -> Vec<u32> { uniform_layout(k, dim).members.iter().map(|m| m.offset).collect() };
    assert_eq!(offsets(3), vec![0, 16, 32, 48, 60, 64, 68, 72, 76]);
    assert_eq!(uniform_layout(k, 3).size, 80);
    // In 2-D the vec2s are 8-aligned; the block is padded to a multiple of 16.
    assert_eq!(offsets(2), vec![0, 8, 16, 24, 32, 36, 40, 44, 48]);
    assert_eq!(uniform_layout(k, 2).size, 64);
    check_reflection(k, 3);
    check_reflection(k, 2);
    // particle_boundary_friction: n, cells, by_cell: u32, nu: Real, rho0: Real, period: Vec.
    // The vec3 is 16-aligned: it starts at 32 after five 4-byte members, and the block is
    // padded to a multiple of 16.
    let k = kernel_named("particle_boundary_friction");
    assert_eq!(
        uniform_layout(k, 3)
            .members
            .iter()
            .map(|m| m.offset)
            .collect::<Vec<_>>(),
        vec![0, 4, 8, 12, 16, 32]
    );
    assert_eq!(uniform_layout(k, 3).size, 48);
    check_reflection(k, 3);
}
