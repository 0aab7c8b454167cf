//! SPH kernel functions W(r, h) with support radius h (W = 0 for |r| >= h), in the
//! convention and constants of Dehnen & Aly 2012, Table 1 (../shared/refs/sph_kernels):
//! W(r, h) = C / h^D * w(q), q = |r| / h.
//!
//! All three functions are written in terms of the shape w(q), g(q) = w'(q) / q and
//! s(q) = D w(q) + q w'(q), so that
//! - grad W = C / h^(D+2) * g(q) * r (no division by |r|: exactly zero at r = 0),
//! - dW/dh  = -C / h^(D+1) * s(q)    (from W = C h^-D w(|r|/h) at fixed r).
//!
//! The WGSL library performs the same operations in the same order, so the GPU agrees with
//! the f32 CPU path to rounding.

use crate::scalar::Scalar;
use crate::svec::SVec;
use std::fmt::Write;

/// Which kernel function a scene uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SphKernelKind {
    #[default]
    WendlandC4,
    CubicSpline,
}

/// A kernel function, evaluated by generated CPU code.
pub trait SphKernelFn: Copy + Send + Sync + 'static {
    const KIND: SphKernelKind;
    /// W(r, h).
    fn w<S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> S;
    /// The gradient of W with respect to r.
    fn grad_w<S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> SVec<S, D>;
    /// The derivative of W with respect to the support radius h.
    fn dw_dh<S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> S;
}

/// Wendland C4: w = (1-q)^6 (1 + 6q + 35q^2/3); C = 9/pi (2-D), 495/(32 pi) (3-D).
#[derive(Clone, Copy, Debug, Default)]
pub struct WendlandC4;
/// Cubic spline M4: w = (1-q)^3 - 4(1/2-q)^3_+; C = 80/(7 pi) (2-D), 16/pi (3-D).
#[derive(Clone, Copy, Debug, Default)]
pub struct CubicSpline;

/// The dimensionless shape of a kernel, q in [0, 1).
trait Shape {
    /// Normalisation C in 2-D and 3-D (Dehnen & Aly 2012, Table 1).
    const C2: f64;
    const C3: f64;
    /// w(q).
    fn shape_w<S: Scalar>(q: S) -> S;
    /// g(q) = w'(q) / q (finite at q = 0).
    fn shape_g<S: Scalar>(q: S) -> S;
    /// s(q) = d w(q) + q w'(q).
    fn shape_s<S: Scalar>(q: S, d: S) -> S;
}

impl Shape for WendlandC4 {
    const C2: f64 = 9.0 / std::f64::consts::PI;
    const C3: f64 = 495.0 / (32.0 * std::f64::consts::PI);
    #[inline(always)]
    fn shape_w<S: Scalar>(q: S) -> S {
        let t = S::ONE - q;
        let t2 = t * t;
        let t6 = t2 * t2 * t2;
        t6 * (S::ONE + q * (S::from_f64(6.0) + q * S::from_f64(35.0 / 3.0)))
    }
    // w' = -(56/3) q (1-q)^5 (1 + 5q)
    #[inline(always)]
    fn shape_g<S: Scalar>(q: S) -> S {
        let t = S::ONE - q;
        let t2 = t * t;
        let t5 = t2 * t2 * t;
        t5 * (S::from_f64(-56.0 / 3.0) + q * S::from_f64(-280.0 / 3.0))
    }
    // s = (1-q)^5 [d (1-q) (1 + 6q + 35q^2/3) - (56/3) q^2 (1 + 5q)]
    #[inline(always)]
    fn shape_s<S: Scalar>(q: S, d: S) -> S {
        let t = S::ONE - q;
        let t2 = t * t;
        let t5 = t2 * t2 * t;
        let poly = S::ONE + q * (S::from_f64(6.0) + q * S::from_f64(35.0 / 3.0));
        let tail = S::from_f64(-56.0 / 3.0) + q * S::from_f64(-280.0 / 3.0);
        t5 * (d * t * poly + q * q * tail)
    }
}

// Both pieces are evaluated and one is selected: no branch on q < 1/2 to mispredict in the
// neighbour loops (the unused piece may be infinite at q = 0; it is discarded).
impl Shape for CubicSpline {
    const C2: f64 = 80.0 / (7.0 * std::f64::consts::PI);
    const C3: f64 = 16.0 / std::f64::consts::PI;
    // q < 1/2: w = 1/2 - 3q^2 + 3q^3; else w = (1-q)^3
    #[inline(always)]
    fn shape_w<S: Scalar>(q: S) -> S {
        let inner = S::from_f64(0.5) + q * q * (S::from_f64(-3.0) + q * S::from_f64(3.0));
        let t = S::ONE - q;
        let outer = t * t * t;
        if q < S::from_f64(0.5) { inner } else { outer }
    }
    // q < 1/2: w' = q (9q - 6); else w' = -3 (1-q)^2
    #[inline(always)]
    fn shape_g<S: Scalar>(q: S) -> S {
        let inner = S::from_f64(-6.0) + q * S::from_f64(9.0);
        let t = S::ONE - q;
        let outer = S::from_f64(-3.0) * t * t / q;
        if q < S::from_f64(0.5) { inner } else { outer }
    }
    // q < 1/2: s = d/2 + q^2 (-(3d + 6) + (3d + 9) q); else s = (1-q)^2 (d (1-q) - 3q)
    #[inline(always)]
    fn shape_s<S: Scalar>(q: S, d: S) -> S {
        let three_d = S::from_f64(3.0) * d;
        let inner = S::from_f64(0.5) * d + q * q * ((-three_d - S::from_f64(6.0)) + q * (three_d + S::from_f64(9.0)));
        let t = S::ONE - q;
        let outer = t * t * (d * t - S::from_f64(3.0) * q);
        if q < S::from_f64(0.5) { inner } else { outer }
    }
}

/// C / h^D with hi = 1/h.
#[inline(always)]
fn norm_over_h_pow_d<K: Shape, S: Scalar, const D: usize>(hi: S) -> S {
    const { assert!(D == 2 || D == 3, "SPH kernels are defined for D = 2 and D = 3") };
    if D == 2 {
        S::from_f64(K::C2) * (hi * hi)
    } else {
        S::from_f64(K::C3) * (hi * hi * hi)
    }
}

#[inline(always)]
fn w_impl<K: Shape, S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> S {
    let r2 = r.length_squared();
    if r2 >= h * h {
        return S::ZERO;
    }
    let hi = S::ONE / h;
    let q = r2.sqrt() * hi;
    norm_over_h_pow_d::<K, S, D>(hi) * K::shape_w(q)
}

#[inline(always)]
fn grad_w_impl<K: Shape, S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> SVec<S, D> {
    let r2 = r.length_squared();
    if r2 >= h * h {
        return SVec::zero();
    }
    let hi = S::ONE / h;
    let q = r2.sqrt() * hi;
    r * (norm_over_h_pow_d::<K, S, D>(hi) * (hi * hi) * K::shape_g(q))
}

#[inline(always)]
fn dw_dh_impl<K: Shape, S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> S {
    let r2 = r.length_squared();
    if r2 >= h * h {
        return S::ZERO;
    }
    let hi = S::ONE / h;
    let q = r2.sqrt() * hi;
    -(norm_over_h_pow_d::<K, S, D>(hi) * hi) * K::shape_s(q, S::from_u32(D as u32))
}

macro_rules! impl_kernel_fn {
    ($t:ty, $kind:expr) => {
        impl SphKernelFn for $t {
            const KIND: SphKernelKind = $kind;
            #[inline(always)]
            fn w<S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> S {
                w_impl::<Self, S, D>(r, h)
            }
            #[inline(always)]
            fn grad_w<S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> SVec<S, D> {
                grad_w_impl::<Self, S, D>(r, h)
            }
            #[inline(always)]
            fn dw_dh<S: Scalar, const D: usize>(r: SVec<S, D>, h: S) -> S {
                dw_dh_impl::<Self, S, D>(r, h)
            }
        }
    };
}
impl_kernel_fn!(WendlandC4, SphKernelKind::WendlandC4);
impl_kernel_fn!(CubicSpline, SphKernelKind::CubicSpline);

/// W(r, h) of the kernel `kind` chosen at run time (host code, benchmarks).
#[inline]
pub fn w_of<S: Scalar, const D: usize>(kind: SphKernelKind, r: SVec<S, D>, h: S) -> S {
    match kind {
        SphKernelKind::WendlandC4 => WendlandC4::w(r, h),
        SphKernelKind::CubicSpline => CubicSpline::w(r, h),
    }
}

/// grad W(r, h) of the kernel `kind` chosen at run time.
#[inline]
pub fn grad_w_of<S: Scalar, const D: usize>(kind: SphKernelKind, r: SVec<S, D>, h: S) -> SVec<S, D> {
    match kind {
        SphKernelKind::WendlandC4 => WendlandC4::grad_w(r, h),
        SphKernelKind::CubicSpline => CubicSpline::grad_w(r, h),
    }
}

/// dW/dh(r, h) of the kernel `kind` chosen at run time.
#[inline]
pub fn dw_dh_of<S: Scalar, const D: usize>(kind: SphKernelKind, r: SVec<S, D>, h: S) -> S {
    match kind {
        SphKernelKind::WendlandC4 => WendlandC4::dw_dh(r, h),
        SphKernelKind::CubicSpline => CubicSpline::dw_dh(r, h),
    }
}

/// A WGSL f32 literal of `v` rounded to f32 as `Scalar::from_f64` does (shortest round-trip
/// form, so the GPU constant is bit-identical to the CPU one).
fn lit(v: f64) -> String {
    let s = format!("{:?}", v as f32);
    if s.contains('.') || s.contains('e') {
        s
    } else {
        format!("{s}.0")
    }
}

/// WGSL definitions of `w`, `grad_w` and `dw_dh` for `kind` in dimension `dim`.
///
/// Private helpers: `sph_w`, `sph_g`, `sph_s` (the shape functions) and `sph_norm` (C/h^D).
pub fn wgsl_library(kind: SphKernelKind, dim: u32) -> String {
    let d3 = dim != 2;
    let (name, c2, c3) = match kind {
        SphKernelKind::WendlandC4 => ("Wendland C4", WendlandC4::C2, WendlandC4::C3),
        SphKernelKind::CubicSpline => ("cubic spline M4", CubicSpline::C2, CubicSpline::C3),
    };
    let (c, hid) = if d3 { (c3, "hi * hi * hi") } else { (c2, "hi * hi") };
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// SPH kernel: {name}, {}-D, support radius h (Dehnen & Aly 2012, Table 1)",
        if d3 { 3 } else { 2 }
    );
    let _ = writeln!(s, "fn sph_norm(hi: f32) -> f32 {{ return {} * ({hid}); }}", lit(c));
    match kind {
        SphKernelKind::WendlandC4 => {
            let _ = write!(
                s,
                "fn sph_w(q: f32) -> f32 {{\n    \
                 let t = 1.0 - q;\n    let t2 = t * t;\n    let t6 = t2 * t2 * t2;\n    \
                 return t6 * (1.0 + q * (6.0 + q * {c35}));\n}}\n\
                 fn sph_g(q: f32) -> f32 {{\n    \
                 let t = 1.0 - q;\n    let t2 = t * t;\n    let t5 = t2 * t2 * t;\n    \
                 return t5 * ({m56} + q * {m280});\n}}\n\
                 fn sph_s(q: f32, d: f32) -> f32 {{\n    \
                 let t = 1.0 - q;\n    let t2 = t * t;\n    let t5 = t2 * t2 * t;\n    \
                 let poly = 1.0 + q * (6.0 + q * {c35});\n    \
                 let tail = {m56} + q * {m280};\n    \
                 return t5 * (d * t * poly + q * q * tail);\n}}\n",
                c35 = lit(35.0 / 3.0),
                m56 = lit(-56.0 / 3.0),
                m280 = lit(-280.0 / 3.0),
            );
        }
        SphKernelKind::CubicSpline => {
            s.push_str(
                "fn sph_w(q: f32) -> f32 {\n    \
                 if (q < 0.5) { return 0.5 + q * q * (-3.0 + q * 3.0); }\n    \
                 let t = 1.0 - q;\n    return t * t * t;\n}\n\
                 fn sph_g(q: f32) -> f32 {\n    \
                 if (q < 0.5) { return -6.0 + q * 9.0; }\n    \
                 let t = 1.0 - q;\n    return -3.0 * t * t / q;\n}\n\
                 fn sph_s(q: f32, d: f32) -> f32 {\n    \
                 if (q < 0.5) {\n        let three_d = 3.0 * d;\n        \
                 return 0.5 * d + q * q * ((-three_d - 6.0) + q * (three_d + 9.0));\n    }\n    \
                 let t = 1.0 - q;\n    return t * t * (d * t - 3.0 * q);\n}\n",
            );
        }
    }
    s.push_str(
        "fn w(r: Vec, h: f32) -> f32 {\n    \
         let r2 = dot(r, r);\n    if (r2 >= h * h) { return 0.0; }\n    \
         let hi = 1.0 / h;\n    let q = sqrt(r2) * hi;\n    \
         return sph_norm(hi) * sph_w(q);\n}\n\
         fn grad_w(r: Vec, h: f32) -> Vec {\n    \
         let r2 = dot(r, r);\n    if (r2 >= h * h) { return vec_zero(); }\n    \
         let hi = 1.0 / h;\n    let q = sqrt(r2) * hi;\n    \
         return r * (sph_norm(hi) * (hi * hi) * sph_g(q));\n}\n\
         fn dw_dh(r: Vec, h: f32) -> f32 {\n    \
         let r2 = dot(r, r);\n    if (r2 >= h * h) { return 0.0; }\n    \
         let hi = 1.0 / h;\n    let q = sqrt(r2) * hi;\n    \
         return -(sph_norm(hi) * hi) * sph_s(q, f32(DIM));\n}\n",
    );
    s
}
