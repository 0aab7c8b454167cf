//! The interface between the CPU backend and the CPU code that `#[kernel]` generates: typed
//! views of the bound columns, and the parallel loops that run a kernel body per particle.

use crate::scalar::Scalar;
use crate::sdf::SdfScene;
use crate::sph_kernel::SphKernelKind;
use crate::svec::SVec;
use rayon::prelude::*;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicI32, AtomicU32, Ordering};

/// A generated CPU kernel for scalar `S` and dimension `D`.
pub type CpuKernelFn<S, const D: usize> = for<'a> fn(&CpuLaunch<'a, S, D>) -> Reduced<S, D>;

/// The value a reduction kernel returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reduced<S, const D: usize> {
    None,
    Real(S),
    Vec(SVec<S, D>),
    U32(u32),
    I32(i32),
}

/// A column the kernel writes at `i` (each particle exactly once per launch).
pub struct OutCol<'a, T> {
    ptr: *mut T,
    len: usize,
    _life: PhantomData<&'a mut [T]>,
}

// A copy is another view of the same column, written under the same rules: a kernel body
// keeps its own copy in registers (reached by reference, its pointer and length would be
// reloaded after every store, which might alias them).
impl<T> Clone for OutCol<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for OutCol<'_, T> {}

// SAFETY: an OutCol is only written through `for_each_out`, which visits every index once.
unsafe impl<T: Send> Send for OutCol<'_, T> {}
unsafe impl<T: Send> Sync for OutCol<'_, T> {}

impl<'a, T> OutCol<'a, T> {
    pub fn new(slice: &'a mut [T]) -> Self {
        OutCol {
            ptr: slice.as_mut_ptr(),
            len: slice.len(),
            _life: PhantomData,
        }
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The value at `i` before the launch (for `InOut`).
    ///
    /// Reads happen only at the index the calling iteration owns.
    #[inline(always)]
    pub fn get(&self, i: u32) -> T
    where
        T: Copy,
    {
        assert!((i as usize) < self.len);
        // SAFETY: in bounds; only the iteration owning `i` reads or writes index `i`.
        unsafe { *self.ptr.add(i as usize) }
    }
    /// Store `v` at list position `pair` of a `PairOut` column.
    ///
    /// Generated code calls it only with the positions of the calling particle's own list
    /// range, which no other iteration visits.
    #[inline(always)]
    pub fn write_pair(&self, pair: usize, v: T) {
        assert!(pair < self.len);
        // SAFETY: in bounds; list ranges of distinct particles are disjoint.
        unsafe { *self.ptr.add(pair) = v }
    }
    #[inline(always)]
    fn set(&self, i: u32, v: T) {
        assert!((i as usize) < self.len);
        // SAFETY: in bounds; `for_each_out` gives each index to exactly one iteration.
        unsafe { *self.ptr.add(i as usize) = v }
    }
}

/// A `u32` array written at computed indices (race-free by construction: atomic stores).
/// Copied into the kernel body (`Copy`), so that its slice stays in registers across stores.
#[derive(Clone, Copy)]
pub struct ScatterU32<'a>(pub &'a [AtomicU32]);
/// An `i32` array written at computed indices.
#[derive(Clone, Copy)]
pub struct ScatterI32<'a>(pub &'a [AtomicI32]);

impl ScatterU32<'_> {
    #[inline(always)]
    pub fn store(&self, idx: u32, v: u32) {
        if let Some(a) = self.0.get(idx as usize) {
            a.store(v, Ordering::Relaxed);
        }
    }
    #[inline(always)]
    pub fn load(&self, idx: u32) -> u32 {
        self.0.get(idx as usize).map_or(0, |a| a.load(Ordering::Relaxed))
    }
}
impl ScatterI32<'_> {
    #[inline(always)]
    pub fn store(&self, idx: u32, v: i32) {
        if let Some(a) = self.0.get(idx as usize) {
            a.store(v, Ordering::Relaxed);
        }
    }
    #[inline(always)]
    pub fn load(&self, idx: u32) -> i32 {
        self.0.get(idx as usize).map_or(0, |a| a.load(Ordering::Relaxed))
    }
}

/// View a `u32` slice as atomics for the duration of a launch.
pub fn as_atomic_u32(s: &mut [u32]) -> &[AtomicU32] {
    // SAFETY: AtomicU32 has the same size and alignment as u32, and the exclusive borrow
    // guarantees no non-atomic access for the lifetime of the returned slice.
    unsafe { &*(s as *mut [u32] as *const [AtomicU32]) }
}
/// View an `i32` slice as atomics for the duration of a launch.
pub fn as_atomic_i32(s: &mut [i32]) -> &[AtomicI32] {
    // SAFETY: as for `as_atomic_u32`.
    unsafe { &*(s as *mut [i32] as *const [AtomicI32]) }
}

/// One bound argument, in the order of the kernel's parameters.
pub enum CpuArg<'a, S, const D: usize> {
    Real(&'a [S]),
    Vec(&'a [SVec<S, D>]),
    U32(&'a [u32]),
    I32(&'a [i32]),
    RealOut(OutCol<'a, S>),
    VecOut(OutCol<'a, SVec<S, D>>),
    U32Out(OutCol<'a, u32>),
    I32Out(OutCol<'a, i32>),
    U32Scatter(ScatterU32<'a>),
    I32Scatter(ScatterI32<'a>),
    ParamReal(S),
    ParamVec(SVec<S, D>),
    ParamU32(u32),
    ParamI32(i32),
}

/// A compressed neighbour list: the neighbours of particle `i` are
/// `list[offsets[i] .. offsets[i + 1]]`.
#[derive(Clone, Copy)]
pub struct NeighborCsr<'a> {
    // Private: `top` must stay the bound of these two (generated code reads unchecked by it).
    offsets: &'a [u32],
    list: &'a [u32],
    /// One past the largest entry of the lists of particles `0..n` (0 for none; `usize::MAX`
    /// where the offsets of `0..=n` are not a valid range of `list`).
    top: usize,
}

impl<'a> NeighborCsr<'a> {
    /// The lists of particles `0..n`. Their largest entry is found once here, so that a
    /// generated neighbour loop checks the fields it reads once per launch
    /// (`neighbors_within`) instead of at every pair.
    pub fn new(offsets: &'a [u32], list: &'a [u32], n: usize) -> Self {
        let top = Self::bound(offsets, list, n);
        NeighborCsr { offsets, list, top }
    }

    /// What `new` finds: one past the largest entry of the lists of particles `0..n` (0 for
    /// none), `usize::MAX` where the offsets of `0..=n` are not a valid range of `list`.
    pub fn bound(offsets: &[u32], list: &[u32], n: usize) -> usize {
        let valid =
            offsets.len() > n && offsets[..=n].windows(2).all(|w| w[0] <= w[1]) && offsets[n] as usize <= list.len();
        if !valid {
            return usize::MAX;
        }
        // Particle i's list lies in offsets[0]..offsets[n], the offsets being ordered.
        let used = &list[offsets[0] as usize..offsets[n] as usize];
        used.par_chunks(1 << 14)
            .map(|c| largest(c).map_or(0, |j| j as usize + 1))
            .max()
            .unwrap_or(0)
    }

    /// `new` with its bound found earlier: a backend whose lists stay unchanged over many
    /// launches (a time step's solver iterations) scans each once.
    ///
    /// # Safety
    /// `top` must be `NeighborCsr::bound(offsets, list, n)` of these very contents (a
    /// backend keeping it must forget it when either buffer is written): generated code
    /// reads fields at neighbours below it without bounds checks.
    pub unsafe fn with_bound(offsets: &'a [u32], list: &'a [u32], top: usize) -> Self {
        NeighborCsr { offsets, list, top }
    }

    /// One past the largest neighbour index of the launch's particles (see `new`).
    #[inline(always)]
    pub fn top(&self) -> usize {
        self.top
    }
    /// The list, every particle's neighbours one after the other.
    #[inline(always)]
    pub fn list(&self) -> &'a [u32] {
        self.list
    }
    /// Particle `i`'s list range.
    #[inline(always)]
    pub fn range(&self, i: u32) -> (usize, usize) {
        (self.offsets[i as usize] as usize, self.offsets[i as usize + 1] as usize)
    }
    #[inline(always)]
    pub fn of(&self, i: u32) -> impl Iterator<Item = u32> + 'a {
        let a = self.offsets[i as usize] as usize;
        let b = self.offsets[i as usize + 1] as usize;
        self.list[a..b].iter().copied()
    }
    /// (list position, neighbour) of particle `i`'s neighbours.
    #[inline(always)]
    pub fn pairs(&self, i: u32) -> impl Iterator<Item = (usize, u32)> + 'a {
        let a = self.offsets[i as usize] as usize;
        let b = self.offsets[i as usize + 1] as usize;
        (a..b).zip(self.list[a..b].iter().copied())
    }
}

/// A neighbour loop reads a field of `len` elements at neighbours below `top`: out of range
/// is the error a checked read would have raised (the backend reports the panic).
#[inline(always)]
pub fn neighbors_within(top: usize, len: usize) {
    assert!(
        top <= len,
        "adasph: a neighbour index is past the {len} particles of a field it reads"
    );
}

/// A neighbour loop reads a pair column of `len` elements at list positions below `hi`.
#[inline(always)]
pub fn pairs_within(hi: usize, len: usize) {
    assert!(
        hi <= len,
        "adasph: the neighbour list runs past the {len} entries of a pair column"
    );
}

/// The largest entry of `list`. Every neighbour launch scans its list once: with SSE2
/// alone an unsigned maximum takes five instructions per four entries (3 % of the
/// benchmark's instructions), with AVX2's `vpmaxud` one per eight.
fn largest(list: &[u32]) -> Option<u32> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { largest_avx2(list) };
    }
    list.iter().copied().max()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn largest_avx2(list: &[u32]) -> Option<u32> {
    list.iter().copied().max()
}

/// The copy of each generated kernel body a launch runs. On x86-64 every body is compiled
/// three times (`kernel_cpu` in macros/src/emit_rust.rs): for the baseline (SSE2), with
/// `#[target_feature]` for x86-64-v3 (AVX, AVX2, FMA, BMI1/2, LZCNT, MOVBE, F16C and v2's
/// SSE3 to SSE4.2 and POPCNT) and for x86-64-v4 (v3 and AVX-512 F, BW, CD, DQ, VL). Rust
/// never fuses a multiply and an add on its own, so all copies compute the same bits
/// (tests/tests/kernel_copies.rs); the VEX encodings, and AVX-512's 32 vector registers,
/// made the benchmark's kernels about 10 % and 20 % faster (docs/benchmarks.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum KernelCopy {
    Baseline,
    X86_64V3,
    X86_64V4,
}

impl KernelCopy {
    /// Every copy, in order.
    pub const ALL: [KernelCopy; 3] = [KernelCopy::Baseline, KernelCopy::X86_64V3, KernelCopy::X86_64V4];

    /// The name `ADASPH_CPU_COPY` takes.
    pub fn name(self) -> &'static str {
        match self {
            KernelCopy::Baseline => "baseline",
            KernelCopy::X86_64V3 => "x86-64-v3",
            KernelCopy::X86_64V4 => "x86-64-v4",
        }
    }

    pub fn from_name(name: &str) -> Option<KernelCopy> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The fastest copy this CPU runs.
    pub fn best() -> KernelCopy {
        use std::sync::OnceLock;
        static BEST: OnceLock<KernelCopy> = OnceLock::new();
        *BEST.get_or_init(detect)
    }

    /// Whether this CPU has the features of this copy.
    pub fn runs_here(self) -> bool {
        self <= Self::best()
    }
}

#[cfg(target_arch = "x86_64")]
fn detect() -> KernelCopy {
    use std::arch::is_x86_feature_detected as has;
    let v3 = has!("avx")
        && has!("avx2")
        && has!("fma")
        && has!("bmi1")
        && has!("bmi2")
        && has!("lzcnt")
        && has!("movbe")
        && has!("f16c")
        && has!("popcnt")
        && has!("sse3")
        && has!("ssse3")
        && has!("sse4.1")
        && has!("sse4.2");
    let v4 = has!("avx512f") && has!("avx512bw") && has!("avx512cd") && has!("avx512dq") && has!("avx512vl");
    match (v3, v4) {
        (true, true) => KernelCopy::X86_64V4,
        (true, false) => KernelCopy::X86_64V3,
        _ => KernelCopy::Baseline,
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn detect() -> KernelCopy {
    KernelCopy::Baseline
}

/// Everything a generated CPU kernel sees.
pub struct CpuLaunch<'a, S, const D: usize> {
    /// Number of particles (iterations) of the launch.
    pub n: usize,
    pub args: Vec<CpuArg<'a, S, D>>,
    /// One per `KernelMeta::neighbor_sets` entry.
    pub neighbors: Vec<NeighborCsr<'a>>,
    pub sph_kernel: SphKernelKind,
    pub sdf: &'a SdfScene,
    /// The launch's `period` parameter is non-zero: kernels that call `min_image` run their
    /// wrapping body (the other skips the wrap entirely, a quarter of a neighbour pass).
    pub periodic: bool,
    /// The copy of the kernel body to run (the backend picks one that `runs_here`).
    pub copy: KernelCopy,
}

fn wrong_arg(kernel_param: usize, want: &str) -> ! {
    panic!("adasph: argument {kernel_param} is not a {want} column (the runtime bound a wrong type)")
}

/// Particles per rayon task: large enough to amortise scheduling, small enough to balance.
const CHUNK: usize = 256;
/// Fixed reduction block: results do not depend on the thread count or scheduling.
const REDUCE_BLOCK: usize = 4096;

macro_rules! arg_getter {
    ($fn:ident, $variant:ident, $ret:ty, $want:literal) => {
        #[inline]
        pub fn $fn(&self, k: usize) -> $ret {
            match &self.args[k] {
                CpuArg::$variant(v) => v,
                _ => wrong_arg(k, $want),
            }
        }
    };
}
macro_rules! value_getter {
    ($fn:ident, $variant:ident, $ret:ty, $want:literal) => {
        #[inline]
        pub fn $fn(&self, k: usize) -> $ret {
            match &self.args[k] {
                CpuArg::$variant(v) => *v,
                _ => wrong_arg(k, $want),
            }
        }
    };
}

impl<'a, S: Scalar, const D: usize> CpuLaunch<'a, S, D> {
    arg_getter!(real, Real, &[S], "Real");
    arg_getter!(vec, Vec, &[SVec<S, D>], "Vec");
    arg_getter!(u32s, U32, &[u32], "u32");
    arg_getter!(i32s, I32, &[i32], "i32");
    arg_getter!(real_out, RealOut, &OutCol<'a, S>, "Real output");
    arg_getter!(vec_out, VecOut, &OutCol<'a, SVec<S, D>>, "Vec output");
    arg_getter!(u32_out, U32Out, &OutCol<'a, u32>, "u32 output");
    arg_getter!(i32_out, I32Out, &OutCol<'a, i32>, "i32 output");
    arg_getter!(u32_scatter, U32Scatter, &ScatterU32<'a>, "u32 scatter");
    arg_getter!(i32_scatter, I32Scatter, &ScatterI32<'a>, "i32 scatter");
    value_getter!(param_real, ParamReal, S, "Real parameter");
    value_getter!(param_vec, ParamVec, SVec<S, D>, "Vec parameter");
    value_getter!(param_u32, ParamU32, u32, "u32 parameter");
    value_getter!(param_i32, ParamI32, i32, "i32 parameter");

    #[inline]
    pub fn neighbor_list(&self, k: usize) -> NeighborCsr<'a> {
        self.neighbors[k]
    }

    /// Run `chunk(lo, hi)` over rayon for consecutive ranges of 256 particles. Generated
    /// kernels loop over a chunk's particles in a closure of their own body, so that the
    /// loop and the stores are compiled with the body's target features (`KernelCopy`): a
    /// closure inherits them from the function it is written in, not from its caller.
    pub fn for_each_chunk(&self, chunk: impl Fn(u32, u32) + Sync + Send) {
        let n = self.n;
        (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .for_each(|c| chunk((c * CHUNK) as u32, ((c + 1) * CHUNK).min(n) as u32));
    }

    /// Run `body(i)` for every particle; `body` returns the values of the kernel's outputs,
    /// which are stored at `i` in `outs`.
    pub fn for_each_out<O: OutSet>(&self, outs: O, body: impl Fn(u32) -> O::Values + Sync + Send) {
        let outs = &outs;
        self.for_each_chunk(|lo, hi| {
            for i in lo..hi {
                outs.store(i, body(i));
            }
        });
    }

    /// A reduction with a fixed, schedule-independent order: `block(lo, hi)` reduces each
    /// range of 4096 particles (from the identity, in particle order; see `for_each_chunk`
    /// for why the caller writes that loop), and the blocks are combined with `op` in order.
    pub fn reduce_blocks<T: Copy + Send + Sync>(
        &self,
        identity: T,
        op: impl Fn(T, T) -> T + Sync + Send,
        block: impl Fn(u32, u32) -> T + Sync + Send,
    ) -> T {
        let n = self.n;
        let blocks: Vec<T> = (0..n.div_ceil(REDUCE_BLOCK))
            .into_par_iter()
            .map(|b| block((b * REDUCE_BLOCK) as u32, ((b + 1) * REDUCE_BLOCK).min(n) as u32))
            .collect();
        blocks.into_iter().fold(identity, &op)
    }

    /// A reduction over all particles of `value(i)`, in the order of `reduce_blocks`.
    pub fn reduce<T: Copy + Send + Sync>(
        &self,
        identity: T,
        op: impl Fn(T, T) -> T + Sync + Send,
        value: impl Fn(u32) -> T + Sync + Send,
    ) -> T {
        self.reduce_blocks(identity, &op, |lo, hi| {
            (lo..hi).fold(identity, |acc, i| op(acc, value(i)))
        })
    }
}

/// A tuple of output columns written together, one value each per particle.
pub trait OutSet: Sync {
    type Values;
    fn store(&self, i: u32, v: Self::Values);
}

impl OutSet for () {
    type Values = ();
    #[inline(always)]
    fn store(&self, _i: u32, _v: ()) {}
}

macro_rules! out_set_tuple {
    ($($t:ident $idx:tt),+) => {
        impl<'a, $($t: Send + Sync),+> OutSet for ($(&OutCol<'a, $t>,)+) {
            type Values = ($($t,)+);
            #[inline(always)]
            fn store(&self, i: u32, v: Self::Values) {
                $( self.$idx.set(i, v.$idx); )+
            }
        }
    };
}
out_set_tuple!(A 0);
out_set_tuple!(A 0, B 1);
out_set_tuple!(A 0, B 1, C 2);
out_set_tuple!(A 0, B 1, C 2, E 3);
out_set_tuple!(A 0, B 1, C 2, E 3, F 4);
out_set_tuple!(A 0, B 1, C 2, E 3, F 4, G 5);
out_set_tuple!(A 0, B 1, C 2, E 3, F 4, G 5, H 6);
out_set_tuple!(A 0, B 1, C 2, E 3, F 4, G 5, H 6, J 7);
