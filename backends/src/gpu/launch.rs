//! Launching generated kernels: validation of a [`Launch`] against its [`KernelMeta`], the
//! pipeline cache, the uniform parameter block and the binding of every slot.

use super::shaders::identity_bits;
use super::{GpuBackend, KernelKey, KernelPipe};
use adasph_runtime::wgsl_module::{self, BindingRole, WORKGROUP_SIZE};
use adasph_runtime::{
    BackendError, BufferId, ElemType, KernelMeta, Launch, LaunchArg, ParamKind, ParamValue, ReduceOp, ReduceValue,
};

/// The value of an empty reduction.
fn identity(op: ReduceOp, ty: ElemType, dim: u32) -> ReduceValue {
    let bits = identity_bits(op, ty);
    match ty {
        ElemType::Real => ReduceValue::Real(f64::from(f32::from_bits(bits))),
        ElemType::U32 => ReduceValue::U32(bits),
        ElemType::I32 => ReduceValue::I32(bits as i32),
        ElemType::Vec => ReduceValue::Vec(vec![0.0; dim as usize]),
    }
}

fn f32_at(bytes: &[u8], k: usize) -> f32 {
    f32::from_le_bytes([bytes[4 * k], bytes[4 * k + 1], bytes[4 * k + 2], bytes[4 * k + 3]])
}

fn u32_at(bytes: &[u8], k: usize) -> u32 {
    u32::from_le_bytes([bytes[4 * k], bytes[4 * k + 1], bytes[4 * k + 2], bytes[4 * k + 3]])
}

fn kind_name(kind: ParamKind) -> &'static str {
    match kind {
        ParamKind::Field => "Field",
        ParamKind::Out => "Out",
        ParamKind::InOut => "InOut",
        ParamKind::Param => "Param",
        ParamKind::Array => "Array",
        ParamKind::Scatter => "Scatter",
        ParamKind::Pair => "Pair",
        ParamKind::PairOut => "PairOut",
    }
}

impl GpuBackend {
    /// The cached pipeline of `meta` for the current SPH kernel function.
    fn kernel_pipe(&mut self, meta: &'static KernelMeta) -> Result<KernelPipe, BackendError> {
        let key = KernelKey {
            name: meta.name,
            meta: meta as *const KernelMeta as usize,
            sph: self.sph,
        };
        if let Some(k) = self.kernels.get(&key) {
            return Ok(k.clone());
        }
        let slots = wgsl_module::bindings(meta);
        if slots.first().map(|s| s.role) != Some(BindingRole::Params) || slots.iter().skip(1).any(|s| s.uniform) {
            return Err(BackendError::BadLaunch {
                kernel: meta.name,
                message: "binding 0 must be the parameter block and the only uniform".into(),
            });
        }
        if let Some((k, s)) = slots.iter().enumerate().find(|(k, s)| s.binding as usize != *k) {
            return Err(BackendError::BadLaunch {
                kernel: meta.name,
                message: format!("binding slot {k} has binding number {}", s.binding),
            });
        }
        let storage = slots.len() - 1;
        let max = self.gpu.limits.max_storage_buffers_per_shader_stage as usize;
        if storage > max {
            return Err(BackendError::BadLaunch {
                kernel: meta.name,
                message: format!("{storage} storage buffers, the device allows {max} per shader stage"),
            });
        }
        let read_only: Vec<bool> = slots[1..].iter().map(|s| s.read_only).collect();
        let src = wgsl_module::assemble(meta, self.dim, self.sph);
        let label = format!("adasph kernel {}", meta.name);
        let pipe = self
            .gpu
            .build_pipe(&label, &src, &read_only, true)
            .map_err(|e| BackendError::BadLaunch {
                kernel: meta.name,
                message: format!(
                    "the device rejected the kernel's WGSL ({}-D, {:?}): {e}",
                    self.dim, self.sph
                ),
            })?;
        let k = KernelPipe {
            pipe,
            slots,
            uniform: wgsl_module::uniform_layout(meta, self.dim),
        };
        self.kernels.insert(key, k.clone());
        Ok(k)
    }

    pub(super) fn launch_impl(&mut self, l: &Launch<'_>) -> Result<ReduceValue, BackendError> {
        let meta = l.kernel;
        let bad = |message: String| BackendError::BadLaunch {
            kernel: meta.name,
            message,
        };
        if l.args.len() != meta.params.len() {
            return Err(bad(format!(
                "{} arguments given, the kernel has {} parameters ({})",
                l.args.len(),
                meta.params.len(),
                meta.params.iter().map(|p| p.name).collect::<Vec<_>>().join(", ")
            )));
        }
        let n = u32::try_from(l.n).map_err(|_| bad(format!("a launch over {} particles (at most 2^32 - 1)", l.n)))?;
        // (buffer, parameter or binding name, written) of every bound buffer, for the alias check.
        let mut bound: Vec<(BufferId, String, bool)> = Vec::new();
        let mut arg_bufs: Vec<Option<wgpu::Buffer>> = vec![None; meta.params.len()];
        for (k, (p, a)) in meta.params.iter().zip(l.args).enumerate() {
            let decl = format!("`{}: {}<{}>`", p.name, kind_name(p.kind), p.ty.dsl_name());
            match (p.kind, a) {
                (ParamKind::Param, LaunchArg::Value(v)) => {
                    if v.elem_type() != p.ty {
                        return Err(bad(format!(
                            "parameter {decl} was given a {} value",
                            v.elem_type().dsl_name()
                        )));
                    }
                }
                (ParamKind::Param, LaunchArg::Buffer(id)) => {
                    return Err(bad(format!(
                        "parameter {decl} is a uniform value, buffer {id:?} was given"
                    )));
                }
                (_, LaunchArg::Value(v)) => {
                    return Err(bad(format!(
                        "parameter {decl} needs a buffer, a {} value was given",
                        v.elem_type().dsl_name()
                    )));
                }
                (kind, LaunchArg::Buffer(id)) => {
                    let b = self
                        .buffers
                        .get(&id.0)
                        .ok_or_else(|| bad(format!("parameter {decl}: unknown buffer {id:?}")))?;
                    if b.ty != p.ty {
                        return Err(bad(format!(
                            "parameter {decl}: buffer {id:?} holds {} values",
                            b.ty.dsl_name()
                        )));
                    }
                    let own = matches!(kind, ParamKind::Field | ParamKind::Out | ParamKind::InOut) && p.set.is_none();
                    if own && b.len < l.n {
                        return Err(bad(format!(
                            "parameter {decl}: buffer {id:?} has {} elements, the launch is over {} particles",
                            b.len, l.n
                        )));
                    }
                    bound.push((*id, format!("`{}`", p.name), kind.writes()));
                    arg_bufs[k] = Some(b.buf.clone());
                }
            }
        }
        if l.neighbors.len() != meta.neighbor_sets.len() {
            return Err(bad(format!(
                "{} neighbour lists given, the kernel iterates {} neighbour sets",
                l.neighbors.len(),
                meta.neighbor_sets.len()
            )));
        }
        let mut nb_bufs = Vec::with_capacity(l.neighbors.len());
        for (k, (nb, set)) in l.neighbors.iter().zip(meta.neighbor_sets).enumerate() {
            let set = set.map_or_else(|| "neighbors()".to_string(), |t| format!("neighbors_in({t})"));
            let get = |id: BufferId, what: &str, min_len: usize| -> Result<wgpu::Buffer, BackendError> {
                let b = self
                    .buffers
                    .get(&id.0)
                    .ok_or_else(|| bad(format!("{what} of neighbour set {k} ({set}): unknown buffer {id:?}")))?;
                if b.ty != ElemType::U32 {
                    return Err(bad(format!(
                        "{what} of neighbour set {k} ({set}): buffer {id:?} holds {} values, u32 expected",
                        b.ty.dsl_name()
                    )));
                }
                if b.len < min_len {
                    return Err(bad(format!(
                        "{what} of neighbour set {k} ({set}): buffer {id:?} has {} elements, {min_len} needed",
                        b.len
                    )));
                }
                Ok(b.buf.clone())
            };
            let off = get(nb.offsets, "offsets", l.n + 1)?;
            let list = get(nb.list, "list", 0)?;
            bound.push((nb.offsets, format!("the offsets of neighbour set {k}"), false));
            bound.push((nb.list, format!("the list of neighbour set {k}"), false));
            nb_bufs.push((off, list));
        }
        for (a, (id, name, writes)) in bound.iter().enumerate() {
            if let Some((_, other, _)) = bound
                .iter()
                .enumerate()
                .find(|(b, (id2, _, w2))| *b != a && id2 == id && (*writes || *w2))
                .map(|(_, x)| x)
            {
                return Err(bad(format!(
                    "buffer {id:?} is bound to both {name} and {other}, and one of them is written"
                )));
            }
        }
        if let Some(r) = meta.reduce
            && r.ty == ElemType::Vec
            && r.op != ReduceOp::Sum
        {
            return Err(bad(format!(
                "a {:?} reduction of Vec values (only sum is defined)",
                r.op
            )));
        }

        let kp = self.kernel_pipe(meta)?;
        if n == 0 {
            return Ok(meta
                .reduce
                .map_or(ReduceValue::None, |r| identity(r.op, r.ty, self.dim)));
        }

        // The uniform parameter block.
        let mut uniform = vec![0u8; kp.uniform.size as usize];
        uniform[0..4].copy_from_slice(&n.to_le_bytes());
        for m in &kp.uniform.members[1..] {
            let Some(k) = m.param else { continue };
            let LaunchArg::Value(v) = l.args[k] else {
                return Err(bad(format!("parameter `{}` has no value", meta.params[k].name)));
            };
            let at = m.offset as usize;
            let mut put = |j: usize, w: [u8; 4]| uniform[at + 4 * j..at + 4 * j + 4].copy_from_slice(&w);
            match v {
                ParamValue::Real(x) => put(0, (x as f32).to_le_bytes()),
                ParamValue::U32(x) => put(0, x.to_le_bytes()),
                ParamValue::I32(x) => put(0, x.to_le_bytes()),
                ParamValue::Vec(x) => {
                    for (j, c) in x.iter().take(self.dim as usize).enumerate() {
                        put(j, (*c as f32).to_le_bytes());
                    }
                }
            }
        }

        // The buffers of bindings 1.., in slot order.
        let reduce_out = match meta.reduce {
            Some(r) => Some(self.reduce_out(r.ty, n)?),
            None => None,
        };
        let mut binds: Vec<wgpu::Buffer> = Vec::with_capacity(kp.slots.len() - 1);
        for s in &kp.slots[1..] {
            let b = match s.role {
                BindingRole::Params => return Err(bad("a second parameter block slot".into())),
                BindingRole::Arg(k) => arg_bufs.get(k).cloned().flatten().ok_or_else(|| {
                    bad(format!(
                        "binding {} names parameter {k}, which is not a buffer",
                        s.binding
                    ))
                })?,
                BindingRole::NeighborOffsets(k) => nb_bufs
                    .get(k)
                    .map(|b| b.0.clone())
                    .ok_or_else(|| bad(format!("no neighbour set {k}")))?,
                BindingRole::NeighborList(k) => nb_bufs
                    .get(k)
                    .map(|b| b.1.clone())
                    .ok_or_else(|| bad(format!("no neighbour set {k}")))?,
                BindingRole::Sdf => self.sdf.clone(),
                BindingRole::SdfGrid => self.sdf_grid.clone(),
                BindingRole::ReduceOut => reduce_out
                    .clone()
                    .ok_or_else(|| bad("a reduce_out binding without a reduction".into()))?,
            };
            binds.push(b);
        }

        let refs: Vec<&wgpu::Buffer> = binds.iter().collect();
        self.gpu
            .dispatch(&kp.pipe, &uniform, &refs, n.div_ceil(WORKGROUP_SIZE))?;

        let Some(r) = meta.reduce else {
            return Ok(ReduceValue::None);
        };
        let out = reduce_out.ok_or_else(|| bad("no reduce_out buffer".into()))?;
        let bytes = self.reduce_device(out, n, r.op, r.ty)?;
        Ok(match r.ty {
            ElemType::Real => ReduceValue::Real(f64::from(f32_at(&bytes, 0))),
            ElemType::U32 => ReduceValue::U32(u32_at(&bytes, 0)),
            ElemType::I32 => ReduceValue::I32(u32_at(&bytes, 0) as i32),
            ElemType::Vec => ReduceValue::Vec((0..self.dim as usize).map(|k| f64::from(f32_at(&bytes, k))).collect()),
        })
    }
}
