//! `SVec<S, D>`: the scene's vector (2-D or 3-D) of scalar `S`, the CPU form of the DSL's `Vec`.

use crate::scalar::Scalar;
use std::ops::{Add, AddAssign, Div, DivAssign, Index, Mul, MulAssign, Neg, Sub, SubAssign};

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(transparent)]
pub struct SVec<S, const D: usize>(pub [S; D]);

impl<S: Scalar, const D: usize> Default for SVec<S, D> {
    fn default() -> Self {
        Self::zero()
    }
}

impl<S: Scalar, const D: usize> SVec<S, D> {
    #[inline(always)]
    pub fn zero() -> Self {
        SVec([S::ZERO; D])
    }
    #[inline(always)]
    pub fn splat(v: S) -> Self {
        SVec([v; D])
    }
    #[inline(always)]
    pub fn from_f64(c: &[f64]) -> Self {
        let mut out = [S::ZERO; D];
        for (o, v) in out.iter_mut().zip(c) {
            *o = S::from_f64(*v);
        }
        SVec(out)
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> S {
        let mut s = S::ZERO;
        for k in 0..D {
            s += self.0[k] * o.0[k];
        }
        s
    }
    #[inline(always)]
    pub fn length_squared(self) -> S {
        self.dot(self)
    }
    #[inline(always)]
    pub fn length(self) -> S {
        self.length_squared().sqrt()
    }
    /// The unit vector; the zero vector for a zero input (the DSL's `normalize`, same on GPU).
    #[inline(always)]
    pub fn normalize(self) -> Self {
        let l = self.length();
        if l > S::ZERO { self / l } else { Self::zero() }
    }
    /// The periodic minimum image of the difference `self` (the DSL's `min_image`, same on
    /// GPU): along every axis with `period[k] > 0`, `r - period round(r / period)` (halves
    /// rounded up); other axes unchanged.
    #[inline(always)]
    pub fn min_image(self, period: Self) -> Self {
        let mut out = self.0;
        for (r, p) in out.iter_mut().zip(period.0) {
            if p > S::ZERO {
                *r = *r - p * (*r / p + S::from_f64(0.5)).floor();
            }
        }
        SVec(out)
    }
    /// Component `k`; 0 for `k >= D` (the DSL's `component`, same on GPU).
    #[inline(always)]
    pub fn component(self, k: u32) -> S {
        let k = k as usize;
        if k < D { self.0[k] } else { S::ZERO }
    }
}

impl<S, const D: usize> Index<usize> for SVec<S, D> {
    type Output = S;
    #[inline(always)]
    fn index(&self, k: usize) -> &S {
        &self.0[k]
    }
}

macro_rules! vec_binop {
    ($tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt) => {
        impl<S: Scalar, const D: usize> $tr for SVec<S, D> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut out = self.0;
                for k in 0..D {
                    out[k] = self.0[k] $op o.0[k];
                }
                SVec(out)
            }
        }
        impl<S: Scalar, const D: usize> $tra for SVec<S, D> {
            #[inline(always)]
            fn $fa(&mut self, o: Self) {
                *self = *self $op o;
            }
        }
    };
}
vec_binop!(Add, add, AddAssign, add_assign, +);
vec_binop!(Sub, sub, SubAssign, sub_assign, -);

impl<S: Scalar, const D: usize> Mul<S> for SVec<S, D> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: S) -> Self {
        let mut out = self.0;
        for o in out.iter_mut() {
            *o *= s;
        }
        SVec(out)
    }
}
impl<S: Scalar, const D: usize> MulAssign<S> for SVec<S, D> {
    #[inline(always)]
    fn mul_assign(&mut self, s: S) {
        *self = *self * s;
    }
}
impl<S: Scalar, const D: usize> Div<S> for SVec<S, D> {
    type Output = Self;
    #[inline(always)]
    fn div(self, s: S) -> Self {
        let mut out = self.0;
        for o in out.iter_mut() {
            *o /= s;
        }
        SVec(out)
    }
}
impl<S: Scalar, const D: usize> DivAssign<S> for SVec<S, D> {
    #[inline(always)]
    fn div_assign(&mut self, s: S) {
        *self = *self / s;
    }
}
impl<S: Scalar, const D: usize> Neg for SVec<S, D> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self * (-S::ONE)
    }
}

/// `s * v` (the orphan rule forbids `impl Mul<SVec<S, D>> for S` generically).
#[inline(always)]
pub fn scale<S: Scalar, const D: usize>(s: S, v: SVec<S, D>) -> SVec<S, D> {
    v * s
}

impl<const D: usize> Mul<SVec<f32, D>> for f32 {
    type Output = SVec<f32, D>;
    #[inline(always)]
    fn mul(self, v: SVec<f32, D>) -> SVec<f32, D> {
        v * self
    }
}
impl<const D: usize> Mul<SVec<f64, D>> for f64 {
    type Output = SVec<f64, D>;
    #[inline(always)]
    fn mul(self, v: SVec<f64, D>) -> SVec<f64, D> {
        v * self
    }
}
