//! The CPU backend: columns in host memory, kernels run by the rayon loops that `#[kernel]`
//! generates, in `f32` or in `f64` (the accuracy reference), for 2-D or 3-D scenes.
//!
//! Threads come from the current rayon pool (the global one's size follows
//! `RAYON_NUM_THREADS`); a host loop runs fastest on one of its workers
//! ([`on_worker_thread`]).

mod column;
mod host_thread;
mod launch;
mod scan;
mod sort;

use adasph_runtime::cpu_launch::KernelCopy;
use adasph_runtime::{
    Backend, BackendError, BackendSelector, BufferId, ElemType, HostData, Launch, OperationTime, ParamValue,
    ReduceValue, Scalar, ScalarKind, SdfScene, SphKernelKind,
};
use column::{Column, PAR_MIN, gather_slice};
pub use host_thread::on_worker_thread;
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};

/// The CPU backend for scalar `S` (`f32` or `f64`) and dimension `D` (2 or 3).
pub struct CpuBackend<S: Scalar, const D: usize> {
    columns: HashMap<BufferId, Column<S, D>>,
    next_id: u32,
    sph_kernel: SphKernelKind,
    sdf: SdfScene,
    /// (kernel address, SPH kernel function) pairs launched so far.
    pipelines: HashSet<(usize, SphKernelKind)>,
    /// The radix sort's buffers, kept between sorts.
    sort_scratch: sort::SortScratch,
    /// Wall seconds and calls per kernel or primitive (see `Backend::operation_times`).
    times: HashMap<&'static str, (f64, u64)>,
    /// Neighbour lists checked since their buffers were last written: (offsets, list,
    /// particles) -> `NeighborCsr::bound`. A step's solver iterations launch a dozen pair
    /// loops on one list; scanning it for each was 1 % of `perf record`'s samples. Every write
    /// to a column goes through `column_mut` or `take`, which forget its entries.
    list_bounds: HashMap<(BufferId, BufferId, usize), usize>,
    /// The copy of the generated kernel bodies launches run (`KernelCopy`).
    copy: KernelCopy,
}

/// `baseline`, `x86-64-v3` or `x86-64-v4`: the copy of the generated kernels the CPU backend
/// runs (at most the fastest the CPU has; another value, or none, picks that one), to time
/// the copies with one binary.
pub const KERNEL_COPY_VARIABLE: &str = "ADASPH_CPU_COPY";

fn copy_from_environment() -> KernelCopy {
    let best = KernelCopy::best();
    std::env::var(KERNEL_COPY_VARIABLE)
        .ok()
        .and_then(|v| KernelCopy::from_name(v.trim()))
        .map_or(best, |c| c.min(best))
}

impl<S: Scalar, const D: usize> Default for CpuBackend<S, D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<S: Scalar, const D: usize> CpuBackend<S, D> {
    pub fn new() -> Self {
        CpuBackend {
            columns: HashMap::new(),
            next_id: 0,
            sph_kernel: SphKernelKind::default(),
            sdf: SdfScene::default(),
            pipelines: HashSet::new(),
            sort_scratch: sort::SortScratch::default(),
            times: HashMap::new(),
            list_bounds: HashMap::new(),
            // The f64 kernels have the baseline copy alone (`Scalar::WIDE_COPIES`).
            copy: if S::WIDE_COPIES {
                copy_from_environment()
            } else {
                KernelCopy::Baseline
            },
        }
    }

    /// Run `copy` of the generated kernels (`KernelCopy::Baseline`: the SSE2 copies), or the
    /// fastest this CPU has if it lacks `copy`'s features. Every copy computes the same bits
    /// (tests/tests/kernel_copies.rs).
    pub fn with_kernel_copy(mut self, copy: KernelCopy) -> Self {
        self.copy = if S::WIDE_COPIES {
            copy.min(KernelCopy::best())
        } else {
            KernelCopy::Baseline
        };
        self
    }

    /// The copy of the generated kernels launches run.
    pub fn kernel_copy(&self) -> KernelCopy {
        self.copy
    }

    fn column(&self, id: BufferId) -> Result<&Column<S, D>, BackendError> {
        self.columns.get(&id).ok_or(BackendError::UnknownBuffer(id))
    }

    /// The column `id`, to be written.
    fn column_mut(&mut self, id: BufferId) -> Result<&mut Column<S, D>, BackendError> {
        self.forget_bounds(id);
        self.columns.get_mut(&id).ok_or(BackendError::UnknownBuffer(id))
    }

    /// The column `id` out of the map, to be written and put back.
    fn take(&mut self, id: BufferId) -> Result<Column<S, D>, BackendError> {
        self.forget_bounds(id);
        self.columns.remove(&id).ok_or(BackendError::UnknownBuffer(id))
    }

    /// Drop the neighbour-list bounds that rest on buffer `id`.
    fn forget_bounds(&mut self, id: BufferId) {
        if !self.list_bounds.is_empty() {
            self.list_bounds
                .retain(|&(offsets, list, _), _| offsets != id && list != id);
        }
    }

    /// Check that `id` is a `u32` buffer of at least `n` elements.
    fn check_u32(&self, id: BufferId, n: usize) -> Result<(), BackendError> {
        let col = self.column(id)?;
        if col.elem_type() != ElemType::U32 {
            return Err(BackendError::TypeMismatch {
                buffer: id,
                have: col.elem_type(),
                want: ElemType::U32,
            });
        }
        check_len(id, col.len(), n)
    }

    fn scalar_name() -> &'static str {
        match S::KIND {
            ScalarKind::F32 => "f32",
            ScalarKind::F64 => "f64",
        }
    }

    /// Run `f`, adding its wall time to `name`'s entry of the operation times.
    fn timed<R>(&mut self, name: &'static str, f: impl FnOnce(&mut Self) -> R) -> R {
        let start = std::time::Instant::now();
        let result = f(self);
        let entry = self.times.entry(name).or_insert((0.0, 0));
        entry.0 += start.elapsed().as_secs_f64();
        entry.1 += 1;
        result
    }

    fn gather_untimed(&mut self, src: BufferId, perm: BufferId, dst: BufferId, n: usize) -> Result<(), BackendError> {
        // Validate everything before writing anything.
        let src_col = self.column(src)?;
        let dst_col = self.column(dst)?;
        if src_col.elem_type() != dst_col.elem_type() {
            return Err(BackendError::TypeMismatch {
                buffer: dst,
                have: dst_col.elem_type(),
                want: src_col.elem_type(),
            });
        }
        check_len(dst, dst_col.len(), n)?;
        self.check_u32(perm, n)?;
        if src == dst || perm == dst {
            // As on the GPU: a gather needs a separate destination.
            return Err(BackendError::Unsupported(format!(
                "gather into {dst:?}, which is also its {} (gather needs a separate destination)",
                if src == dst { "source" } else { "permutation" }
            )));
        }
        let src_len = src_col.len();
        let Column::U32(perm_col) = self.column(perm)? else {
            return Err(BackendError::UnknownBuffer(perm));
        };
        // In parallel only for long permutations: rayon's split of a few thousand entries
        // costs more than the scan (the adaptive 2-D column gathers 54 fields a step).
        if let Some(bad) = perm_col[..n]
            .par_iter()
            .with_min_len(PAR_MIN)
            .copied()
            .max()
            .filter(|&p| p as usize >= src_len)
        {
            return Err(BackendError::LengthMismatch {
                buffer: src,
                have: src_len,
                want: bad as usize + 1,
            });
        }
        // The destination leaves the map while it is written.
        let mut out = self.take(dst)?;
        let result = match (self.columns.get(&src), self.columns.get(&perm), &mut out) {
            (Some(Column::Real(s)), Some(Column::U32(p)), Column::Real(d)) => {
                gather_slice(s, &p[..n], &mut d[..n]);
                Ok(())
            }
            (Some(Column::Vec(s)), Some(Column::U32(p)), Column::Vec(d)) => {
                gather_slice(s, &p[..n], &mut d[..n]);
                Ok(())
            }
            (Some(Column::U32(s)), Some(Column::U32(p)), Column::U32(d)) => {
                gather_slice(s, &p[..n], &mut d[..n]);
                Ok(())
            }
            (Some(Column::I32(s)), Some(Column::U32(p)), Column::I32(d)) => {
                gather_slice(s, &p[..n], &mut d[..n]);
                Ok(())
            }
            // Checked above; kept as an error rather than a panic.
            _ => Err(BackendError::Unsupported(format!(
                "gather {src:?} -> {dst:?}: inconsistent buffers"
            ))),
        };
        self.columns.insert(dst, out);
        result
    }

    fn sort_untimed(&mut self, keys: BufferId, perm: BufferId, n: usize, key_bits: u32) -> Result<(), BackendError> {
        if n > u32::MAX as usize {
            return Err(BackendError::Unsupported(format!(
                "sort_by_key: {n} keys (at most 2^32 - 1)"
            )));
        }
        self.check_u32(keys, n)?;
        self.check_u32(perm, n)?;
        if keys == perm {
            return Err(BackendError::Unsupported(format!(
                "sort_by_key with keys and permutation in the same buffer {keys:?}"
            )));
        }
        let mut perm_col = self.take(perm)?;
        self.forget_bounds(keys);
        let result = match (self.columns.get_mut(&keys), &mut perm_col) {
            (Some(Column::U32(k)), Column::U32(p)) => {
                sort::sort_by_key(&mut k[..n], &mut p[..n], key_bits, &mut self.sort_scratch);
                Ok(())
            }
            _ => Err(BackendError::Unsupported("sort_by_key: inconsistent buffers".into())),
        };
        self.columns.insert(perm, perm_col);
        result
    }

    fn scan_untimed(&mut self, input: BufferId, output: BufferId, n: usize) -> Result<u32, BackendError> {
        self.check_u32(input, n)?;
        self.check_u32(output, n)?;
        if input == output {
            let Ok(Column::U32(data)) = self.column_mut(output) else {
                return Err(BackendError::UnknownBuffer(output));
            };
            let total = scan::exclusive_scan_in_place(&mut data[..n]);
            if let Some(last) = data.get_mut(n) {
                *last = total;
            }
            return Ok(total);
        }
        let mut out = self.take(output)?;
        let result = match (self.columns.get(&input), &mut out) {
            (Some(Column::U32(i)), Column::U32(o)) => {
                let total = scan::exclusive_scan(&i[..n], &mut o[..n]);
                if let Some(last) = o.get_mut(n) {
                    *last = total;
                }
                Ok(total)
            }
            _ => Err(BackendError::Unsupported("exclusive_scan: inconsistent buffers".into())),
        };
        self.columns.insert(output, out);
        result
    }
}

fn check_len(id: BufferId, have: usize, want: usize) -> Result<(), BackendError> {
    if have < want {
        return Err(BackendError::LengthMismatch { buffer: id, have, want });
    }
    Ok(())
}

impl<S: Scalar, const D: usize> Backend for CpuBackend<S, D> {
    fn selector(&self) -> BackendSelector {
        match S::KIND {
            ScalarKind::F32 => BackendSelector::Cpu,
            ScalarKind::F64 => BackendSelector::CpuF64,
        }
    }

    fn dim(&self) -> u32 {
        D as u32
    }

    fn device_name(&self) -> String {
        format!(
            "CPU (rayon, {} threads, {})",
            rayon::current_num_threads(),
            Self::scalar_name()
        )
    }

    fn set_sph_kernel(&mut self, kind: SphKernelKind) {
        self.sph_kernel = kind;
    }

    fn sph_kernel(&self) -> SphKernelKind {
        self.sph_kernel
    }

    fn set_sdf(&mut self, scene: &SdfScene) -> Result<(), BackendError> {
        self.sdf = scene.clone();
        Ok(())
    }

    fn alloc(&mut self, ty: ElemType, len: usize) -> Result<BufferId, BackendError> {
        let id = BufferId(self.next_id);
        self.next_id = self
            .next_id
            .checked_add(1)
            .ok_or_else(|| BackendError::Unsupported("more than 2^32 buffer allocations".into()))?;
        self.columns.insert(id, Column::zeroed(ty, len));
        Ok(id)
    }

    fn free(&mut self, id: BufferId) {
        self.forget_bounds(id);
        self.columns.remove(&id);
    }

    fn buffer_len(&self, id: BufferId) -> Result<usize, BackendError> {
        Ok(self.column(id)?.len())
    }

    fn buffer_type(&self, id: BufferId) -> Result<ElemType, BackendError> {
        Ok(self.column(id)?.elem_type())
    }

    fn upload(&mut self, id: BufferId, data: &HostData) -> Result<(), BackendError> {
        self.column_mut(id)?.assign_host(id, data)
    }

    fn download(&mut self, id: BufferId) -> Result<HostData, BackendError> {
        Ok(self.column(id)?.to_host())
    }

    fn fill(&mut self, id: BufferId, value: ParamValue) -> Result<(), BackendError> {
        self.column_mut(id)?.fill(id, value)
    }

    fn gather(&mut self, src: BufferId, perm: BufferId, dst: BufferId, n: usize) -> Result<(), BackendError> {
        self.timed("gather", |s| s.gather_untimed(src, perm, dst, n))
    }

    fn launch(&mut self, launch: &Launch<'_>) -> Result<ReduceValue, BackendError> {
        self.timed(launch.kernel.name, |s| s.run_launch(launch))
    }

    fn sort_by_key(&mut self, keys: BufferId, perm: BufferId, n: usize, key_bits: u32) -> Result<(), BackendError> {
        self.timed("sort_by_key", |s| s.sort_untimed(keys, perm, n, key_bits))
    }

    fn exclusive_scan(&mut self, input: BufferId, output: BufferId, n: usize) -> Result<u32, BackendError> {
        self.timed("exclusive_scan", |s| s.scan_untimed(input, output, n))
    }

    fn memory_bytes(&self) -> usize {
        self.columns.values().map(Column::bytes).sum()
    }

    fn pipelines_built(&self) -> usize {
        self.pipelines.len()
    }

    fn operation_times(&self) -> Vec<OperationTime> {
        let mut all: Vec<OperationTime> = self
            .times
            .iter()
            .map(|(name, (seconds, calls))| OperationTime {
                name,
                seconds: *seconds,
                calls: *calls,
            })
            .collect();
        all.sort_by(|a, b| b.seconds.total_cmp(&a.seconds));
        all
    }
}
