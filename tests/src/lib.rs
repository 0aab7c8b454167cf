//! The harness of adasph's cross-crate tests.
//!
//! - [`all_kernels`]: every `#[kernel]` of the project (`adasph_solvers::kernels()`), and
//!   [`kernels_declared_in`], which finds the kernels in the source so that a test can check
//!   that the registry is complete;
//! - [`cross_backend!`]: one test body instantiated for `cpu-f64`, `cpu` and `gpu` (the
//!   pattern of CubeCL's `runtime_tests`), comparing every backend's [`Outputs`] with the
//!   others under the tolerances of [`F32_VS_F64`] and [`GPU_VS_CPU`];
//! - fixtures: lattices, particles on an exact binary grid, particle sets, and the neighbour
//!   list built once on `cpu-f64` and uploaded unchanged to every backend;
//! - an independent implementation of the SPH kernel functions (Dehnen & Aly 2012, Table 1,
//!   from ../shared/refs/sph_kernels/PROVENANCE.md), not the project's.

use adasph_runtime::{
    Backend, BackendSelector, BufferId, ElemType, FieldPlan, HostData, KernelMeta, NeighborBuffers, ParticleSet,
    ReduceValue, SphKernelKind,
};
use adasph_solvers::neighbors::NeighborSearch;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub use adasph_backends::test_backend;

// ---------------------------------------------------------------------------------------
// The kernel registry
// ---------------------------------------------------------------------------------------

/// Every kernel of the project, in registry order. The list itself is
/// `adasph_solvers::kernels()` (one line per kernel, next to the modules; the facade's
/// `adasph shaders` uses it too), so that there is one registry to keep complete:
/// `registry_lists_every_kernel_declared_in_solvers` (tests/tests/shaders.rs) fails when a
/// `#[kernel]` in solvers/src is missing from it, and the shader and cross-backend sweeps
/// cover every kernel in it.
pub fn all_kernels() -> Vec<&'static KernelMeta> {
    adasph_solvers::kernels()
}

/// A kernel of [`all_kernels`] by name.
pub fn kernel_named(name: &str) -> &'static KernelMeta {
    all_kernels()
        .into_iter()
        .find(|k| k.name == name)
        .unwrap_or_else(|| panic!("no kernel `{name}` in the registry"))
}

/// The directory of a workspace crate (`solvers`, `runtime`, ...).
pub fn workspace_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// Whether a (trimmed) line is a `#[kernel]` / `#[kernel(..)]` / `#[path::kernel]` attribute.
fn is_kernel_attribute(line: &str) -> bool {
    let Some(rest) = line.strip_prefix("#[") else {
        return false;
    };
    let path: String = rest
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
        .collect();
    let after = &rest[path.len()..];
    path.rsplit("::").next() == Some("kernel") && (after.starts_with(']') || after.starts_with('('))
}

/// The name of the first `fn` at or after the start of `lines`.
fn next_fn_name<'a>(lines: impl Iterator<Item = &'a str>) -> Option<String> {
    for line in lines {
        let mut words = line
            .split(|c: char| c.is_whitespace() || c == '(' || c == '<')
            .filter(|w| !w.is_empty());
        while let Some(w) = words.next() {
            if w == "fn" {
                return words.next().map(str::to_string);
            }
        }
    }
    None
}

/// The kernels declared in the Rust sources under `<crate_dir>/src`, as the module paths
/// `#[kernel]` records in `KernelMeta::source` (`adasph_solvers::neighbors::grid::cell_keys`),
/// found by reading the files at test time: a `#[kernel]` attribute line, then the next
/// `fn` name. Kernels in inline `mod { }` blocks would get the file's module path.
pub fn kernels_declared_in(crate_dir: &Path, crate_name: &str) -> Vec<String> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|e| e == "rs") {
                out.push(p);
            }
        }
    }
    let src = crate_dir.join("src");
    let mut files = Vec::new();
    walk(&src, &mut files);
    let mut found = Vec::new();
    for file in files {
        let rel = file.strip_prefix(&src).unwrap();
        let mut module: Vec<String> = vec![crate_name.to_string()];
        let comps: Vec<String> = rel
            .components()
            .map(|c| c.as_os_str().to_string_lossy().into_owned())
            .collect();
        for (k, c) in comps.iter().enumerate() {
            if k + 1 < comps.len() {
                module.push(c.clone());
            } else {
                let stem = c.trim_end_matches(".rs");
                if !matches!(stem, "lib" | "mod" | "main") {
                    module.push(stem.to_string());
                }
            }
        }
        let text = std::fs::read_to_string(&file).unwrap();
        let lines: Vec<&str> = text.lines().map(str::trim).collect();
        for (k, line) in lines.iter().enumerate() {
            if is_kernel_attribute(line) {
                let name = next_fn_name(lines[k + 1..].iter().copied())
                    .unwrap_or_else(|| panic!("{}:{}: `#[kernel]` without a fn", file.display(), k + 1));
                found.push(format!("{}::{name}", module.join("::")));
            }
        }
    }
    found.sort();
    found
}

// ---------------------------------------------------------------------------------------
// An independent SPH kernel function (Dehnen & Aly 2012, Table 1)
// ---------------------------------------------------------------------------------------

/// W(r, H) = C / H^d w(q), q = r / H, W = 0 for q >= 1, written from
/// ../shared/refs/sph_kernels/PROVENANCE.md (not from the project's `sph_kernel`).
pub fn reference_w(kind: SphKernelKind, dim: u32, r: f64, support: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let q = r / support;
    if q >= 1.0 {
        return 0.0;
    }
    let (c, w) = match kind {
        // Wendland C4: w = (1-q)^6 (1 + 6q + 35q^2/3); C = 9/pi (2-D), 495/(32 pi) (3-D).
        SphKernelKind::WendlandC4 => (
            if dim == 2 { 9.0 / pi } else { 495.0 / (32.0 * pi) },
            (1.0 - q).powi(6) * (1.0 + 6.0 * q + 35.0 * q * q / 3.0),
        ),
        // M4 cubic: w = (1-q)^3 - 4 (1/2 - q)^3_+; C = 80/(7 pi) (2-D), 16/pi (3-D).
        SphKernelKind::CubicSpline => (
            if dim == 2 { 80.0 / (7.0 * pi) } else { 16.0 / pi },
            (1.0 - q).powi(3) - 4.0 * (0.5 - q).max(0.0).powi(3),
        ),
    };
    c / support.powi(dim as i32) * w
}

/// The shape w(q) and its derivative w'(q) of Dehnen & Aly's Table 1, differentiated here
/// by the product rule (not the project's simplified forms).
fn reference_shape(kind: SphKernelKind, q: f64) -> (f64, f64) {
    match kind {
        SphKernelKind::WendlandC4 => {
            let t = 1.0 - q;
            let p = 1.0 + 6.0 * q + 35.0 * q * q / 3.0;
            (t.powi(6) * p, -6.0 * t.powi(5) * p + t.powi(6) * (6.0 + 70.0 * q / 3.0))
        }
        SphKernelKind::CubicSpline => {
            let b = (0.5 - q).max(0.0);
            (
                (1.0 - q).powi(3) - 4.0 * b.powi(3),
                -3.0 * (1.0 - q).powi(2) + 12.0 * b * b,
            )
        }
    }
}

fn reference_norm(kind: SphKernelKind, dim: u32) -> f64 {
    let pi = std::f64::consts::PI;
    match (kind, dim) {
        (SphKernelKind::WendlandC4, 2) => 9.0 / pi,
        (SphKernelKind::WendlandC4, _) => 495.0 / (32.0 * pi),
        (SphKernelKind::CubicSpline, 2) => 80.0 / (7.0 * pi),
        (SphKernelKind::CubicSpline, _) => 16.0 / pi,
    }
}

/// grad W(r, H) / |r| = C / H^(d+2) w'(q) / q (its limit at r = 0 by a one-sided difference
/// is not needed: w'(q)/q has a finite limit that both kernels reach polynomially).
pub fn reference_grad_w_over_r(kind: SphKernelKind, dim: u32, r: f64, support: f64) -> f64 {
    let q = r / support;
    if q >= 1.0 {
        return 0.0;
    }
    let c = reference_norm(kind, dim);
    let g = if q > 0.0 {
        reference_shape(kind, q).1 / q
    } else {
        // lim w'(q)/q = w''(0): Wendland C4 -56/3, cubic spline -6.
        match kind {
            SphKernelKind::WendlandC4 => -56.0 / 3.0,
            SphKernelKind::CubicSpline => -6.0,
        }
    };
    c / support.powi(dim as i32 + 2) * g
}

/// dW/dh at fixed r for W = C h^-d w(r / h): -C / h^(d+1) (d w(q) + q w'(q)).
pub fn reference_dw_dh(kind: SphKernelKind, dim: u32, r: f64, support: f64) -> f64 {
    let q = r / support;
    if q >= 1.0 {
        return 0.0;
    }
    let (w, dw) = reference_shape(kind, q);
    -reference_norm(kind, dim) / support.powi(dim as i32 + 1) * (dim as f64 * w + q * dw)
}

/// The integral of [`reference_w`] over the plane or space (composite Simpson in r): 1 for a
/// correctly normalised kernel.
pub fn reference_w_integral(kind: SphKernelKind, dim: u32) -> f64 {
    let n = 20_000;
    let step = 1.0 / n as f64;
    let f = |r: f64| {
        let shell = if dim == 2 {
            2.0 * std::f64::consts::PI * r
        } else {
            4.0 * std::f64::consts::PI * r * r
        };
        shell * reference_w(kind, dim, r, 1.0)
    };
    let mut s = f(0.0) + f(1.0);
    for k in 1..n {
        s += f(k as f64 * step) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * step / 3.0
}

/// sum over integer offsets k of W(|k| dx, H) on a lattice of spacing `dx`: the density of an
/// interior particle of a lattice of unit mass particles.
pub fn lattice_sum(kind: SphKernelKind, dim: u32, dx: f64, support: f64) -> f64 {
    let reach = (support / dx).ceil() as i64 + 1;
    let zr = if dim == 2 { 0 } else { reach };
    let mut sum = 0.0;
    for a in -reach..=reach {
        for b in -reach..=reach {
            for c in -zr..=zr {
                let r = dx * ((a * a + b * b + c * c) as f64).sqrt();
                sum += reference_w(kind, dim, r, support);
            }
        }
    }
    sum
}

// ---------------------------------------------------------------------------------------
// Fixtures
// ---------------------------------------------------------------------------------------

/// splitmix64: a small deterministic generator (the same sequence on every platform).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n`.
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Particles of one set: positions (`dim` values each), support radii, masses, and the
/// domain of the neighbour search.
#[derive(Clone, Debug)]
pub struct Particles {
    pub dim: u32,
    pub x: Vec<f64>,
    pub h: Vec<f64>,
    pub m: Vec<f64>,
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Particles {
    pub fn len(&self) -> usize {
        self.h.len()
    }
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }
    pub fn pos(&self, i: usize) -> &[f64] {
        let d = self.dim as usize;
        &self.x[i * d..(i + 1) * d]
    }
}

/// A lattice of `per_axis^dim` points `(k + 1/2) dx`, k = 0..per_axis, with support `support`
/// and mass `rho0 dx^dim`.
pub fn lattice(dim: u32, per_axis: usize, dx: f64, support: f64, rho0: f64) -> Particles {
    let total = per_axis.pow(dim);
    let mut x = Vec::with_capacity(total * dim as usize);
    for k in 0..total {
        let mut rest = k;
        for _ in 0..dim {
            x.push((rest % per_axis) as f64 * dx + 0.5 * dx);
            rest /= per_axis;
        }
    }
    let extent = per_axis as f64 * dx;
    let hi = if dim == 2 { [extent, extent, 1.0] } else { [extent; 3] };
    Particles {
        dim,
        x,
        h: vec![support; total],
        m: vec![rho0 * dx.powi(dim as i32); total],
        lo: [0.0; 3],
        hi,
    }
}

/// Grid of the exact fixture: coordinates are odd multiples of 2^-13 in (0, 1), support radii
/// and masses multiples of 2^-12. Differences of coordinates are multiples of 2^-12 and
/// their squares and sums (below 2^23 units of 2^-24) are exact in f32, so every backend
/// decides `|r|^2 < h_ij^2` exactly alike; and since the cell size (the largest support, a
/// multiple of 2^-12) never divides an odd multiple of 2^-13, no particle lies on a cell
/// face, so every backend finds the same cells.
pub const EXACT_UNIT: f64 = 1.0 / 4096.0;

/// `n` random particles on the exact grid of [`EXACT_UNIT`] in the unit square or cube, with
/// support radii in `[h_lo, h_hi]` and masses in [0.5, 1.5], all exactly representable in f32.
pub fn random_exact_particles(dim: u32, n: usize, h_lo: f64, h_hi: f64, seed: u64) -> Particles {
    let mut rng = Rng::new(seed);
    let x = (0..n * dim as usize)
        .map(|_| (2 * rng.below(4096) + 1) as f64 * 0.5 * EXACT_UNIT)
        .collect();
    let units = |lo: f64, hi: f64, rng: &mut Rng| {
        let a = (lo / EXACT_UNIT).round() as u64;
        let b = (hi / EXACT_UNIT).round() as u64;
        (a + rng.below(b - a + 1)) as f64 * EXACT_UNIT
    };
    let h = (0..n).map(|_| units(h_lo, h_hi, &mut rng)).collect();
    let m = (0..n).map(|_| units(0.5, 1.5, &mut rng)).collect();
    Particles {
        dim,
        x,
        h,
        m,
        lo: [0.0; 3],
        hi: [1.0; 3],
    }
}

/// A particle set holding exactly the named columns, uploaded.
pub fn make_set(backend: &mut dyn Backend, name: &str, columns: &[(&str, HostData)]) -> ParticleSet {
    let mut plan = FieldPlan::new(name);
    for (field, data) in columns {
        plan.initialise(field, data.elem_type()).unwrap();
    }
    let len = columns.first().map_or(0, |(_, d)| d.len(backend.dim()));
    let set = ParticleSet::allocate(backend, &plan, len).unwrap();
    for (field, data) in columns {
        set.upload(backend, field, data).unwrap();
    }
    set
}

/// A `u32` buffer holding `data` (at least one element).
pub fn upload_u32(backend: &mut dyn Backend, data: &[u32]) -> BufferId {
    let id = backend.alloc(ElemType::U32, data.len().max(1)).unwrap();
    let mut v = data.to_vec();
    v.resize(data.len().max(1), 0);
    backend.upload(id, &HostData::U32(v)).unwrap();
    id
}

pub fn download_u32(backend: &mut dyn Backend, id: BufferId) -> Vec<u32> {
    backend.download(id).unwrap().as_u32().expect("a u32 buffer").to_vec()
}

pub fn download_real(backend: &mut dyn Backend, id: BufferId) -> Vec<f64> {
    backend
        .download(id)
        .unwrap()
        .as_real()
        .expect("a Real or Vec buffer")
        .to_vec()
}

/// Particles sorted by the neighbour search and their neighbour list in CSR form.
#[derive(Clone, Debug)]
pub struct NeighborFixture {
    pub particles: Particles,
    /// `n + 1` entries.
    pub offsets: Vec<u32>,
    pub list: Vec<u32>,
}

impl NeighborFixture {
    pub fn neighbors(&self, i: usize) -> &[u32] {
        &self.list[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
    /// The largest neighbour count.
    pub fn max_neighbors(&self) -> usize {
        self.offsets
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .max()
            .unwrap_or(0)
    }
    /// Upload the list unchanged to `backend`.
    pub fn upload_list(&self, backend: &mut dyn Backend) -> NeighborBuffers {
        NeighborBuffers {
            offsets: upload_u32(backend, &self.offsets),
            list: upload_u32(backend, &self.list),
        }
    }
}

/// Sort `p` and build its neighbour list ONCE, on `cpu-f64`: uploading the result to every
/// backend makes every backend visit the same neighbours in the same order.
pub fn neighbors_on_cpu_f64(p: &Particles) -> NeighborFixture {
    let dim = p.dim;
    let mut backend = test_backend(BackendSelector::CpuF64, dim).expect("the CPU backend always exists");
    let b = backend.as_mut();
    let mut set = make_set(
        b,
        "fixture",
        &[
            ("x", HostData::Vec(p.x.clone())),
            ("h", HostData::Real(p.h.clone())),
            ("m", HostData::Real(p.m.clone())),
        ],
    );
    let mut search = NeighborSearch::new(dim, p.lo, p.hi);
    let nb = search.update(b, &mut set).unwrap();
    let n = p.len();
    let mut offsets = download_u32(b, nb.offsets);
    offsets.truncate(n + 1);
    let mut list = download_u32(b, nb.list);
    list.truncate(offsets[n] as usize);
    let get = |b: &mut dyn Backend, f: &str| set.download(b, f).unwrap().as_real().unwrap().to_vec();
    let particles = Particles {
        dim,
        x: get(b, "x"),
        h: get(b, "h"),
        m: get(b, "m"),
        lo: p.lo,
        hi: p.hi,
    };
    search.release(b);
    NeighborFixture {
        particles,
        offsets,
        list,
    }
}

// ---------------------------------------------------------------------------------------
// Outputs and their comparison
// ---------------------------------------------------------------------------------------

/// A tolerance: `|a - b| <= max(rel * max(|a|, |b|), abs)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    pub rel: f64,
    pub abs: f64,
}

impl Tolerance {
    pub const EXACT: Tolerance = Tolerance { rel: 0.0, abs: 0.0 };
    pub fn allows(&self, a: f64, b: f64) -> bool {
        (a - b).abs() <= (self.rel * a.abs().max(b.abs())).max(self.abs)
    }
    /// The sum of two tolerances (for a comparison through an intermediate result).
    pub fn plus(self, o: Tolerance) -> Tolerance {
        Tolerance {
            rel: self.rel + o.rel,
            abs: self.abs + o.abs,
        }
    }
}

/// The unit roundoff of f32, 2^-24.
pub const F32_UNIT_ROUNDOFF: f64 = 1.0 / 16_777_216.0;

/// GPU against CPU f32, the same kernel over the same particles and neighbour order:
/// DESIGN.md section 2's working bound, 1e-5 relative, or 1e-6 absolute near zero.
pub const GPU_VS_CPU: Tolerance = Tolerance { rel: 1e-5, abs: 1e-6 };

/// The default bound of CPU f32 against CPU f64 for an output computed from f32-exact
/// inputs with a few dozen roundings: 64 u = 3.8e-6 relative.
pub const F32_VS_F64: Tolerance = Tolerance {
    rel: 64.0 * F32_UNIT_ROUNDOFF,
    abs: 1e-6,
};

/// The f32 bound of a sum of `terms` positive terms, each of which takes up to 32
/// roundings to evaluate (`r`, `|r|^2`, `sqrt`, `1/h`, `q`, the polynomial, `C/h^d`, `m W`):
/// recursive summation of n positive terms is within (n - 1) u of the exact sum (Higham,
/// *Accuracy and Stability of Numerical Algorithms*, 2nd ed., eq. 4.4), and each term within
/// ~32 u of its exact value, so the f32 sum is within (n + 32) u relative of the f64 one
/// (for n = 113, 145 u = 8.6e-6).
pub fn positive_sum_bound(terms: usize) -> Tolerance {
    Tolerance {
        rel: (terms as f64 + 32.0) * F32_UNIT_ROUNDOFF,
        abs: 0.0,
    }
}

/// One named result of a test body.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    /// Floating-point results (Real or flattened Vec): CPU f32 within `f64_bound` of CPU f64,
    /// GPU within `gpu_bound` of CPU f32 (and within the sum of both of CPU f64).
    Real {
        data: Vec<f64>,
        f64_bound: Tolerance,
        gpu_bound: Tolerance,
    },
    /// Integer results, compared exactly on every backend.
    Int(Vec<i64>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    pub name: String,
    pub values: Values,
}

/// What one test body returns on one backend: named results, in the order computed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Outputs {
    pub items: Vec<Output>,
}

impl Outputs {
    pub fn new() -> Self {
        Self::default()
    }
    /// Floating-point results; CPU f32 must agree with CPU f64 within `f64_bound`, the GPU
    /// with CPU f32 within [`GPU_VS_CPU`].
    pub fn real(&mut self, name: impl Into<String>, data: &[f64], f64_bound: Tolerance) -> &mut Self {
        self.real_with(name, data, f64_bound, GPU_VS_CPU)
    }
    /// Floating-point results with an explicit GPU bound (a reduction in another order, say).
    pub fn real_with(
        &mut self,
        name: impl Into<String>,
        data: &[f64],
        f64_bound: Tolerance,
        gpu_bound: Tolerance,
    ) -> &mut Self {
        self.items.push(Output {
            name: name.into(),
            values: Values::Real {
                data: data.to_vec(),
                f64_bound,
                gpu_bound,
            },
        });
        self
    }
    /// Integer results, equal on every backend.
    pub fn ints<T: Copy + Into<i64>>(&mut self, name: impl Into<String>, data: &[T]) -> &mut Self {
        self.items.push(Output {
            name: name.into(),
            values: Values::Int(data.iter().map(|&v| v.into()).collect()),
        });
        self
    }
    /// A downloaded buffer (Real/Vec within `f64_bound`, integers exactly).
    pub fn host(&mut self, name: impl Into<String>, data: &HostData, f64_bound: Tolerance) -> &mut Self {
        match data {
            HostData::Real(v) | HostData::Vec(v) => self.real(name, v, f64_bound),
            HostData::U32(v) => self.ints(name, v),
            HostData::I32(v) => self.ints(name, v),
        }
    }
    /// A reduction's value.
    pub fn reduced(&mut self, name: impl Into<String>, v: &ReduceValue, f64_bound: Tolerance) -> &mut Self {
        match v {
            ReduceValue::None => self.ints(name, &[] as &[i64]),
            ReduceValue::Real(x) => self.real(name, &[*x], f64_bound),
            ReduceValue::Vec(x) => self.real(name, x, f64_bound),
            ReduceValue::U32(x) => self.ints(name, &[*x]),
            ReduceValue::I32(x) => self.ints(name, &[*x]),
        }
    }
}

/// The largest deviation of one output between two backends.
#[derive(Clone, Debug, PartialEq)]
pub struct Deviation {
    pub output: String,
    pub len: usize,
    /// Largest |a - b| / max(|a|, |b|) (0 where both are 0) and where.
    pub max_rel: f64,
    pub at_rel: usize,
    pub max_abs: f64,
    pub at_abs: usize,
    /// Largest |a - b| over the largest |a| (the norm-wise deviation).
    pub max_scaled: f64,
    /// Elements outside the tolerance, with the first of them.
    pub failures: usize,
    pub first_failure: Option<(usize, f64, f64)>,
    pub tolerance: Tolerance,
}

/// Compare `got` (backend `got_name`) with `want` (backend `want_name`) output by output:
/// integers exactly, floats within `tol(f64_bound, gpu_bound)` of the `want` side. Prints the largest deviations; returns the
/// description of every failure.
pub fn compare(
    label: &str,
    want_name: &str,
    want: &Outputs,
    got_name: &str,
    got: &Outputs,
    tol: impl Fn(Tolerance, Tolerance) -> Tolerance,
) -> Vec<String> {
    let mut errors = Vec::new();
    let mut floats: Vec<Deviation> = Vec::new();
    let (mut int_outputs, mut int_values) = (0, 0);
    let names = |o: &Outputs| o.items.iter().map(|i| i.name.clone()).collect::<Vec<_>>();
    if names(want) != names(got) {
        errors.push(format!(
            "{label}: {got_name} returned the outputs {:?}, {want_name} {:?}",
            names(got),
            names(want)
        ));
        return errors;
    }
    for (w, g) in want.items.iter().zip(&got.items) {
        match (&w.values, &g.values) {
            (Values::Int(a), Values::Int(b)) => {
                if a.len() != b.len() {
                    errors.push(format!(
                        "{label} `{}`: {got_name} has {} values, {want_name} {}",
                        w.name,
                        b.len(),
                        a.len()
                    ));
                    continue;
                }
                int_outputs += 1;
                int_values += a.len();
                let diff: Vec<usize> = (0..a.len()).filter(|&k| a[k] != b[k]).collect();
                if let Some(&k) = diff.first() {
                    errors.push(format!(
                        "{label} `{}`: {} of {} integers differ, first at [{k}]: {want_name} {}, {got_name} {}",
                        w.name,
                        diff.len(),
                        a.len(),
                        a[k],
                        b[k]
                    ));
                }
            }
            (
                Values::Real {
                    data: a,
                    f64_bound,
                    gpu_bound,
                },
                Values::Real { data: b, .. },
            ) => {
                if a.len() != b.len() {
                    errors.push(format!(
                        "{label} `{}`: {got_name} has {} values, {want_name} {}",
                        w.name,
                        b.len(),
                        a.len()
                    ));
                    continue;
                }
                let t = tol(*f64_bound, *gpu_bound);
                let d = deviation(&w.name, a, b, t);
                if let Some((k, x, y)) = d.first_failure {
                    errors.push(format!(
                        "{label} `{}`: {} of {} values outside rel {:.2e} / abs {:.1e}, first at [{k}]: {want_name} {x:.9e}, {got_name} {y:.9e} (max rel {:.3e})",
                        d.output, d.failures, d.len, t.rel, t.abs, d.max_rel
                    ));
                }
                floats.push(d);
            }
            _ => errors.push(format!("{label} `{}`: integer and float outputs mixed", w.name)),
        }
    }
    // One line per float output for small tests, a summary for large ones.
    if floats.len() <= 8 {
        for d in &floats {
            eprintln!(
                "{label} `{}` ({} values): {got_name} vs {want_name}: max rel {:.3e} at [{}], max abs {:.3e} \
                 (= {:.2e} of the largest |value|) (tolerance rel {:.2e}, abs {:.1e})",
                d.output, d.len, d.max_rel, d.at_rel, d.max_abs, d.max_scaled, d.tolerance.rel, d.tolerance.abs
            );
        }
    } else {
        let worst_rel = floats.iter().max_by(|a, b| a.max_rel.total_cmp(&b.max_rel));
        let worst_scaled = floats.iter().max_by(|a, b| a.max_scaled.total_cmp(&b.max_scaled));
        if let (Some(r), Some(s)) = (worst_rel, worst_scaled) {
            eprintln!(
                "{label}: {got_name} vs {want_name}: {} float outputs: largest elementwise rel {:.3e} (`{}`), largest \
                 |difference| / largest |value| {:.3e} (`{}`)",
                floats.len(),
                r.max_rel,
                r.output,
                s.max_scaled,
                s.output
            );
        }
    }
    if int_outputs > 0 {
        eprintln!(
            "{label}: {got_name} vs {want_name}: {int_outputs} integer outputs ({int_values} values) compared exactly"
        );
    }
    errors
}

/// The deviation of `b` from `a` elementwise.
pub fn deviation(name: &str, a: &[f64], b: &[f64], t: Tolerance) -> Deviation {
    let mut d = Deviation {
        output: name.to_string(),
        len: a.len(),
        max_rel: 0.0,
        at_rel: 0,
        max_abs: 0.0,
        at_abs: 0,
        max_scaled: 0.0,
        failures: 0,
        first_failure: None,
        tolerance: t,
    };
    for (k, (&x, &y)) in a.iter().zip(b).enumerate() {
        let abs = (x - y).abs();
        let scale = x.abs().max(y.abs());
        let rel = if scale > 0.0 { abs / scale } else { 0.0 };
        let nan = x.is_nan() != y.is_nan();
        if rel > d.max_rel || (nan && d.max_rel.is_finite()) {
            d.max_rel = if nan { f64::INFINITY } else { rel };
            d.at_rel = k;
        }
        if abs > d.max_abs {
            d.max_abs = abs;
            d.at_abs = k;
        }
        let same_nan = x.is_nan() && y.is_nan();
        if !same_nan && !t.allows(x, y) {
            d.failures += 1;
            if d.first_failure.is_none() {
                d.first_failure = Some((k, x, y));
            }
        }
    }
    let largest = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    d.max_scaled = if largest > 0.0 { d.max_abs / largest } else { d.max_abs };
    d
}

/// The body of a cross-backend test: runs on one backend in `dim` dimensions.
pub type Body = fn(&mut dyn Backend, u32) -> Outputs;

/// Run `body` on backend `sel` (and on the backends it is compared with) in 2-D and 3-D:
/// - `cpu-f64`: the body alone (its own assertions, e.g. against analytic values);
/// - `cpu`: CPU f32 against CPU f64 within each output's f64 bound;
/// - `gpu`: GPU against CPU f32 within each output's GPU bound ([`GPU_VS_CPU`] by default)
///   and against CPU f64 within the sum of both bounds; skipped (returns) without an adapter unless
///   `ADASPH_REQUIRE_GPU=1`.
pub fn run_cross(test: &str, sel: BackendSelector, body: Body) {
    let run = |s: BackendSelector, dim: u32| -> Option<Outputs> {
        let mut b = test_backend(s, dim)?;
        Some(body(b.as_mut(), dim))
    };
    let mut errors = Vec::new();
    for dim in [2u32, 3] {
        let label = format!("{test} {dim}-D");
        match sel {
            BackendSelector::CpuF64 => {
                let out = run(BackendSelector::CpuF64, dim).unwrap();
                eprintln!("{label}: cpu-f64: {} outputs", out.items.len());
            }
            BackendSelector::Cpu => {
                let reference = run(BackendSelector::CpuF64, dim).unwrap();
                let got = run(BackendSelector::Cpu, dim).unwrap();
                errors.extend(compare(&label, "cpu-f64", &reference, "cpu", &got, |f, _| f));
            }
            BackendSelector::Gpu => {
                let Some(mut gpu) = test_backend(BackendSelector::Gpu, dim) else {
                    eprintln!("{label}: gpu: skipped (no adapter)");
                    return;
                };
                let got = body(gpu.as_mut(), dim);
                drop(gpu);
                let cpu = run(BackendSelector::Cpu, dim).unwrap();
                let reference = run(BackendSelector::CpuF64, dim).unwrap();
                errors.extend(compare(&label, "cpu", &cpu, "gpu", &got, |_, g| g));
                errors.extend(compare(&label, "cpu-f64", &reference, "gpu", &got, |f, g| f.plus(g)));
            }
        }
    }
    if !errors.is_empty() {
        let mut msg = format!("{test} on {sel}: {} mismatches\n", errors.len());
        for e in &errors {
            let _ = writeln!(msg, "  {e}");
        }
        panic!("{msg}");
    }
}

/// One test body instantiated for every backend: `cross_backend!(name, |backend: &mut dyn
/// Backend, dim| -> Outputs { ... })` expands to a module `name` with the tests `cpu_f64`,
/// `cpu` and `gpu` (see [`run_cross`]). The body must not capture anything.
#[macro_export]
macro_rules! cross_backend {
    ($name:ident, $body:expr) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;

            const BODY: $crate::Body = $body;

            #[test]
            fn cpu_f64() {
                $crate::run_cross(stringify!($name), ::adasph_runtime::BackendSelector::CpuF64, BODY);
            }

            #[test]
            fn cpu() {
                $crate::run_cross(stringify!($name), ::adasph_runtime::BackendSelector::Cpu, BODY);
            }

            #[test]
            fn gpu() {
                $crate::run_cross(stringify!($name), ::adasph_runtime::BackendSelector::Gpu, BODY);
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compare_reports_differences() {
        let mut a = Outputs::new();
        a.ints("keys", &[1u32, 2, 3]).real("rho", &[1000.0, 0.0], F32_VS_F64);
        let same = a.clone();
        assert!(compare("t", "a", &a, "b", &same, |f, _| f).is_empty());

        let mut b = Outputs::new();
        b.ints("keys", &[1u32, 2, 4])
            .real("rho", &[1000.0 * (1.0 + 1e-3), 5e-7], F32_VS_F64);
        let errors = compare("t", "a", &a, "b", &b, |f, _| f);
        assert_eq!(errors.len(), 2, "{errors:?}");
        assert!(
            errors[0].contains("`keys`") && errors[0].contains("[2]"),
            "{}",
            errors[0]
        );
        assert!(
            errors[1].contains("`rho`") && errors[1].contains("1 of 2"),
            "{}",
            errors[1]
        );

        let mut c = Outputs::new();
        c.ints("other", &[1u32, 2, 3]);
        assert_eq!(compare("t", "a", &a, "c", &c, |f, _| f).len(), 1);
    }

    #[test]
    fn tolerance_and_nan() {
        assert!(GPU_VS_CPU.allows(1.0, 1.0 + 9e-6));
        assert!(!GPU_VS_CPU.allows(1.0, 1.0 + 2e-5));
        assert!(GPU_VS_CPU.allows(0.0, 9e-7));
        let d = deviation("x", &[f64::NAN, 1.0], &[f64::NAN, 1.0], Tolerance::EXACT);
        assert_eq!(d.failures, 0);
        let d = deviation("x", &[f64::NAN], &[1.0], GPU_VS_CPU);
        assert_eq!(d.failures, 1);
    }

    #[test]
    fn registry_has_no_duplicates() {
        let k = all_kernels();
        for (i, a) in k.iter().enumerate() {
            assert!(
                !k[i + 1..].iter().any(|b| std::ptr::eq(*a, *b)),
                "`{}` is listed twice",
                a.name
            );
        }
    }
}
