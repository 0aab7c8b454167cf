//! `Pair` and `PairOut` columns (one value per pair of a kernel's own neighbour list) on
//! every backend, instantiated for `cpu-f64`, `cpu` and `gpu` by `cross_backend!`:
//!
//! - random particles on the exact grid, sorted and listed by the real neighbour search
//!   (built once on cpu-f64, uploaded unchanged), both SPH kernel functions;
//! - `store_pairs` writes W_ij, grad W_ij and j into `PairOut` columns of every type with
//!   spare slots past the end of the list; `sum_pairs` reads them back as `Pair` columns;
//! - the pair values must be the values of the pair at that list position, computed here by
//!   brute force with the reference kernel functions of tests/src/lib.rs (relative 1e-12 on
//!   cpu-f64, 1e-5 in f32), the slots a launch does not write must keep their values, the
//!   integer columns must be exact, and the sums must be the direct O(n^2) sums;
//! - binding a pair column shorter than the list buffer is `BindError::PairBufferTooShort`,
//!   for a `PairOut` and for a `Pair`.
//!
//! The GPU test reports itself skipped without an adapter (unless `ADASPH_REQUIRE_GPU=1`).

use adasph_runtime::{
    Backend, BackendSelector, BindError, BufferId, ElemType, HostData, KernelLaunch, ParamValue, RuntimeError,
    SphKernelKind, kernel,
};
use adasph_tests::{
    NeighborFixture, Outputs, Tolerance, cross_backend, download_real, download_u32, make_set, neighbors_on_cpu_f64,
    random_exact_particles, reference_grad_w_over_r, reference_w,
};

/// W_ij, grad W_ij and the neighbour index j of every pair; the slot of the pair (i, i) of
/// `other` is not written.
#[kernel]
pub fn store_pairs(x: Field<Vec>, h: Field<Real>, w_ij: PairOut<Real>, grad_ij: PairOut<Vec>, other: PairOut<u32>) {
    for j in neighbors() {
        let r = x[i] - x[j];
        let hij = 0.5 * (h[i] + h[j]);
        w_ij[j] = w(r, hij);
        grad_ij[j] = grad_w(r, hij);
        if j != i {
            other[j] = j;
        }
    }
}

/// The density and sum_j m_j grad W_ij from the stored pair values, and the number of pairs
/// whose stored neighbour index is not j (0 when every slot is the pair of its position).
#[kernel]
pub fn sum_pairs(
    m: Field<Real>,
    w_ij: Pair<Real>,
    grad_ij: Pair<Vec>,
    other: Pair<u32>,
    rho: Out<Real>,
    g: Out<Vec>,
    mismatched: Out<u32>,
) {
    let mut density = 0.0;
    let mut gradient = vec_zero();
    let mut bad = 0u32;
    for j in neighbors() {
        density += m[j] * w_ij[j];
        gradient += m[j] * grad_ij[j];
        if j != i && other[j] != j {
            bad += 1u32;
        }
    }
    rho[i] = density;
    g[i] = gradient;
    mismatched[i] = bad;
}

const SPH_KINDS: [SphKernelKind; 2] = [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline];
/// Slots of each pair buffer past the end of the list, which no pair owns.
const SPARE: usize = 3;
const W_SENTINEL: f64 = -1.0;
const GRAD_SENTINEL: [f64; 3] = [7.0, -7.0, 7.0];
const OTHER_SENTINEL: u32 = u32::MAX;

/// The pairs of the fixture, computed here by brute force in f64.
struct Reference {
    /// Per list position: W_ij, grad W_ij (`dim` components).
    w: Vec<f64>,
    grad: Vec<f64>,
    /// Per particle: the direct sums over all particles.
    rho: Vec<f64>,
    g: Vec<f64>,
    /// Per particle: sum_j m_j |grad W_ij|, the scale of `g` (the sum cancels, its terms do not).
    g_scale: Vec<f64>,
}

fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

fn reference(fx: &NeighborFixture, kind: SphKernelKind) -> Reference {
    let p = &fx.particles;
    let (n, d) = (p.len(), p.dim as usize);
    let support = |a: usize, b: usize| 0.5 * (p.h[a] + p.h[b]);
    let grad = |a: usize, b: usize| -> Vec<f64> {
        let s = reference_grad_w_over_r(kind, p.dim, distance(p.pos(a), p.pos(b)), support(a, b));
        p.pos(a).iter().zip(p.pos(b)).map(|(x, y)| s * (x - y)).collect()
    };
    let mut r = Reference {
        w: Vec::new(),
        grad: Vec::new(),
        rho: vec![0.0; n],
        g: vec![0.0; n * d],
        g_scale: vec![0.0; n],
    };
    for a in 0..n {
        // The list holds exactly the pairs closer than h_ab (the neighbour convention).
        let mut listed: Vec<u32> = fx.neighbors(a).to_vec();
        listed.sort_unstable();
        let brute: Vec<u32> = (0..n)
            .filter(|&b| distance(p.pos(a), p.pos(b)) < support(a, b))
            .map(|b| b as u32)
            .collect();
        assert_eq!(listed, brute, "the neighbours of particle {a}");
        for &b in fx.neighbors(a) {
            let b = b as usize;
            r.w.push(reference_w(kind, p.dim, distance(p.pos(a), p.pos(b)), support(a, b)));
            r.grad.extend(grad(a, b));
        }
        for &b in &brute {
            let b = b as usize;
            r.rho[a] += p.m[b] * reference_w(kind, p.dim, distance(p.pos(a), p.pos(b)), support(a, b));
            let gb = grad(a, b);
            for (sum, c) in r.g[a * d..(a + 1) * d].iter_mut().zip(&gb) {
                *sum += p.m[b] * c;
            }
            r.g_scale[a] += p.m[b] * gb.iter().map(|c| c * c).sum::<f64>().sqrt();
        }
    }
    r
}

/// Check `got` against `want` elementwise: `|got - want| <= rel * (|want| + floor)`.
fn check_close(label: &str, got: &[f64], want: &[f64], rel: f64, floor: impl Fn(usize) -> f64) -> f64 {
    assert_eq!(got.len(), want.len(), "{label}: length");
    let mut worst: f64 = 0.0;
    for (k, (&a, &b)) in got.iter().zip(want).enumerate() {
        let scale = b.abs() + floor(k);
        let dev = (a - b).abs() / scale.max(1e-300);
        worst = worst.max(dev);
        assert!(
            dev <= rel,
            "{label}: element {k}: {a:.12e}, reference {b:.12e} (deviation {dev:.3e} of {scale:.3e}, bound {rel:e})"
        );
    }
    worst
}

/// A pair buffer of `len` elements filled with `value`.
fn pair_buffer(backend: &mut dyn Backend, ty: ElemType, len: usize, value: ParamValue) -> BufferId {
    let id = backend.alloc(ty, len).unwrap();
    backend.fill(id, value).unwrap();
    id
}

cross_backend!(pair_columns_on_random_particles, |backend: &mut dyn Backend,
                                                  dim|
 -> Outputs {
    let mut out = Outputs::new();
    let sel = backend.selector();
    let (n, h_lo, h_hi) = if dim == 2 {
        (1000, 0.05, 0.09)
    } else {
        (1000, 0.12, 0.2)
    };
    let fx = neighbors_on_cpu_f64(&random_exact_particles(dim, n, h_lo, h_hi, 41 + dim as u64));
    let p = &fx.particles;
    let (n, d) = (p.len(), dim as usize);
    let pairs = fx.list.len();
    assert!(pairs > 8 * n, "{pairs} pairs: every particle should have neighbours");
    // f64 is the accuracy reference; f32 backends within the working bound of f32.
    let rel = if sel == BackendSelector::CpuF64 { 1e-12 } else { 1e-5 };

    let set = make_set(
        backend,
        "fluid",
        &[
            ("x", HostData::Vec(p.x.clone())),
            ("h", HostData::Real(p.h.clone())),
            ("m", HostData::Real(p.m.clone())),
            ("rho", HostData::Real(vec![0.0; n])),
            ("g", HostData::Vec(vec![0.0; n * d])),
            ("mismatched", HostData::U32(vec![0; n])),
        ],
    );
    let nb = fx.upload_list(backend);
    assert_eq!(backend.buffer_len(nb.list).unwrap(), pairs);

    for kind in SPH_KINDS {
        backend.set_sph_kernel(kind);
        let want = reference(&fx, kind);
        let w_ij = pair_buffer(backend, ElemType::Real, pairs + SPARE, ParamValue::Real(W_SENTINEL));
        let grad_ij = pair_buffer(backend, ElemType::Vec, pairs + SPARE, ParamValue::Vec(GRAD_SENTINEL));
        let other = pair_buffer(backend, ElemType::U32, pairs + SPARE, ParamValue::U32(OTHER_SENTINEL));

        KernelLaunch::new(&store_pairs, &set)
            .buffer("w_ij", w_ij)
            .buffer("grad_ij", grad_ij)
            .buffer("other", other)
            .neighbors(None, nb)
            .run(backend)
            .unwrap_or_else(|e| panic!("{sel} {dim}-D: store_pairs: {e}"));
        KernelLaunch::new(&sum_pairs, &set)
            .buffer("w_ij", w_ij)
            .buffer("grad_ij", grad_ij)
            .buffer("other", other)
            .neighbors(None, nb)
            .run(backend)
            .unwrap_or_else(|e| panic!("{sel} {dim}-D: sum_pairs: {e}"));

        let label = |what: &str| format!("{sel} {dim}-D {kind:?} {what}");
        // PairOut: the value of the pair at each list position; the spare slots untouched.
        let got_w = download_real(backend, w_ij);
        let got_grad = download_real(backend, grad_ij);
        let got_other = download_u32(backend, other);
        assert!(
            got_w[pairs..].iter().all(|&v| v == W_SENTINEL),
            "{}",
            label("spare w_ij slots")
        );
        assert!(
            got_grad[pairs * d..]
                .chunks(d)
                .all(|c| c.iter().zip(GRAD_SENTINEL).all(|(a, b)| *a == b)),
            "{}",
            label("spare grad_ij slots")
        );
        assert!(
            got_other[pairs..].iter().all(|&v| v == OTHER_SENTINEL),
            "{}",
            label("spare other slots")
        );
        let w_max = want.w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let grad_max = want.grad.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // A pair near the edge of its support has a small W and grad W computed from 1 - q:
        // its f32 error is relative to the largest values, not to its own.
        let w_dev = check_close(&label("w_ij"), &got_w[..pairs], &want.w, rel, |_| 1e-3 * w_max);
        let grad_dev = check_close(&label("grad_ij"), &got_grad[..pairs * d], &want.grad, rel, |_| {
            1e-3 * grad_max
        });
        // The u32 column: j at every pair (i, j), j != i; the slot of (i, i) keeps its value.
        let mut want_other = Vec::with_capacity(pairs);
        for a in 0..n {
            for &b in fx.neighbors(a) {
                want_other.push(if b as usize == a { OTHER_SENTINEL } else { b });
            }
        }
        assert_eq!(&got_other[..pairs], &want_other[..], "{}", label("other"));

        // Pair: the sums over the stored values are the direct sums.
        let rho = set.download(backend, "rho").unwrap().as_real().unwrap().to_vec();
        let g = set.download(backend, "g").unwrap().as_real().unwrap().to_vec();
        let mismatched = download_u32(backend, set.buffer("mismatched").unwrap());
        assert!(
            mismatched.iter().all(|&c| c == 0),
            "{}: {mismatched:?}",
            label("mismatched")
        );
        let rho_dev = check_close(&label("rho"), &rho, &want.rho, rel, |_| 0.0);
        let g_dev = check_close(&label("g"), &g, &want.g, rel, |k| want.g_scale[k / d]);
        eprintln!(
            "{}: {n} particles, {pairs} pairs: largest deviation from the f64 brute force: w_ij {w_dev:.2e}, \
             grad_ij {grad_dev:.2e}, rho {rho_dev:.2e}, g {g_dev:.2e}",
            label("pairs")
        );

        // Across backends: the integers exactly, the reals within the f32 bounds above.
        let bounds = |scale: f64| {
            let t = Tolerance {
                rel: 1e-5,
                abs: 1e-5 * scale,
            };
            (t, t)
        };
        let (f, gb) = bounds(1e-3 * w_max);
        out.real_with(format!("{kind:?} w_ij"), &got_w, f, gb);
        let (f, gb) = bounds(1e-3 * grad_max);
        out.real_with(format!("{kind:?} grad_ij"), &got_grad, f, gb);
        out.ints(format!("{kind:?} other"), &got_other);
        let (f, gb) = bounds(0.0);
        out.real_with(format!("{kind:?} rho"), &rho, f, gb);
        let g_max = want.g_scale.iter().fold(0.0f64, |m, v| m.max(*v));
        let (f, gb) = bounds(g_max);
        out.real_with(format!("{kind:?} g"), &g, f, gb);
        out.ints(format!("{kind:?} mismatched"), &mismatched);

        for id in [w_ij, grad_ij, other] {
            backend.free(id);
        }
    }

    // A pair column must cover the whole list buffer, written or read.
    let short = pairs - 1;
    let full_w = pair_buffer(backend, ElemType::Real, pairs, ParamValue::Real(0.0));
    let full_grad = pair_buffer(backend, ElemType::Vec, pairs, ParamValue::Vec([0.0; 3]));
    let full_other = pair_buffer(backend, ElemType::U32, pairs, ParamValue::U32(0));
    let short_w = pair_buffer(backend, ElemType::Real, short, ParamValue::Real(0.0));
    let short_grad = pair_buffer(backend, ElemType::Vec, short, ParamValue::Vec([0.0; 3]));
    let e = KernelLaunch::new(&store_pairs, &set)
        .buffer("w_ij", short_w)
        .buffer("grad_ij", full_grad)
        .buffer("other", full_other)
        .neighbors(None, nb)
        .run(backend)
        .expect_err("a PairOut shorter than the list");
    assert_eq!(
        e,
        RuntimeError::Bind(BindError::PairBufferTooShort {
            kernel: "store_pairs",
            param: "w_ij",
            len: short,
            list_len: pairs,
        }),
        "{sel} {dim}-D: {e}"
    );
    let e = KernelLaunch::new(&sum_pairs, &set)
        .buffer("w_ij", full_w)
        .buffer("grad_ij", short_grad)
        .buffer("other", full_other)
        .neighbors(None, nb)
        .run(backend)
        .expect_err("a Pair shorter than the list");
    assert_eq!(
        e,
        RuntimeError::Bind(BindError::PairBufferTooShort {
            kernel: "sum_pairs",
            param: "grad_ij",
            len: short,
            list_len: pairs,
        }),
        "{sel} {dim}-D: {e}"
    );
    assert!(e.to_string().contains("`grad_ij`"), "{e}");
    for id in [full_w, full_grad, full_other, short_w, short_grad, nb.offsets, nb.list] {
        backend.free(id);
    }
    set.free(backend);
    out
});
