//! What `#[kernel]` and `#[func]` emit besides code: the facts about a kernel's data flow
//! that the runtime allocates, binds and validates from.

use crate::cpu_launch::CpuKernelFn;

/// Element type of a field, array or parameter: the DSL's `Real`, `Vec`, `u32`, `i32`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ElemType {
    Real,
    Vec,
    U32,
    I32,
}

impl ElemType {
    pub fn dsl_name(self) -> &'static str {
        match self {
            ElemType::Real => "Real",
            ElemType::Vec => "Vec",
            ElemType::U32 => "u32",
            ElemType::I32 => "i32",
        }
    }
    /// Bytes per element on the CPU for scalar size `scalar_bytes` and dimension `dim`.
    pub fn host_bytes(self, scalar_bytes: usize, dim: u32) -> usize {
        match self {
            ElemType::Real => scalar_bytes,
            ElemType::Vec => scalar_bytes * dim as usize,
            ElemType::U32 | ElemType::I32 => 4,
        }
    }
}

/// How a kernel parameter is accessed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ParamKind {
    /// Per-particle, read only, at `i`, at a neighbour or at any computed index.
    Field,
    /// Per-particle, written (then readable) at `i` only; starts at zero in each launch.
    Out,
    /// Per-particle, read and written at `i` only.
    InOut,
    /// A uniform value, read by name.
    Param,
    /// A read-only array of any length (cell tables), read at any computed index.
    Array,
    /// A `u32`/`i32` array written at computed indices; the author guarantees distinct
    /// indices (a repeated index is a race with an unspecified winner, never undefined behaviour).
    Scatter,
    /// One value per pair of the kernel's own neighbour list (parallel to the list), read
    /// at a neighbour: a quantity of the pair kept between kernels, e.g. grad W_ij.
    Pair,
    /// One value per pair of the kernel's own neighbour list, written at a neighbour; each
    /// pair slot belongs to the particle whose list holds it, so the writes never race.
    PairOut,
}

impl ParamKind {
    /// Whether a launch binds a buffer (as opposed to a uniform value) for this parameter.
    pub fn is_buffer(self) -> bool {
        !matches!(self, ParamKind::Param)
    }
    /// Whether the kernel writes the buffer.
    pub fn writes(self) -> bool {
        matches!(
            self,
            ParamKind::Out | ParamKind::InOut | ParamKind::Scatter | ParamKind::PairOut
        )
    }
}

/// One kernel parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamMeta {
    pub name: &'static str,
    pub kind: ParamKind,
    pub ty: ElemType,
    /// The particle set the field belongs to: `None` for the set the kernel runs over,
    /// `Some(tag)` for a second set (`Field<Vec, Boundary>`).
    pub set: Option<&'static str>,
    /// Read at `i` in the body.
    pub read_at_i: bool,
    /// Read at a neighbour or computed index in the body.
    pub read_at_other: bool,
    /// Written in the body.
    pub written: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ReduceOp {
    Sum,
    Max,
    Min,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ReduceMeta {
    pub op: ReduceOp,
    pub ty: ElemType,
}

/// A `#[func]` helper: its WGSL and the helpers it calls.
#[derive(Debug)]
pub struct FuncMeta {
    pub name: &'static str,
    /// The WGSL function definition (`fn fn_<name>(...) -> ... { ... }`).
    pub wgsl: &'static str,
    pub calls: &'static [&'static FuncMeta],
}

/// Everything known about one kernel.
pub struct KernelMeta {
    pub name: &'static str,
    /// Source location, for error messages.
    pub source: &'static str,
    pub params: &'static [ParamMeta],
    pub reduce: Option<ReduceMeta>,
    /// The neighbour sets the body iterates, in binding order: `None` is `neighbors()`
    /// (the kernel's own set), `Some(tag)` is `neighbors_in(tag)`.
    pub neighbor_sets: &'static [Option<&'static str>],
    /// Whether the body calls the scene's signed distance function.
    pub uses_sdf: bool,
    /// The statements of the WGSL entry point after `i` is defined (see `wgsl_module`).
    pub wgsl_body: &'static str,
    /// The `#[func]` helpers the body calls directly.
    pub calls: &'static [&'static FuncMeta],
    /// The loops of the body the CPU code runs in batches of pairs, vectorised (the loops
    /// whose pair terms cost a division or a square root; docs/dsl.md).
    pub cpu_batched_loops: u32,
    pub cpu_f32_2: CpuKernelFn<f32, 2>,
    pub cpu_f32_3: CpuKernelFn<f32, 3>,
    pub cpu_f64_2: CpuKernelFn<f64, 2>,
    pub cpu_f64_3: CpuKernelFn<f64, 3>,
}

impl std::fmt::Debug for KernelMeta {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KernelMeta")
            .field("name", &self.name)
            .field("params", &self.params)
            .field("reduce", &self.reduce)
            .field("neighbor_sets", &self.neighbor_sets)
            .field("uses_sdf", &self.uses_sdf)
            .finish()
    }
}

impl KernelMeta {
    pub fn param(&self, name: &str) -> Option<(usize, &ParamMeta)> {
        self.params.iter().enumerate().find(|(_, p)| p.name == name)
    }
    /// Names of the per-particle fields the kernel reads (at any index).
    pub fn fields_read(&self) -> impl Iterator<Item = &ParamMeta> {
        self.params
            .iter()
            .filter(|p| p.kind.is_buffer() && (p.read_at_i || p.read_at_other) && p.kind != ParamKind::Out)
    }
    /// Parameters the kernel writes.
    pub fn fields_written(&self) -> impl Iterator<Item = &ParamMeta> {
        self.params.iter().filter(|p| p.kind.writes())
    }
    /// Whether the body iterates the neighbours of its own set.
    pub fn uses_neighbors(&self) -> bool {
        self.neighbor_sets.iter().any(|s| s.is_none())
    }
    /// All `#[func]` helpers reachable from the body, each once, sorted by name.
    pub fn all_funcs(&self) -> Vec<&'static FuncMeta> {
        let mut out: Vec<&'static FuncMeta> = Vec::new();
        let mut stack: Vec<&'static FuncMeta> = self.calls.to_vec();
        while let Some(f) = stack.pop() {
            if out.iter().any(|g| std::ptr::eq(*g, f)) {
                continue;
            }
            out.push(f);
            stack.extend(f.calls.iter().copied());
        }
        out.sort_by_key(|f| f.name);
        out
    }
}
