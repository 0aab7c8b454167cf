//! SPH kernel functions against independent references: quadrature of the normalisation,
//! finite differences of W, the Dehnen & Aly (2012) constants in the shared reference CSV,
//! and naga validation of the WGSL library.

use adasph_runtime::sph_kernel::{dw_dh_of, grad_w_of, w_of, wgsl_library};
use adasph_runtime::wgsl_module::prelude;
use adasph_runtime::{CubicSpline, SVec, SphKernelFn, SphKernelKind, WendlandC4};

const KINDS: [SphKernelKind; 2] = [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline];
/// A support radius away from 1, so that errors in the powers of h show.
const H: f64 = 0.37;

/// xorshift64*: deterministic test points without a dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// A point uniformly in the cube [-a, a]^D.
    fn point<const D: usize>(&mut self, a: f64) -> SVec<f64, D> {
        let mut p = [0.0; D];
        for x in p.iter_mut() {
            *x = a * (2.0 * self.next() - 1.0);
        }
        SVec(p)
    }
}

/// Composite Simpson rule on [a, b] with `n` (even) intervals.
fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    assert!(n.is_multiple_of(2));
    let dx = (b - a) / n as f64;
    let mut s = f(a) + f(b);
    for i in 1..n {
        s += f(a + i as f64 * dx) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * dx / 3.0
}

/// The surface measure of the unit sphere in D dimensions times r^(D-1).
fn shell<const D: usize>(r: f64) -> f64 {
    if D == 2 {
        2.0 * std::f64::consts::PI * r
    } else {
        4.0 * std::f64::consts::PI * r * r
    }
}

/// A point at distance `r` along a fixed, non-axis direction.
fn along<const D: usize>(r: f64) -> SVec<f64, D> {
    let dir: SVec<f64, D> = SVec::from_f64(&[0.6, -0.48, 0.64]).normalize();
    dir * r
}

fn radial_integrals<const D: usize>(kind: SphKernelKind) -> (f64, f64) {
    // 2000 intervals: q = 1/2 (the cubic spline's joint) is a panel boundary.
    let norm = simpson(|r| shell::<D>(r) * w_of(kind, along::<D>(r), H), 0.0, H, 2000);
    let dh = simpson(|r| shell::<D>(r) * dw_dh_of(kind, along::<D>(r), H), 0.0, H, 2000);
    (norm, dh)
}

#[test]
fn radial_quadrature_normalises_to_one() {
    for kind in KINDS {
        let (n2, dh2) = radial_integrals::<2>(kind);
        let (n3, dh3) = radial_integrals::<3>(kind);
        assert!((n2 - 1.0).abs() < 1e-9, "{kind:?} 2-D: integral of W = {n2}");
        assert!((n3 - 1.0).abs() < 1e-9, "{kind:?} 3-D: integral of W = {n3}");
        // d/dh of the normalisation is zero: the integral of dW/dh vanishes.
        let (s2, s3) = (deriv_scale::<2>(kind), deriv_scale::<3>(kind));
        assert!(dh2.abs() < 1e-9 * s2 * H * H, "{kind:?} 2-D: integral of dW/dh = {dh2}");
        assert!(
            dh3.abs() < 1e-9 * s3 * H * H * H,
            "{kind:?} 3-D: integral of dW/dh = {dh3}"
        );
    }
}

/// Midpoint rule on a Cartesian grid of n^D cells over [-h, h]^D.
fn cartesian_integral<const D: usize>(kind: SphKernelKind, n: usize) -> f64 {
    let dx = 2.0 * H / n as f64;
    let cells = n.pow(D as u32);
    let mut sum = 0.0;
    for c in 0..cells {
        let mut p = [0.0; D];
        let mut rest = c;
        for x in p.iter_mut() {
            *x = -H + ((rest % n) as f64 + 0.5) * dx;
            rest /= n;
        }
        sum += w_of(kind, SVec(p), H);
    }
    sum * dx.powi(D as i32)
}

#[test]
fn cartesian_midpoint_rule_normalises_to_one() {
    for kind in KINDS {
        let i2 = cartesian_integral::<2>(kind, 400);
        let i3 = cartesian_integral::<3>(kind, 120);
        assert!((i2 - 1.0).abs() < 1e-4, "{kind:?} 2-D grid sum = {i2}");
        assert!((i3 - 1.0).abs() < 1e-4, "{kind:?} 3-D grid sum = {i3}");
    }
}

/// C / h^(D+1): the scale of the gradient and of dW/dh.
fn deriv_scale<const D: usize>(kind: SphKernelKind) -> f64 {
    w_of(kind, SVec::<f64, D>::zero(), H) / H
}

fn check_gradient<const D: usize>(kind: SphKernelKind) {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ D as u64);
    let scale = deriv_scale::<D>(kind);
    let eps = 1e-5 * H;
    for _ in 0..2000 {
        let r = rng.point::<D>(1.1 * H);
        let g = grad_w_of(kind, r, H);
        assert_eq!(grad_w_of(kind, -r, H), -g, "{kind:?} {D}-D: gradient not odd at {r:?}");
        for k in 0..D {
            let mut rp = r;
            let mut rm = r;
            rp.0[k] += eps;
            rm.0[k] -= eps;
            let fd = (w_of(kind, rp, H) - w_of(kind, rm, H)) / (2.0 * eps);
            assert!(
                (fd - g[k]).abs() <= 1e-6 * scale,
                "{kind:?} {D}-D: dW/dx_{k} at {r:?}: analytic {} vs finite difference {fd}",
                g[k]
            );
        }
    }
    let zero = grad_w_of(kind, SVec::<f64, D>::zero(), H);
    assert!(zero.0.iter().all(|c| *c == 0.0), "{kind:?} {D}-D: grad W(0) = {zero:?}");
}

#[test]
fn gradient_is_odd_and_matches_finite_differences() {
    for kind in KINDS {
        check_gradient::<2>(kind);
        check_gradient::<3>(kind);
    }
}

fn check_dw_dh<const D: usize>(kind: SphKernelKind) {
    let mut rng = Rng(0xD1B5_4A32_D192_ED03 ^ D as u64);
    let scale = deriv_scale::<D>(kind);
    let eps = 1e-5 * H;
    for _ in 0..2000 {
        let r = rng.point::<D>(1.1 * H);
        let a = dw_dh_of(kind, r, H);
        let fd = (w_of(kind, r, H + eps) - w_of(kind, r, H - eps)) / (2.0 * eps);
        assert!(
            (fd - a).abs() <= 1e-4 * a.abs() + 1e-8 * scale,
            "{kind:?} {D}-D: dW/dh at {r:?}: analytic {a} vs finite difference {fd}"
        );
    }
    // At r = 0, dW/dh = -D W(0) / h exactly.
    let z = SVec::<f64, D>::zero();
    let expect = -(D as f64) * w_of(kind, z, H) / H;
    assert!((dw_dh_of(kind, z, H) - expect).abs() <= 1e-13 * expect.abs());
}

#[test]
fn dw_dh_matches_finite_difference_in_h() {
    for kind in KINDS {
        check_dw_dh::<2>(kind);
        check_dw_dh::<3>(kind);
    }
}

#[test]
fn zero_outside_support() {
    for kind in KINDS {
        for r in [H, 1.0001 * H, 3.0 * H] {
            let p = along::<3>(r);
            assert_eq!(w_of(kind, p, H), 0.0);
            assert_eq!(dw_dh_of(kind, p, H), 0.0);
            assert_eq!(grad_w_of(kind, p, H), SVec::zero());
        }
        // Just inside: positive and continuous towards zero.
        let inside = w_of(kind, along::<3>(0.999 * H), H);
        assert!(inside > 0.0 && inside < 1e-6 * w_of(kind, SVec::<f64, 3>::zero(), H));
    }
}

/// `W0_times_H_pow_d` of the shared reference table (Dehnen & Aly 2012 convention).
fn reference_w0(kernel: &str, dim: u32) -> f64 {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/refs/sph_kernels/kernel_constants_computed.csv"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
    let mut lines = text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header: Vec<&str> = lines.next().expect("header line").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (ck, cd, cw) = (col("kernel"), col("dim"), col("W0_times_H_pow_d"));
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[ck] == kernel && f[cd].parse::<u32>().unwrap() == dim {
            return f[cw].parse().unwrap();
        }
    }
    panic!("no row {kernel},{dim} in {path}");
}

#[test]
fn self_contribution_matches_reference_table() {
    for (kind, name) in [
        (SphKernelKind::WendlandC4, "wendland_C4"),
        (SphKernelKind::CubicSpline, "cubic_spline_M4"),
    ] {
        let w2 = w_of(kind, SVec::<f64, 2>::zero(), H) * H.powi(2);
        let w3 = w_of(kind, SVec::<f64, 3>::zero(), H) * H.powi(3);
        let (r2, r3) = (reference_w0(name, 2), reference_w0(name, 3));
        assert!((w2 - r2).abs() <= 1e-10 * r2, "{name} 2-D: W(0) h^2 = {w2}, table {r2}");
        assert!((w3 - r3).abs() <= 1e-10 * r3, "{name} 3-D: W(0) h^3 = {w3}, table {r3}");
    }
}

#[test]
fn static_and_dispatched_forms_agree() {
    let mut rng = Rng(7);
    for _ in 0..200 {
        let r = rng.point::<3>(H);
        assert_eq!(WendlandC4::w(r, H), w_of(SphKernelKind::WendlandC4, r, H));
        assert_eq!(CubicSpline::grad_w(r, H), grad_w_of(SphKernelKind::CubicSpline, r, H));
        assert_eq!(CubicSpline::dw_dh(r, H), dw_dh_of(SphKernelKind::CubicSpline, r, H));
    }
    assert_eq!(WendlandC4::KIND, SphKernelKind::WendlandC4);
    assert_eq!(CubicSpline::KIND, SphKernelKind::CubicSpline);
}

fn check_f32<const D: usize>(kind: SphKernelKind) {
    let mut rng = Rng(0x5851_F42D_4C95_7F2D ^ D as u64);
    let h32 = H as f32;
    let h = h32 as f64;
    let w0 = w_of(kind, SVec::<f64, D>::zero(), h);
    let scale = w0 / h;
    let mut compared = 0;
    for _ in 0..5000 {
        let r64 = rng.point::<D>(h);
        let mut r32 = [0.0f32; D];
        for k in 0..D {
            r32[k] = r64[k] as f32;
        }
        // The f64 reference at the f32-rounded input.
        let r = SVec::<f64, D>::from_f64(&r32.map(|x| x as f64));
        let r32 = SVec(r32);
        let w = w_of(kind, r, h);
        if w < 1e-3 * w0 {
            continue;
        }
        compared += 1;
        let w32 = w_of(kind, r32, h32) as f64;
        assert!((w32 - w).abs() <= 1e-5 * w, "{kind:?} {D}-D W: f32 {w32} vs f64 {w}");
        let g = grad_w_of(kind, r, h);
        let g32 = grad_w_of(kind, r32, h32);
        let gl = g.length();
        for k in 0..D {
            let e = (g32[k] as f64 - g[k]).abs();
            assert!(
                e <= 1e-5 * gl,
                "{kind:?} {D}-D grad W_{k}: f32 {} vs f64 {}",
                g32[k],
                g[k]
            );
        }
        let a = dw_dh_of(kind, r, h);
        let a32 = dw_dh_of(kind, r32, h32) as f64;
        assert!(
            (a32 - a).abs() <= 1e-5 * a.abs() + 1e-6 * scale,
            "{kind:?} {D}-D dW/dh: f32 {a32} vs f64 {a}"
        );
    }
    assert!(compared > 500, "too few points compared: {compared}");
}

#[test]
fn f32_agrees_with_f64() {
    for kind in KINDS {
        check_f32::<2>(kind);
        check_f32::<3>(kind);
    }
}

fn function_names(module: &naga::Module) -> Vec<String> {
    module.functions.iter().filter_map(|(_, f)| f.name.clone()).collect()
}

#[test]
fn wgsl_library_validates_with_naga() {
    for kind in KINDS {
        for dim in [2u32, 3] {
            let lib = wgsl_library(kind, dim);
            assert_eq!(lib, wgsl_library(kind, dim), "not deterministic");
            let src = format!(
                "{}{lib}\
                 @group(0) @binding(0) var<storage, read_write> result: array<f32>;\n\
                 @compute @workgroup_size(64)\n\
                 fn main(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    \
                 let r = Vec(0.01 * f32(gid.x));\n    \
                 let g = grad_w(r, 0.5);\n    \
                 result[gid.x] = w(r, 0.5) + dw_dh(r, 0.5) + g[0] + component(g, 2u);\n}}\n",
                prelude(dim)
            );
            let module = naga::front::wgsl::parse_str(&src)
                .unwrap_or_else(|e| panic!("{kind:?} {dim}-D: {}", e.emit_to_string(&src)));
            naga::valid::Validator::new(
                naga::valid::ValidationFlags::all(),
                naga::valid::Capabilities::default(),
            )
            .validate(&module)
            .unwrap_or_else(|e| panic!("{kind:?} {dim}-D: {}", e.emit_to_string(&src)));

            // Naming contract: only w, grad_w, dw_dh and sph_* helpers beyond the prelude.
            let pre = naga::front::wgsl::parse_str(&prelude(dim)).unwrap();
            let pre_names = function_names(&pre);
            for name in function_names(&module) {
                if pre_names.contains(&name) {
                    continue;
                }
                assert!(
                    ["w", "grad_w", "dw_dh"].contains(&name.as_str()) || name.starts_with("sph_"),
                    "{kind:?} {dim}-D: unexpected WGSL function `{name}`"
                );
            }
            for f in [
                "fn w(r: Vec, h: f32) -> f32",
                "fn grad_w(r: Vec, h: f32) -> Vec",
                "fn dw_dh(r: Vec, h: f32) -> f32",
            ] {
                assert!(lib.contains(f), "{kind:?} {dim}-D: missing `{f}`");
            }
        }
    }
}
