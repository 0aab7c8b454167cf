//! Kernel launches on the CPU: validation of the bound arguments (the same rules as the GPU
//! backend), then a `CpuLaunch` over the columns and a call of the generated function.

use super::CpuBackend;
use super::column::Column;
use adasph_runtime::cpu_launch::{CpuArg, NeighborCsr, OutCol, ScatterI32, ScatterU32, as_atomic_i32, as_atomic_u32};
use adasph_runtime::{
    BackendError, BufferId, CpuKernelFn, CpuLaunch, ElemType, KernelMeta, Launch, LaunchArg, ParamKind, ParamValue,
    ReduceOp, ReduceValue, Reduced, SVec, Scalar, ScalarKind,
};
use rayon::prelude::*;
use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind};

fn bad(kernel: &KernelMeta, message: String) -> BackendError {
    BackendError::BadLaunch {
        kernel: kernel.name,
        message,
    }
}

/// The generated function for scalar `S` and dimension `D`.
fn pick_fn<S: Scalar, const D: usize>(kernel: &KernelMeta) -> Option<CpuKernelFn<S, D>> {
    let f: &dyn Any = match (S::KIND, D) {
        (ScalarKind::F32, 2) => &kernel.cpu_f32_2,
        (ScalarKind::F32, 3) => &kernel.cpu_f32_3,
        (ScalarKind::F64, 2) => &kernel.cpu_f64_2,
        (ScalarKind::F64, 3) => &kernel.cpu_f64_3,
        _ => return None,
    };
    f.downcast_ref::<CpuKernelFn<S, D>>().copied()
}

fn param_arg<'a, S: Scalar, const D: usize>(v: ParamValue) -> CpuArg<'a, S, D> {
    match v {
        ParamValue::Real(x) => CpuArg::ParamReal(S::from_f64(x)),
        ParamValue::Vec(x) => CpuArg::ParamVec(SVec::from_f64(&x)),
        ParamValue::U32(x) => CpuArg::ParamU32(x),
        ParamValue::I32(x) => CpuArg::ParamI32(x),
    }
}

fn reduce_value<S: Scalar, const D: usize>(r: Reduced<S, D>) -> ReduceValue {
    match r {
        Reduced::None => ReduceValue::None,
        Reduced::Real(x) => ReduceValue::Real(x.to_f64()),
        Reduced::Vec(v) => ReduceValue::Vec(v.0.iter().map(|x| x.to_f64()).collect()),
        Reduced::U32(x) => ReduceValue::U32(x),
        Reduced::I32(x) => ReduceValue::I32(x),
    }
}

fn panic_message(payload: &(dyn Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "unknown panic payload"
    }
}

impl<S: Scalar, const D: usize> CpuBackend<S, D> {
    pub(super) fn run_launch(&mut self, launch: &Launch<'_>) -> Result<ReduceValue, BackendError> {
        let kernel = launch.kernel;
        let f = pick_fn::<S, D>(kernel).ok_or_else(|| {
            bad(
                kernel,
                format!("no CPU implementation for {} in {D}-D", Self::scalar_name()),
            )
        })?;
        self.validate(launch)?;
        self.pipelines
            .insert((kernel as *const KernelMeta as usize, self.sph_kernel));
        let bounds = self.neighbor_bounds(launch)?;

        // Written columns leave the map for the call (validation guarantees that no other
        // argument, neighbour lists included, is bound to them) and always return to it
        // afterwards.
        let mut taken: Vec<(BufferId, Column<S, D>)> = Vec::new();
        for (p, a) in kernel.params.iter().zip(launch.args) {
            if let (true, LaunchArg::Buffer(id)) = (p.kind.writes(), a)
                && let Ok(col) = self.take(*id)
            {
                taken.push((*id, col));
            }
        }
        let result = self.call(launch, f, &mut taken, &bounds);
        for (id, col) in taken {
            self.columns.insert(id, col);
        }
        result
    }

    /// Each neighbour list's `NeighborCsr::bound` for the launch's particles: kept from an
    /// earlier launch while neither of its buffers was written, else found and kept.
    fn neighbor_bounds(&mut self, launch: &Launch<'_>) -> Result<Vec<usize>, BackendError> {
        let mut bounds = Vec::with_capacity(launch.neighbors.len());
        for nb in launch.neighbors {
            let key = (nb.offsets, nb.list, launch.n);
            let bound = match self.list_bounds.get(&key) {
                Some(&b) => b,
                None => match (self.columns.get(&nb.offsets), self.columns.get(&nb.list)) {
                    (Some(Column::U32(offsets)), Some(Column::U32(list))) => {
                        let b = NeighborCsr::bound(offsets, list, launch.n);
                        self.list_bounds.insert(key, b);
                        b
                    }
                    _ => {
                        return Err(bad(
                            launch.kernel,
                            format!("neighbour list {nb:?} is not a pair of u32 buffers"),
                        ));
                    }
                },
            };
            bounds.push(bound);
        }
        Ok(bounds)
    }

    fn call(
        &self,
        launch: &Launch<'_>,
        f: CpuKernelFn<S, D>,
        taken: &mut [(BufferId, Column<S, D>)],
        bounds: &[usize],
    ) -> Result<ReduceValue, BackendError> {
        let kernel = launch.kernel;
        let mut written = taken.iter_mut();
        let mut args: Vec<CpuArg<'_, S, D>> = Vec::with_capacity(kernel.params.len());
        for (p, a) in kernel.params.iter().zip(launch.args) {
            let arg = match (p.kind, a) {
                (ParamKind::Param, LaunchArg::Value(v)) => param_arg(*v),
                (kind, LaunchArg::Buffer(id)) if kind.writes() => {
                    let col = match written.next() {
                        Some((tid, col)) if tid == id => col,
                        _ => {
                            return Err(bad(
                                kernel,
                                format!("parameter `{}`: buffer {id:?} is not available", p.name),
                            ));
                        }
                    };
                    match (kind, col) {
                        (ParamKind::Scatter, Column::U32(v)) => CpuArg::U32Scatter(ScatterU32(as_atomic_u32(v))),
                        (ParamKind::Scatter, Column::I32(v)) => CpuArg::I32Scatter(ScatterI32(as_atomic_i32(v))),
                        (ParamKind::Scatter, _) => {
                            return Err(bad(
                                kernel,
                                format!("scatter parameter `{}` must be u32 or i32", p.name),
                            ));
                        }
                        (_, Column::Real(v)) => CpuArg::RealOut(OutCol::new(v)),
                        (_, Column::Vec(v)) => CpuArg::VecOut(OutCol::new(v)),
                        (_, Column::U32(v)) => CpuArg::U32Out(OutCol::new(v)),
                        (_, Column::I32(v)) => CpuArg::I32Out(OutCol::new(v)),
                    }
                }
                (_, LaunchArg::Buffer(id)) => match self.columns.get(id) {
                    Some(Column::Real(v)) => CpuArg::Real(v),
                    Some(Column::Vec(v)) => CpuArg::Vec(v),
                    Some(Column::U32(v)) => CpuArg::U32(v),
                    Some(Column::I32(v)) => CpuArg::I32(v),
                    None => {
                        return Err(bad(kernel, format!("parameter `{}`: unknown buffer {id:?}", p.name)));
                    }
                },
                (_, LaunchArg::Value(_)) => {
                    return Err(bad(
                        kernel,
                        format!("parameter `{}` needs a buffer, a value was given", p.name),
                    ));
                }
            };
            args.push(arg);
        }
        let mut neighbors = Vec::with_capacity(launch.neighbors.len());
        for (nb, &bound) in launch.neighbors.iter().zip(bounds) {
            match (self.columns.get(&nb.offsets), self.columns.get(&nb.list)) {
                (Some(Column::U32(offsets)), Some(Column::U32(list))) => {
                    // SAFETY: `neighbor_bounds` found `bound` for these buffers, and every
                    // write to a column since then would have dropped it (`list_bounds`).
                    neighbors.push(unsafe { NeighborCsr::with_bound(offsets, list, bound) })
                }
                _ => {
                    return Err(bad(
                        kernel,
                        format!("neighbour list {nb:?} is not a pair of u32 buffers"),
                    ));
                }
            }
        }
        // A non-zero `period` parameter selects the wrapping body of `min_image` kernels.
        let periodic = kernel.params.iter().zip(launch.args).any(|(p, a)| {
            p.name == adasph_runtime::PERIOD_PARAM
                && matches!(a, LaunchArg::Value(ParamValue::Vec(v)) if v.iter().any(|c| *c != 0.0))
        });
        let ctx = CpuLaunch {
            n: launch.n,
            args,
            neighbors,
            sph_kernel: self.sph_kernel,
            sdf: &self.sdf,
            periodic,
            copy: self.copy,
        };
        // A panic in generated code (an index out of range) becomes an error.
        catch_unwind(AssertUnwindSafe(|| f(&ctx)))
            .map(reduce_value)
            .map_err(|payload| {
                bad(
                    kernel,
                    format!("the CPU kernel panicked: {}", panic_message(payload.as_ref())),
                )
            })
    }

    /// The checks of every launch: argument count and kinds, element types, lengths,
    /// neighbour lists, and no buffer bound to a written parameter and to another one.
    fn validate(&self, launch: &Launch<'_>) -> Result<(), BackendError> {
        let kernel = launch.kernel;
        let n = launch.n;
        if launch.args.len() != kernel.params.len() {
            return Err(bad(
                kernel,
                format!(
                    "{} arguments given, the kernel has {} parameters",
                    launch.args.len(),
                    kernel.params.len()
                ),
            ));
        }
        if n > u32::MAX as usize {
            return Err(bad(kernel, format!("{n} particles (at most 2^32 - 1)")));
        }
        if let Some(r) = kernel.reduce
            && r.ty == ElemType::Vec
            && r.op != ReduceOp::Sum
        {
            return Err(bad(
                kernel,
                format!("a {:?} reduction of Vec values (only sum is defined)", r.op),
            ));
        }
        let mut bound: Vec<(usize, BufferId)> = Vec::new();
        for (k, (p, a)) in kernel.params.iter().zip(launch.args).enumerate() {
            match (p.kind, a) {
                (ParamKind::Param, LaunchArg::Value(v)) => {
                    if v.elem_type() != p.ty {
                        return Err(bad(
                            kernel,
                            format!(
                                "parameter `{}` is {}, a {} value was given",
                                p.name,
                                p.ty.dsl_name(),
                                v.elem_type().dsl_name()
                            ),
                        ));
                    }
                }
                (ParamKind::Param, LaunchArg::Buffer(id)) => {
                    return Err(bad(
                        kernel,
                        format!("parameter `{}` is a uniform value, buffer {id:?} was given", p.name),
                    ));
                }
                (_, LaunchArg::Value(_)) => {
                    return Err(bad(
                        kernel,
                        format!("parameter `{}` needs a buffer, a value was given", p.name),
                    ));
                }
                (kind, LaunchArg::Buffer(id)) => {
                    let col = self
                        .columns
                        .get(id)
                        .ok_or_else(|| bad(kernel, format!("parameter `{}`: unknown buffer {id:?}", p.name)))?;
                    if col.elem_type() != p.ty {
                        return Err(bad(
                            kernel,
                            format!(
                                "parameter `{}` is {}, buffer {id:?} holds {}",
                                p.name,
                                p.ty.dsl_name(),
                                col.elem_type().dsl_name()
                            ),
                        ));
                    }
                    if kind == ParamKind::Scatter && !matches!(p.ty, ElemType::U32 | ElemType::I32) {
                        return Err(bad(
                            kernel,
                            format!(
                                "scatter parameter `{}` is {}, only u32 and i32 can be scattered",
                                p.name,
                                p.ty.dsl_name()
                            ),
                        ));
                    }
                    let per_particle = matches!(kind, ParamKind::Field | ParamKind::Out | ParamKind::InOut);
                    if per_particle && p.set.is_none() && col.len() < n {
                        return Err(bad(
                            kernel,
                            format!(
                                "parameter `{}`: buffer {id:?} has {} elements, the launch covers {n}",
                                p.name,
                                col.len()
                            ),
                        ));
                    }
                    bound.push((k, *id));
                }
            }
        }
        for (x, &(a, id_a)) in bound.iter().enumerate() {
            for &(b, id_b) in &bound[x + 1..] {
                let (pa, pb) = (&kernel.params[a], &kernel.params[b]);
                if id_a == id_b && (pa.kind.writes() || pb.kind.writes()) {
                    return Err(bad(
                        kernel,
                        format!(
                            "buffer {id_a:?} is bound to `{}` and to `{}`, and one of them is written",
                            pa.name, pb.name
                        ),
                    ));
                }
            }
        }
        if launch.neighbors.len() != kernel.neighbor_sets.len() {
            return Err(bad(
                kernel,
                format!(
                    "{} neighbour lists given, the kernel iterates {}",
                    launch.neighbors.len(),
                    kernel.neighbor_sets.len()
                ),
            ));
        }
        for (tag, nb) in kernel.neighbor_sets.iter().zip(launch.neighbors) {
            let set = match tag {
                None => "neighbors()".to_string(),
                Some(t) => format!("neighbors_in({t})"),
            };
            for (what, id) in [("offsets", nb.offsets), ("list", nb.list)] {
                if let Some(&(k, _)) = bound.iter().find(|&&(k, b)| b == id && kernel.params[k].kind.writes()) {
                    return Err(bad(
                        kernel,
                        format!(
                            "{set}: the {what} buffer {id:?} is also bound to the written parameter `{}`",
                            kernel.params[k].name
                        ),
                    ));
                }
            }
            let offsets = match self.columns.get(&nb.offsets) {
                Some(Column::U32(o)) => o,
                Some(c) => {
                    return Err(bad(
                        kernel,
                        format!(
                            "{set}: the offsets buffer {:?} holds {}, u32 was expected",
                            nb.offsets,
                            c.elem_type().dsl_name()
                        ),
                    ));
                }
                None => {
                    return Err(bad(kernel, format!("{set}: unknown offsets buffer {:?}", nb.offsets)));
                }
            };
            let list = match self.columns.get(&nb.list) {
                Some(Column::U32(l)) => l,
                Some(c) => {
                    return Err(bad(
                        kernel,
                        format!(
                            "{set}: the list buffer {:?} holds {}, u32 was expected",
                            nb.list,
                            c.elem_type().dsl_name()
                        ),
                    ));
                }
                None => {
                    return Err(bad(kernel, format!("{set}: unknown list buffer {:?}", nb.list)));
                }
            };
            if offsets.len() < n + 1 {
                return Err(bad(
                    kernel,
                    format!(
                        "{set}: the offsets buffer {:?} has {} elements, {} were needed",
                        nb.offsets,
                        offsets.len(),
                        n + 1
                    ),
                ));
            }
            let offsets = &offsets[..=n];
            // Checked with the list's bound, unchanged since.
            let known = self.list_bounds.contains_key(&(nb.offsets, nb.list, n));
            if !known && offsets.par_windows(2).any(|w| w[0] > w[1]) {
                return Err(bad(
                    kernel,
                    format!("{set}: the offsets buffer {:?} decreases", nb.offsets),
                ));
            }
            if offsets[n] as usize > list.len() {
                return Err(bad(
                    kernel,
                    format!(
                        "{set}: the offsets end at {}, the list buffer {:?} has {} elements",
                        offsets[n],
                        nb.list,
                        list.len()
                    ),
                ));
            }
        }
        Ok(())
    }
}
