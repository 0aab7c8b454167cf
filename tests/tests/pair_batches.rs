//! Batched neighbour loops (macros/src/pair_batch.rs): a `neighbors()` loop whose pair terms
//! cost a division or a square root runs on the CPU in batches of sixteen pairs, the terms
//! of a batch computed first (vectorised) and then added up in the list's order. The results
//! must be the loop's as written, bit for bit:
//!
//! - `batched_terms` (the DFSPH factor's shape: sums of scalars, vectors and a count, a
//!   conditional sum, a per-pair store) on every CPU copy this machine runs, in f32 and f64,
//!   with both SPH kernel functions, against the same sums written here as a plain loop with
//!   the runtime's kernel functions in the same order of operations; the density also against
//!   direct f64 sums of the reference kernel functions of tests/src/lib.rs (the independent
//!   check of the values);
//! - neighbour counts from a particle alone to beyond three batches, so that batches end
//!   everywhere;
//! - the kernels' metadata names the batched loops: the solvers' costly loops are batched,
//!   their cheap ones (loads, multiplies, adds) and range loops are not.

use adasph_backends::cpu::CpuBackend;
use adasph_runtime::cpu_launch::KernelCopy;
use adasph_runtime::{
    Backend, CubicSpline, HostData, KernelLaunch, ParticleSet, SVec, Scalar, SphKernelFn, SphKernelKind, WendlandC4,
    kernel,
};
use adasph_tests::{
    NeighborFixture, download_real, download_u32, kernel_named, make_set, neighbors_on_cpu_f64, random_exact_particles,
    reference_w,
};

/// Sums over the neighbours, as the DFSPH factor adds them up.
#[kernel]
pub fn batched_terms(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Out<Real>,
    g: Out<Vec>,
    squares: Out<Real>,
    near: Out<u32>,
    near_w: Out<Real>,
    grad_ij: PairOut<Vec>,
) {
    let mut density = 0.0;
    let mut gradient = vec_zero();
    let mut sq = 0.0;
    let mut close = 0u32;
    let mut close_w = 0.0;
    for j in neighbors() {
        let r = x[i] - x[j];
        let hij = 0.5 * (h[i] + h[j]);
        density += m[j] * w(r, hij);
        let grad = grad_w(r, hij);
        grad_ij[j] = grad;
        gradient += m[j] * grad;
        sq += m[i] / m[j] * dot(grad, grad);
        if dot(r, r) < 0.25 * hij * hij {
            close += 1u32;
            close_w += w(r, hij);
        }
    }
    rho[i] = density;
    g[i] = gradient;
    squares[i] = sq;
    near[i] = close;
    near_w[i] = close_w;
}

const KINDS: [SphKernelKind; 2] = [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline];

/// Per particle: rho, g (3), squares, near, near_w; per pair: grad (3).
#[derive(Debug, PartialEq)]
struct Terms {
    rho: Vec<f64>,
    g: Vec<f64>,
    squares: Vec<f64>,
    near: Vec<u32>,
    near_w: Vec<f64>,
    grad: Vec<f64>,
}

/// `batched_terms` as a plain loop in `S`, the operations in the kernel's order.
fn terms_as_written<S: Scalar, K: SphKernelFn>(fx: &NeighborFixture) -> Terms {
    let p = &fx.particles;
    let x: Vec<SVec<S, 3>> = (0..p.len()).map(|a| SVec::from_f64(p.pos(a))).collect();
    let (m, h): (Vec<S>, Vec<S>) = (0..p.len()).map(|a| (S::from_f64(p.m[a]), S::from_f64(p.h[a]))).unzip();
    let mut t = Terms {
        rho: Vec::new(),
        g: Vec::new(),
        squares: Vec::new(),
        near: Vec::new(),
        near_w: Vec::new(),
        grad: Vec::new(),
    };
    for a in 0..p.len() {
        let (mut density, mut gradient, mut sq, mut close, mut close_w) =
            (S::ZERO, SVec::<S, 3>::zero(), S::ZERO, 0u32, S::ZERO);
        for &b in fx.neighbors(a) {
            let b = b as usize;
            let r = x[a] - x[b];
            let hij = S::from_f64(0.5) * (h[a] + h[b]);
            density += m[b] * K::w(r, hij);
            let grad = K::grad_w(r, hij);
            t.grad.extend(grad.0.iter().map(|c| c.to_f64()));
            gradient += grad * m[b];
            sq += m[a] / m[b] * grad.dot(grad);
            if r.dot(r) < S::from_f64(0.25) * hij * hij {
                close += 1;
                close_w += K::w(r, hij);
            }
        }
        t.rho.push(density.to_f64());
        t.g.extend(gradient.0.iter().map(|c| c.to_f64()));
        t.squares.push(sq.to_f64());
        t.near.push(close);
        t.near_w.push(close_w.to_f64());
    }
    t
}

/// Particles with 0 to about 60 neighbours: a dense random cloud, and a sparse one where
/// some particles have none.
fn fixture() -> NeighborFixture {
    let mut p = random_exact_particles(3, 700, 0.1, 0.3, 7);
    // A few particles far from the rest: one alone, two with only each other.
    // Odd multiples of 2^-13, as the fixture's grid (no particle on a cell face).
    let odd = 1.0 / 8192.0;
    for (k, c) in [[3.0, 3.0, 3.0], [5.0, 5.0, 5.0], [5.0625, 5.0, 5.0]]
        .iter()
        .enumerate()
    {
        p.x.extend(c.iter().map(|v| v + odd));
        p.h.push(0.125);
        p.m.push(p.m[k]);
    }
    p.hi = [6.0; 3];
    neighbors_on_cpu_f64(&p)
}

fn backend_for(double: bool, copy: KernelCopy) -> Box<dyn Backend> {
    if double {
        Box::new(CpuBackend::<f64, 3>::new().with_kernel_copy(copy))
    } else {
        Box::new(CpuBackend::<f32, 3>::new().with_kernel_copy(copy))
    }
}

fn run_terms(backend: &mut dyn Backend, fx: &NeighborFixture) -> Terms {
    let p = &fx.particles;
    let n = p.len();
    let set: ParticleSet = make_set(
        backend,
        "fluid",
        &[
            ("x", HostData::Vec(p.x.clone())),
            ("h", HostData::Real(p.h.clone())),
            ("m", HostData::Real(p.m.clone())),
            ("rho", HostData::Real(vec![0.0; n])),
            ("g", HostData::Vec(vec![0.0; 3 * n])),
            ("squares", HostData::Real(vec![0.0; n])),
            ("near", HostData::U32(vec![0; n])),
            ("near_w", HostData::Real(vec![0.0; n])),
        ],
    );
    let nb = fx.upload_list(backend);
    let grad = backend.alloc(adasph_runtime::ElemType::Vec, fx.list.len()).unwrap();
    KernelLaunch::new(&batched_terms, &set)
        .buffer("grad_ij", grad)
        .neighbors(None, nb)
        .run(backend)
        .unwrap();
    let get = |b: &mut dyn Backend, f: &str| download_real(b, set.buffer(f).unwrap());
    Terms {
        rho: get(backend, "rho"),
        g: get(backend, "g"),
        squares: get(backend, "squares"),
        near: download_u32(backend, set.buffer("near").unwrap()),
        near_w: get(backend, "near_w"),
        grad: download_real(backend, grad),
    }
}

/// `got` equals `want` bit for bit; else the first element that differs.
fn assert_same_bits(label: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{label}: length");
    if let Some(k) = (0..got.len()).find(|&k| got[k].to_bits() != want[k].to_bits()) {
        panic!(
            "{label}: element {k} is {:e}, the loop as written gives {:e}",
            got[k], want[k]
        );
    }
}

fn copies_here() -> Vec<KernelCopy> {
    let copies: Vec<KernelCopy> = KernelCopy::ALL.into_iter().filter(|c| c.runs_here()).collect();
    for copy in KernelCopy::ALL {
        if !copies.contains(&copy) {
            eprintln!(
                "note: this CPU lacks {}; its batched loops are not tested here",
                copy.name()
            );
        }
    }
    copies
}

#[test]
fn batched_neighbor_sums_are_the_loop_as_written() {
    let fx = fixture();
    let counts: Vec<usize> = (0..fx.particles.len()).map(|a| fx.neighbors(a).len()).collect();
    // The list holds the pair (i, i): 1 is a particle alone, 2 one with one neighbour.
    assert!(
        counts.contains(&1) && counts.contains(&2),
        "particles with none or one neighbour"
    );
    for (lo, hi) in [(1, 15), (16, 16), (17, 31), (33, 47), (49, 200)] {
        assert!(
            counts.iter().any(|c| (lo..=hi).contains(c)),
            "a neighbour count in {lo}..={hi}"
        );
    }
    let p = &fx.particles;
    for kind in KINDS {
        for double in [false, true] {
            let want = match (kind, double) {
                (SphKernelKind::WendlandC4, false) => terms_as_written::<f32, WendlandC4>(&fx),
                (SphKernelKind::WendlandC4, true) => terms_as_written::<f64, WendlandC4>(&fx),
                (SphKernelKind::CubicSpline, false) => terms_as_written::<f32, CubicSpline>(&fx),
                (SphKernelKind::CubicSpline, true) => terms_as_written::<f64, CubicSpline>(&fx),
            };
            // The values themselves, against direct f64 sums of the reference kernel.
            for a in 0..p.len() {
                let direct: f64 = fx
                    .neighbors(a)
                    .iter()
                    .map(|&b| {
                        let b = b as usize;
                        let d = p
                            .pos(a)
                            .iter()
                            .zip(p.pos(b))
                            .map(|(u, v)| (u - v) * (u - v))
                            .sum::<f64>()
                            .sqrt();
                        p.m[b] * reference_w(kind, 3, d, 0.5 * (p.h[a] + p.h[b]))
                    })
                    .sum();
                let rel = if double { 1e-12 } else { 1e-5 };
                assert!(
                    (want.rho[a] - direct).abs() <= rel * direct.abs() + 1e-300,
                    "{kind:?}: rho {a}: {} against {direct}",
                    want.rho[a]
                );
            }
            for copy in copies_here() {
                let mut backend = backend_for(double, copy);
                backend.set_sph_kernel(kind);
                let got = run_terms(backend.as_mut(), &fx);
                let label = format!("{kind:?}, {}, {}", if double { "f64" } else { "f32" }, copy.name());
                assert_same_bits(&format!("{label}: rho"), &got.rho, &want.rho);
                assert_same_bits(&format!("{label}: g"), &got.g, &want.g);
                assert_same_bits(&format!("{label}: squares"), &got.squares, &want.squares);
                assert_eq!(got.near, want.near, "{label}: near");
                assert_same_bits(&format!("{label}: near_w"), &got.near_w, &want.near_w);
                assert_same_bits(&format!("{label}: grad"), &got.grad, &want.grad);
            }
        }
    }
}

#[test]
fn costly_pair_loops_are_batched_and_cheap_ones_are_not() {
    assert_eq!(batched_terms.cpu_batched_loops, 1);
    for (name, batched) in [
        ("dfsph_density_factor", 1),
        ("laplacian_viscosity", 1),
        // A range loop over a boundary cell's few particles: batches of 16 were 3x slower.
        ("particle_boundary_terms", 0),
        ("fluid_density", 1),
        ("pressure_velocity_update", 0),
        ("dfsph_density_pressure", 0),
        ("dfsph_divergence_pressure", 0),
        ("neighbor_pass", 0),
    ] {
        assert_eq!(kernel_named(name).cpu_batched_loops, batched, "{name}");
    }
}
