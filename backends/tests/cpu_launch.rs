//! CPU backend launches of hand-written kernels (the CpuLaunch API that `#[kernel]` targets):
//! Out, InOut, Vec, Scatter, reductions, neighbour lists in the own and in a second
//! particle set; and every validation error, which must leave the buffers as they were.

use adasph_backends::create_backend;
use adasph_runtime::{
    Backend, BackendError, BackendSelector, BufferId, CpuLaunch, ElemType, HostData, KernelMeta, Launch, LaunchArg,
    NeighborBuffers, ParamKind, ParamMeta, ParamValue, ReduceMeta, ReduceOp, ReduceValue, Reduced, SVec, Scalar,
    SphKernelKind,
};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

// ---------------------------------------------------------------------------------------
// Kernel metadata by hand.

const fn param(name: &'static str, kind: ParamKind, ty: ElemType) -> ParamMeta {
    ParamMeta {
        name,
        kind,
        ty,
        set: None,
        read_at_i: matches!(kind, ParamKind::Field | ParamKind::InOut | ParamKind::Param),
        read_at_other: false,
        written: matches!(kind, ParamKind::Out | ParamKind::InOut | ParamKind::Scatter),
    }
}

/// A field read at neighbours (of the own set when `set` is `None`).
const fn neighbor_field(name: &'static str, ty: ElemType, set: Option<&'static str>) -> ParamMeta {
    ParamMeta {
        name,
        kind: ParamKind::Field,
        ty,
        set,
        read_at_i: set.is_none(),
        read_at_other: true,
        written: false,
    }
}

macro_rules! kernel {
    ($stat:ident = $f:ident, [$($p:expr),* $(,)?], reduce: $reduce:expr, neighbors: $nb:expr) => {
        static $stat: KernelMeta = KernelMeta {
            name: stringify!($f),
            source: concat!(file!(), ":", line!()),
            params: &[$($p),*],
            reduce: $reduce,
            neighbor_sets: $nb,
            uses_sdf: false,
            wgsl_body: "",
            calls: &[],
            cpu_batched_loops: 0,
            cpu_f32_2: $f::<f32, 2>,
            cpu_f32_3: $f::<f32, 3>,
            cpu_f64_2: $f::<f64, 2>,
            cpu_f64_3: $f::<f64, 3>,
        };
    };
}

use ElemType::{I32, Real, U32, Vec as V};
use ParamKind::{Field, InOut, Out, Param, Scatter};

// y = a * x
fn axpy<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.real(0);
    let y = ctx.real_out(1);
    let a = ctx.param_real(2);
    ctx.for_each_out((y,), |i| (a * x[i as usize],));
    Reduced::None
}
kernel!(AXPY = axpy, [param("x", Field, Real), param("y", Out, Real), param("a", Param, Real)],
    reduce: None, neighbors: &[]);

// u += w * (t - u)
fn relax<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let u = ctx.real_out(0);
    let t = ctx.real(1);
    let w = ctx.param_real(2);
    ctx.for_each_out((u,), |i| {
        let old = u.get(i);
        (old + w * (t[i as usize] - old),)
    });
    Reduced::None
}
kernel!(RELAX = relax, [param("u", InOut, Real), param("t", Field, Real), param("w", Param, Real)],
    reduce: None, neighbors: &[]);

// x += dt * (v + g); speed = |v + g|
fn advect<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.vec_out(0);
    let v = ctx.vec(1);
    let dt = ctx.param_real(2);
    let g = ctx.param_vec(3);
    let speed = ctx.real_out(4);
    ctx.for_each_out((x, speed), |i| {
        let u = v[i as usize] + g;
        (x.get(i) + u * dt, u.length())
    });
    Reduced::None
}
kernel!(ADVECT = advect, [
    param("x", InOut, V), param("v", Field, V), param("dt", Param, Real),
    param("g", Param, V), param("speed", Out, Real),
], reduce: None, neighbors: &[]);

// a = x + 1, b = 2 x: two written Real columns.
fn two_outs<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.real(0);
    let (a, b) = (ctx.real_out(1), ctx.real_out(2));
    ctx.for_each_out((a, b), |i| {
        let v = x[i as usize];
        (v + S::ONE, v + v)
    });
    Reduced::None
}
kernel!(TWO_OUTS = two_outs, [param("x", Field, Real), param("a", Out, Real), param("b", Out, Real)],
    reduce: None, neighbors: &[]);

// r = p + q: two read columns (may be the same buffer).
fn add_fields<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let (p, q) = (ctx.real(0), ctx.real(1));
    let r = ctx.real_out(2);
    ctx.for_each_out((r,), |i| (p[i as usize] + q[i as usize],));
    Reduced::None
}
kernel!(ADD_FIELDS = add_fields, [param("p", Field, Real), param("q", Field, Real), param("r", Out, Real)],
    reduce: None, neighbors: &[]);

// table[key[i]] = i + base, signs[key[i]] = -i
fn scatter_index<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let key = ctx.u32s(0);
    let table = ctx.u32_scatter(1);
    let signs = ctx.i32_scatter(2);
    let base = ctx.param_u32(3);
    ctx.for_each_out((), |i| {
        let k = key[i as usize];
        table.store(k, i + base);
        signs.store(k, -(i as i32));
    });
    Reduced::None
}
kernel!(SCATTER_INDEX = scatter_index, [
    param("key", Field, U32), param("table", Scatter, U32), param("signs", Scatter, I32),
    param("base", Param, U32),
], reduce: None, neighbors: &[]);

// A scatter parameter of type Real is not allowed (only u32 / i32).
fn scatter_real<S: Scalar, const D: usize>(_ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    Reduced::None
}
kernel!(SCATTER_REAL = scatter_real, [param("t", Scatter, Real)], reduce: None, neighbors: &[]);

// Reductions.
fn sum_real<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.real(0);
    Reduced::Real(ctx.reduce(S::ZERO, |a, b| a + b, |i| x[i as usize]))
}
kernel!(SUM_REAL = sum_real, [param("x", Field, Real)],
    reduce: Some(ReduceMeta { op: ReduceOp::Sum, ty: Real }), neighbors: &[]);

fn max_speed<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let v = ctx.vec(0);
    Reduced::Real(ctx.reduce(S::ZERO, |a, b| a.max(b), |i| v[i as usize].length()))
}
kernel!(MAX_SPEED = max_speed, [param("v", Field, V)],
    reduce: Some(ReduceMeta { op: ReduceOp::Max, ty: Real }), neighbors: &[]);

fn min_i32<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.i32s(0);
    Reduced::I32(ctx.reduce(i32::MAX, |a, b| a.min(b), |i| x[i as usize]))
}
kernel!(MIN_I32 = min_i32, [param("x", Field, I32)],
    reduce: Some(ReduceMeta { op: ReduceOp::Min, ty: I32 }), neighbors: &[]);

fn count_above<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.real(0);
    let t = ctx.param_real(1);
    Reduced::U32(ctx.reduce(0u32, |a, b| a + b, |i| u32::from(x[i as usize] > t)))
}
kernel!(COUNT_ABOVE = count_above, [param("x", Field, Real), param("t", Param, Real)],
    reduce: Some(ReduceMeta { op: ReduceOp::Sum, ty: U32 }), neighbors: &[]);

fn sum_vec<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let v = ctx.vec(0);
    Reduced::Vec(ctx.reduce(SVec::zero(), |a, b| a + b, |i| v[i as usize]))
}
kernel!(SUM_VEC = sum_vec, [param("v", Field, V)],
    reduce: Some(ReduceMeta { op: ReduceOp::Sum, ty: V }), neighbors: &[]);

// Max of Vec values is not defined (only sum), on every backend.
fn max_vec<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let v = ctx.vec(0);
    Reduced::Vec(ctx.reduce(SVec::zero(), |a, _| a, |i| v[i as usize]))
}
kernel!(MAX_VEC = max_vec, [param("v", Field, V)],
    reduce: Some(ReduceMeta { op: ReduceOp::Max, ty: V }), neighbors: &[]);

/// The hand-made smoothing function of the neighbour tests: (1 - r/h)^2 for r < h.
fn phi<S: Scalar>(r: S, h: S) -> S {
    let q = (S::ONE - r / h).max(S::ZERO);
    q * q
}

// rho_i = sum_j m_j phi(|x_i - x_j|, h); count_i = number of neighbours.
fn density<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.vec(0);
    let m = ctx.real(1);
    let rho = ctx.real_out(2);
    let count = ctx.u32_out(3);
    let h = ctx.param_real(4);
    let nl = ctx.neighbor_list(0);
    ctx.for_each_out((rho, count), |i| {
        let mut sum = S::ZERO;
        let mut c = 0u32;
        for j in nl.of(i) {
            sum += m[j as usize] * phi((x[i as usize] - x[j as usize]).length(), h);
            c += 1;
        }
        (sum, c)
    });
    Reduced::None
}
kernel!(DENSITY = density, [
    neighbor_field("x", V, None), neighbor_field("m", Real, None), param("rho", Out, Real),
    param("count", Out, U32), param("h", Param, Real),
], reduce: None, neighbors: &[None]);

// psi_i = sum_b mb_b phi(|x_i - xb_b|, h) over the neighbours in set "boundary".
fn boundary_sum<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let x = ctx.vec(0);
    let xb = ctx.vec(1);
    let mb = ctx.real(2);
    let psi = ctx.real_out(3);
    let h = ctx.param_real(4);
    let nl = ctx.neighbor_list(0);
    ctx.for_each_out((psi,), |i| {
        let mut sum = S::ZERO;
        for b in nl.of(i) {
            sum += mb[b as usize] * phi((x[i as usize] - xb[b as usize]).length(), h);
        }
        (sum,)
    });
    Reduced::None
}
kernel!(BOUNDARY_SUM = boundary_sum, [
    param("x", Field, V), neighbor_field("xb", V, Some("boundary")),
    neighbor_field("mb", Real, Some("boundary")), param("psi", Out, Real), param("h", Param, Real),
], reduce: None, neighbors: &[Some("boundary")]);

// Which SPH kernel function the launch was given: 1 Wendland C4, 2 cubic spline.
fn kernel_probe<S: Scalar, const D: usize>(ctx: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let out = ctx.i32_out(0);
    let code = match ctx.sph_kernel {
        SphKernelKind::WendlandC4 => 1,
        SphKernelKind::CubicSpline => 2,
    };
    ctx.for_each_out((out,), |i| (code * 100 + i as i32,));
    Reduced::None
}
kernel!(KERNEL_PROBE = kernel_probe, [param("out", Out, I32)], reduce: None, neighbors: &[]);

// ---------------------------------------------------------------------------------------
// Helpers.

const CPU_SELECTORS: [(BackendSelector, u32); 4] = [
    (BackendSelector::Cpu, 2),
    (BackendSelector::Cpu, 3),
    (BackendSelector::CpuF64, 2),
    (BackendSelector::CpuF64, 3),
];

fn backends() -> Vec<(BackendSelector, usize, Box<dyn Backend>)> {
    CPU_SELECTORS
        .iter()
        .map(|&(sel, dim)| (sel, dim as usize, create_backend(sel, dim).expect("CPU backend")))
        .collect()
}

fn tol(sel: BackendSelector) -> f64 {
    if sel == BackendSelector::CpuF64 { 1e-12 } else { 1e-5 }
}

fn assert_close(sel: BackendSelector, got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= tol(sel) * w.abs().max(1.0),
            "{sel} {what}[{k}]: {g} vs {w}"
        );
    }
}

fn upload_real(b: &mut dyn Backend, data: &[f64]) -> BufferId {
    let id = b.alloc(Real, data.len()).unwrap();
    b.upload(id, &HostData::Real(data.to_vec())).unwrap();
    id
}

fn upload_vec(b: &mut dyn Backend, flat: &[f64], dim: usize) -> BufferId {
    let id = b.alloc(V, flat.len() / dim).unwrap();
    b.upload(id, &HostData::Vec(flat.to_vec())).unwrap();
    id
}

fn upload_u32(b: &mut dyn Backend, data: &[u32]) -> BufferId {
    let id = b.alloc(U32, data.len()).unwrap();
    b.upload(id, &HostData::U32(data.to_vec())).unwrap();
    id
}

fn upload_i32(b: &mut dyn Backend, data: &[i32]) -> BufferId {
    let id = b.alloc(I32, data.len()).unwrap();
    b.upload(id, &HostData::I32(data.to_vec())).unwrap();
    id
}

fn reals(b: &mut dyn Backend, id: BufferId) -> Vec<f64> {
    b.download(id).unwrap().as_real().unwrap().to_vec()
}

fn run(
    b: &mut dyn Backend,
    kernel: &'static KernelMeta,
    n: usize,
    args: &[LaunchArg],
    neighbors: &[NeighborBuffers],
) -> Result<ReduceValue, BackendError> {
    b.launch(&Launch {
        kernel,
        n,
        args,
        neighbors,
    })
}

use LaunchArg::{Buffer as Buf, Value as Val};

/// Random values that the backend's scalar holds exactly, so that references computed in
/// f64 from them differ from the backend only by its arithmetic.
fn random(rng: &mut SmallRng, sel: BackendSelector, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let v = rng.random_range(lo..hi);
            if sel == BackendSelector::CpuF64 {
                v
            } else {
                v as f32 as f64
            }
        })
        .collect()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>().sqrt()
}

// ---------------------------------------------------------------------------------------
// Launches.

#[test]
fn out_kernel_axpy() {
    let mut rng = SmallRng::seed_from_u64(20);
    for (sel, _, mut b) in backends() {
        let b = b.as_mut();
        for n in [0usize, 1, 255, 257, 10_001] {
            let x = random(&mut rng, sel, n + 5, -10.0, 10.0);
            let xi = upload_real(b, &x);
            // y is longer than n: entries past n keep their value.
            let y0 = random(&mut rng, sel, n + 5, -1.0, 1.0);
            let yi = upload_real(b, &y0);
            let a = 0.3;
            let r = run(b, &AXPY, n, &[Buf(xi), Buf(yi), Val(ParamValue::Real(a))], &[]);
            assert_eq!(r, Ok(ReduceValue::None));
            let got = reals(b, yi);
            let want: Vec<f64> = (0..n + 5).map(|k| if k < n { a * x[k] } else { got[k] }).collect();
            assert_close(sel, &got, &want, "axpy");
            // The tail is exactly what was uploaded.
            assert_eq!(&got[n..], &y0[n..]);
        }
    }
}

#[test]
fn inout_kernel_relax() {
    let mut rng = SmallRng::seed_from_u64(21);
    for (sel, _, mut b) in backends() {
        let b = b.as_mut();
        let n = 5000;
        let u = random(&mut rng, sel, n, 0.0, 1.0);
        let t = random(&mut rng, sel, n, 0.0, 1.0);
        let (ui, ti) = (upload_real(b, &u), upload_real(b, &t));
        let w = 0.25;
        let mut want = u.clone();
        for _ in 0..3 {
            run(b, &RELAX, n, &[Buf(ui), Buf(ti), Val(ParamValue::Real(w))], &[]).unwrap();
            for k in 0..n {
                want[k] += w * (t[k] - want[k]);
            }
        }
        assert_close(sel, &reals(b, ui), &want, "relax");
    }
}

#[test]
fn vec_kernel_advect() {
    let mut rng = SmallRng::seed_from_u64(22);
    for (sel, d, mut b) in backends() {
        let b = b.as_mut();
        let n = 3001;
        let x = random(&mut rng, sel, n * d, -1.0, 1.0);
        let v = random(&mut rng, sel, n * d, -2.0, 2.0);
        let (xi, vi) = (upload_vec(b, &x, d), upload_vec(b, &v, d));
        let speed = b.alloc(Real, n).unwrap();
        // In 2-D only the first two components of g count.
        let g = [0.5, -9.81, 100.0];
        let dt = 0.01;
        let args = [
            Buf(xi),
            Buf(vi),
            Val(ParamValue::Real(dt)),
            Val(ParamValue::Vec(g)),
            Buf(speed),
        ];
        run(b, &ADVECT, n, &args, &[]).unwrap();
        let mut want_x = x.clone();
        let mut want_s = vec![0.0; n];
        for k in 0..n {
            let u: Vec<f64> = (0..d).map(|c| v[k * d + c] + g[c]).collect();
            for c in 0..d {
                want_x[k * d + c] += dt * u[c];
            }
            want_s[k] = u.iter().map(|e| e * e).sum::<f64>().sqrt();
        }
        assert_close(sel, &reals(b, xi), &want_x, "advect x");
        assert_close(sel, &reals(b, speed), &want_s, "advect speed");
        // The Field input is untouched.
        assert_eq!(reals(b, vi), v);
    }
}

#[test]
fn two_outputs_and_shared_read_buffers() {
    for (sel, _, mut b) in backends() {
        let b = b.as_mut();
        let n = 1000;
        let x: Vec<f64> = (0..n).map(|k| k as f64 * 0.5).collect();
        let xi = upload_real(b, &x);
        let (ai, bi) = (b.alloc(Real, n).unwrap(), b.alloc(Real, n).unwrap());
        run(b, &TWO_OUTS, n, &[Buf(xi), Buf(ai), Buf(bi)], &[]).unwrap();
        let want_a: Vec<f64> = x.iter().map(|v| v + 1.0).collect();
        let want_b: Vec<f64> = x.iter().map(|v| 2.0 * v).collect();
        assert_close(sel, &reals(b, ai), &want_a, "a");
        assert_close(sel, &reals(b, bi), &want_b, "b");
        // The same buffer bound to two read parameters is fine.
        let ri = b.alloc(Real, n).unwrap();
        run(b, &ADD_FIELDS, n, &[Buf(xi), Buf(xi), Buf(ri)], &[]).unwrap();
        assert_close(sel, &reals(b, ri), &want_b, "p + p");
    }
}

#[test]
fn scatter_kernel() {
    let mut rng = SmallRng::seed_from_u64(23);
    for (_, _, mut b) in backends() {
        let b = b.as_mut();
        let n = 20_000usize;
        let m = 30_000usize;
        // Distinct keys into a table of m entries, plus one out of range (ignored).
        let mut slots: Vec<u32> = (0..m as u32).collect();
        for k in (1..m).rev() {
            slots.swap(k, rng.random_range(0..=k));
        }
        let mut keys: Vec<u32> = slots[..n].to_vec();
        keys[n / 2] = m as u32 + 10;
        let ki = upload_u32(b, &keys);
        let ti = upload_u32(b, &vec![u32::MAX; m]);
        let si = upload_i32(b, &vec![7; m]);
        run(
            b,
            &SCATTER_INDEX,
            n,
            &[Buf(ki), Buf(ti), Buf(si), Val(ParamValue::U32(1000))],
            &[],
        )
        .unwrap();
        let mut want_t = vec![u32::MAX; m];
        let mut want_s = vec![7i32; m];
        for (i, &k) in keys.iter().enumerate() {
            if (k as usize) < m {
                want_t[k as usize] = i as u32 + 1000;
                want_s[k as usize] = -(i as i32);
            }
        }
        assert_eq!(b.download(ti).unwrap(), HostData::U32(want_t));
        assert_eq!(b.download(si).unwrap(), HostData::I32(want_s));
    }
}

#[test]
fn reductions() {
    let mut rng = SmallRng::seed_from_u64(24);
    for (sel, d, mut b) in backends() {
        let b = b.as_mut();
        for n in [1usize, 4095, 4096, 4097, 100_000] {
            let x = random(&mut rng, sel, n, 0.0, 2.0);
            let xi = upload_real(b, &x);
            let sum = run(b, &SUM_REAL, n, &[Buf(xi)], &[]).unwrap().as_real().unwrap();
            let want: f64 = x.iter().sum();
            assert!((sum - want).abs() <= tol(sel) * want, "{sel} sum {sum} vs {want}");

            let count = run(b, &COUNT_ABOVE, n, &[Buf(xi), Val(ParamValue::Real(1.5))], &[])
                .unwrap()
                .as_u32()
                .unwrap();
            assert_eq!(count, x.iter().filter(|&&v| v > 1.5).count() as u32, "{sel}");

            let v = random(&mut rng, sel, n * d, -3.0, 3.0);
            let vi = upload_vec(b, &v, d);
            let max = run(b, &MAX_SPEED, n, &[Buf(vi)], &[]).unwrap().as_real().unwrap();
            let want_max = v.chunks(d).map(|c| dist(c, &[0.0; 3][..d])).fold(0.0, f64::max);
            assert!(
                (max - want_max).abs() <= tol(sel) * want_max,
                "{sel} max {max} vs {want_max}"
            );

            let ReduceValue::Vec(s) = run(b, &SUM_VEC, n, &[Buf(vi)], &[]).unwrap() else {
                panic!("sum_vec returned no Vec");
            };
            let want_s: Vec<f64> = (0..d).map(|c| v.iter().skip(c).step_by(d).sum()).collect();
            // The cancelling sum is compared against the sum of magnitudes.
            let scale: f64 = v.iter().map(|e| e.abs()).sum::<f64>() / d as f64;
            for c in 0..d {
                assert!((s[c] - want_s[c]).abs() <= tol(sel) * scale, "{sel} sum_vec[{c}]");
            }

            let iv: Vec<i32> = (0..n).map(|_| rng.random_range(-1_000_000..1_000_000)).collect();
            let ii = upload_i32(b, &iv);
            let min = run(b, &MIN_I32, n, &[Buf(ii)], &[]).unwrap();
            assert_eq!(min, ReduceValue::I32(*iv.iter().min().unwrap()));
            for id in [xi, vi, ii] {
                b.free(id);
            }
        }
        // An empty launch reduces to the identity.
        let xi = upload_real(b, &[1.0, 2.0]);
        assert_eq!(run(b, &SUM_REAL, 0, &[Buf(xi)], &[]), Ok(ReduceValue::Real(0.0)));
        let empty = upload_i32(b, &[]);
        assert_eq!(run(b, &MIN_I32, 0, &[Buf(empty)], &[]), Ok(ReduceValue::I32(i32::MAX)));
    }
}

/// Brute-force CSR neighbour lists: for each particle of `a`, the particles of `b` within `h`.
fn neighbor_csr(a: &[f64], b: &[f64], d: usize, h: f64) -> (Vec<u32>, Vec<u32>) {
    let mut offsets = vec![0u32];
    let mut list = Vec::new();
    for p in a.chunks(d) {
        for (j, q) in b.chunks(d).enumerate() {
            if dist(p, q) < h {
                list.push(j as u32);
            }
        }
        offsets.push(list.len() as u32);
    }
    (offsets, list)
}

#[test]
fn neighbor_list_kernel() {
    let mut rng = SmallRng::seed_from_u64(25);
    for (sel, d, mut b) in backends() {
        let b = b.as_mut();
        let n = 600;
        let h = if d == 2 { 0.125 } else { 0.25 };
        let x = random(&mut rng, sel, n * d, 0.0, 1.0);
        let m = random(&mut rng, sel, n, 0.5, 1.5);
        let (offsets, list) = neighbor_csr(&x, &x, d, h);
        assert!(list.len() > 5 * n, "the test wants several neighbours per particle");
        let (xi, mi) = (upload_vec(b, &x, d), upload_real(b, &m));
        let (oi, li) = (upload_u32(b, &offsets), upload_u32(b, &list));
        let rho = b.alloc(Real, n).unwrap();
        let count = b.alloc(U32, n).unwrap();
        let args = [Buf(xi), Buf(mi), Buf(rho), Buf(count), Val(ParamValue::Real(h))];
        let nb = [NeighborBuffers { offsets: oi, list: li }];
        run(b, &DENSITY, n, &args, &nb).unwrap();
        let mut want_rho = vec![0.0; n];
        let mut want_count = vec![0u32; n];
        for i in 0..n {
            for &j in &list[offsets[i] as usize..offsets[i + 1] as usize] {
                let j = j as usize;
                want_rho[i] += m[j] * phi(dist(&x[i * d..(i + 1) * d], &x[j * d..(j + 1) * d]), h);
            }
            want_count[i] = offsets[i + 1] - offsets[i];
        }
        assert_close(sel, &reals(b, rho), &want_rho, "density");
        assert_eq!(b.download(count).unwrap(), HostData::U32(want_count));
    }
}

#[test]
fn second_particle_set_kernel() {
    let mut rng = SmallRng::seed_from_u64(26);
    for (sel, d, mut b) in backends() {
        let b = b.as_mut();
        let (n, nb_count) = (400, 37);
        let h = 0.375;
        let x = random(&mut rng, sel, n * d, 0.0, 1.0);
        let xb = random(&mut rng, sel, nb_count * d, 0.0, 1.0);
        let mb = random(&mut rng, sel, nb_count, 1.0, 2.0);
        let (offsets, list) = neighbor_csr(&x, &xb, d, h);
        let (xi, xbi, mbi) = (upload_vec(b, &x, d), upload_vec(b, &xb, d), upload_real(b, &mb));
        let (oi, li) = (upload_u32(b, &offsets), upload_u32(b, &list));
        let psi = b.alloc(Real, n).unwrap();
        // The boundary fields are shorter than n: they belong to another set.
        let args = [Buf(xi), Buf(xbi), Buf(mbi), Buf(psi), Val(ParamValue::Real(h))];
        let nbs = [NeighborBuffers { offsets: oi, list: li }];
        run(b, &BOUNDARY_SUM, n, &args, &nbs).unwrap();
        let want: Vec<f64> = (0..n)
            .map(|i| {
                list[offsets[i] as usize..offsets[i + 1] as usize]
                    .iter()
                    .map(|&j| {
                        let j = j as usize;
                        mb[j] * phi(dist(&x[i * d..(i + 1) * d], &xb[j * d..(j + 1) * d]), h)
                    })
                    .sum()
            })
            .collect();
        assert_close(sel, &reals(b, psi), &want, "boundary sum");
    }
}

#[test]
fn sph_kernel_choice_reaches_the_kernel_and_counts_pipelines() {
    for (_, _, mut b) in backends() {
        let b = b.as_mut();
        let out = b.alloc(I32, 4).unwrap();
        let x = upload_real(b, &[1.0, 2.0, 3.0, 4.0]);
        let y = b.alloc(Real, 4).unwrap();
        assert_eq!(b.pipelines_built(), 0);
        run(b, &KERNEL_PROBE, 4, &[Buf(out)], &[]).unwrap();
        assert_eq!(b.download(out).unwrap(), HostData::I32(vec![100, 101, 102, 103]));
        run(b, &KERNEL_PROBE, 4, &[Buf(out)], &[]).unwrap();
        assert_eq!(b.pipelines_built(), 1);
        run(b, &AXPY, 4, &[Buf(x), Buf(y), Val(ParamValue::Real(2.0))], &[]).unwrap();
        assert_eq!(b.pipelines_built(), 2);
        b.set_sph_kernel(SphKernelKind::CubicSpline);
        run(b, &KERNEL_PROBE, 4, &[Buf(out)], &[]).unwrap();
        assert_eq!(b.download(out).unwrap(), HostData::I32(vec![200, 201, 202, 203]));
        assert_eq!(b.pipelines_built(), 3);
        // A launch that fails validation builds nothing.
        assert!(run(b, &RELAX, 4, &[Buf(x)], &[]).is_err());
        assert_eq!(b.pipelines_built(), 3);
        b.set_sph_kernel(SphKernelKind::WendlandC4);
        run(b, &KERNEL_PROBE, 4, &[Buf(out)], &[]).unwrap();
        assert_eq!(b.pipelines_built(), 3);
    }
}

// ---------------------------------------------------------------------------------------
// Validation errors.

/// The launch fails with `BadLaunch` for `kernel`, the message naming `needle`.
fn assert_bad_launch(r: Result<ReduceValue, BackendError>, kernel: &KernelMeta, needle: &str) {
    match r {
        Err(BackendError::BadLaunch { kernel: k, message }) => {
            assert_eq!(k, kernel.name);
            assert!(message.contains(needle), "message `{message}` does not name `{needle}`");
        }
        other => panic!("expected BadLaunch naming `{needle}`, got {other:?}"),
    }
}

#[test]
fn validation_errors_of_plain_kernels() {
    for (_, d, mut b) in backends() {
        let b = b.as_mut();
        let n = 8;
        let x = upload_real(b, &[1.0; 8]);
        let y = upload_real(b, &[5.0; 8]);
        let short = upload_real(b, &[1.0; 7]);
        let vecs = upload_vec(b, &vec![1.0; 8 * d], d);
        let u = upload_u32(b, &[0; 8]);
        let gone = b.alloc(Real, 8).unwrap();
        b.free(gone);
        let a = Val(ParamValue::Real(2.0));
        let snapshot = |b: &mut dyn Backend| (b.download(x).unwrap(), b.download(y).unwrap());
        let before = snapshot(b);

        // Argument count.
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(y)], &[]), &AXPY, "3 parameters");
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(y), a, a], &[]), &AXPY, "3 parameters");
        // Element types.
        assert_bad_launch(run(b, &AXPY, n, &[Buf(vecs), Buf(y), a], &[]), &AXPY, "`x`");
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(u), a], &[]), &AXPY, "`y`");
        assert_bad_launch(
            run(b, &AXPY, n, &[Buf(x), Buf(y), Val(ParamValue::U32(2))], &[]),
            &AXPY,
            "`a`",
        );
        assert_bad_launch(
            run(b, &AXPY, n, &[Buf(x), Buf(y), Val(ParamValue::Vec([1.0; 3]))], &[]),
            &AXPY,
            "`a`",
        );
        // A value for a buffer and a buffer for a value.
        assert_bad_launch(run(b, &AXPY, n, &[a, Buf(y), a], &[]), &AXPY, "`x`");
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(y), Buf(x)], &[]), &AXPY, "`a`");
        // Short per-particle buffers, read and written.
        assert_bad_launch(run(b, &AXPY, n, &[Buf(short), Buf(y), a], &[]), &AXPY, "`x`");
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(short), a], &[]), &AXPY, "`y`");
        // Unknown buffer.
        assert_bad_launch(run(b, &AXPY, n, &[Buf(gone), Buf(y), a], &[]), &AXPY, "`x`");
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(gone), a], &[]), &AXPY, "`y`");
        // Aliasing: a written buffer also read, or written twice.
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(x), a], &[]), &AXPY, "`y`");
        assert_bad_launch(run(b, &TWO_OUTS, n, &[Buf(x), Buf(y), Buf(y)], &[]), &TWO_OUTS, "`b`");
        assert_bad_launch(run(b, &RELAX, n, &[Buf(y), Buf(y), a], &[]), &RELAX, "`t`");
        // A neighbour list given to a kernel without neighbour loops.
        let nb = NeighborBuffers { offsets: u, list: u };
        assert_bad_launch(run(b, &AXPY, n, &[Buf(x), Buf(y), a], &[nb]), &AXPY, "neighbour");
        // Scatter of a Real column.
        assert_bad_launch(run(b, &SCATTER_REAL, n, &[Buf(x)], &[]), &SCATTER_REAL, "`t`");
        // A max of Vec values.
        assert_bad_launch(run(b, &MAX_VEC, n, &[Buf(vecs)], &[]), &MAX_VEC, "Vec");

        // Every buffer survived with its content, and still works.
        assert_eq!(snapshot(b), before);
        assert_eq!(b.buffer_len(short).unwrap(), 7);
        run(b, &AXPY, n, &[Buf(x), Buf(y), a], &[]).unwrap();
        assert_eq!(reals(b, y), vec![2.0; 8]);
        // n = 7 fits the short buffer.
        run(b, &AXPY, 7, &[Buf(short), Buf(y), a], &[]).unwrap();
    }
}

#[test]
fn validation_errors_of_neighbor_lists() {
    for (_, d, mut b) in backends() {
        let b = b.as_mut();
        let n = 4;
        let x = upload_vec(b, &vec![0.5; n * d], d);
        let m = upload_real(b, &[1.0; 4]);
        let rho = upload_real(b, &[-1.0; 4]);
        let count = upload_u32(b, &[9; 4]);
        let h = Val(ParamValue::Real(1.0));
        let args = [Buf(x), Buf(m), Buf(rho), Buf(count), h];
        let good_offsets = upload_u32(b, &[0, 1, 2, 3, 4]);
        let list = upload_u32(b, &[0, 1, 2, 3]);
        let short_offsets = upload_u32(b, &[0, 1, 2, 3]);
        let decreasing = upload_u32(b, &[0, 2, 1, 3, 4]);
        let past_end = upload_u32(b, &[0, 1, 2, 3, 5]);
        let real_offsets = upload_real(b, &[0.0, 1.0, 2.0, 3.0, 4.0]);
        let i32_list = upload_i32(b, &[0, 1, 2, 3]);
        let bad_index = upload_u32(b, &[0, 1, 2, 1000]);
        let nb = |offsets, list| NeighborBuffers { offsets, list };

        assert_bad_launch(run(b, &DENSITY, n, &args, &[]), &DENSITY, "neighbour lists");
        let two = [nb(good_offsets, list), nb(good_offsets, list)];
        assert_bad_launch(run(b, &DENSITY, n, &args, &two), &DENSITY, "neighbour lists");
        for (offsets, l, needle) in [
            (short_offsets, list, "offsets"),
            (decreasing, list, "decreases"),
            (past_end, list, "list"),
            (real_offsets, list, "u32"),
            (good_offsets, i32_list, "u32"),
            // A neighbour buffer that is also written by the kernel.
            (good_offsets, count, "`count`"),
            (count, list, "`count`"),
        ] {
            assert_bad_launch(run(b, &DENSITY, n, &args, &[nb(offsets, l)]), &DENSITY, needle);
        }
        // Untouched by the refused launches.
        assert_eq!(b.download(count).unwrap(), HostData::U32(vec![9; 4]));
        assert_eq!(reals(b, rho), vec![-1.0; 4]);
        assert_eq!(b.download(list).unwrap(), HostData::U32(vec![0, 1, 2, 3]));

        // A neighbour index past the fields: the kernel's panic becomes an error, and
        // the written columns return to the backend.
        assert_bad_launch(
            run(b, &DENSITY, n, &args, &[nb(good_offsets, bad_index)]),
            &DENSITY,
            "panicked",
        );
        assert_eq!(b.buffer_len(rho).unwrap(), 4);
        assert_eq!(b.buffer_len(count).unwrap(), 4);
        assert_eq!(b.buffer_type(count).unwrap(), U32);

        // Then a good launch works.
        run(b, &DENSITY, n, &args, &[nb(good_offsets, list)]).unwrap();
        assert_eq!(b.download(count).unwrap(), HostData::U32(vec![1; 4]));
        assert_eq!(reals(b, rho), vec![1.0; 4]);
    }
}
