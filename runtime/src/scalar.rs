//! The floating-point scalar a backend computes in: `f32` (CPU and GPU) or `f64` (the CPU
//! accuracy reference). Generated CPU kernels are generic over it.

use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, Sub, SubAssign};

/// Which scalar a backend uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ScalarKind {
    F32,
    F64,
}

/// A floating-point scalar usable in generated kernels.
pub trait Scalar:
    crate::dsl::DslNum
    + crate::dsl::DslCast
    + Copy
    + Send
    + Sync
    + Debug
    + Default
    + PartialEq
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Rem<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + Sum
    + 'static
{
    const KIND: ScalarKind;
    /// Whether the generated kernels have their x86-64-v3 and v4 copies for this scalar
    /// (`cpu_launch::KernelCopy`): f32 only; the f64 backend is the reference, whose build
    /// time matters more than its speed.
    const WIDE_COPIES: bool;
    const ZERO: Self;
    const ONE: Self;
    const PI: Self;
    /// Machine epsilon of the type.
    const EPSILON: Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn from_u32(v: u32) -> Self;
    fn from_i32(v: i32) -> Self;
    /// Truncation toward zero, saturating at the type's bounds (like WGSL `u32(x)`).
    fn to_u32(self) -> u32;
    /// Truncation toward zero, saturating (like WGSL `i32(x)`).
    fn to_i32(self) -> i32;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn exp(self) -> Self;
    fn powf(self, e: Self) -> Self;
    fn floor(self) -> Self;
    fn min(self, o: Self) -> Self;
    fn max(self, o: Self) -> Self;
    fn is_finite(self) -> bool;
    /// `clamp` that never panics (WGSL semantics: `min(max(x, lo), hi)`).
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        self.max(lo).min(hi)
    }
}

macro_rules! impl_scalar {
    ($t:ty, $kind:expr, $pi:expr, $int:ty, $integral:expr) => {
        impl Scalar for $t {
            const KIND: ScalarKind = $kind;
            const WIDE_COPIES: bool = matches!($kind, ScalarKind::F32);
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const PI: Self = $pi;
            const EPSILON: Self = <$t>::EPSILON;
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn from_u32(v: u32) -> Self {
                v as $t
            }
            #[inline(always)]
            fn from_i32(v: i32) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_u32(self) -> u32 {
                self as u32
            }
            #[inline(always)]
            fn to_i32(self) -> i32 {
                self as i32
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn powf(self, e: Self) -> Self {
                <$t>::powf(self, e)
            }
            /// Exact floor without the libm call that x86-64's baseline (no SSE4.1 `round`)
            /// compiles `floor` to: a call in a kernel body spills every live float
            /// register. Values of at least 2^mantissa are integers already; NaN and the
            /// infinities return unchanged; the sign of zero is kept.
            #[inline(always)]
            fn floor(self) -> Self {
                if self.is_nan() || self.abs() >= $integral {
                    return self;
                }
                let t = self as $int as $t;
                let down = if t > self { t - 1.0 } else { t };
                down.copysign(self)
            }
            #[inline(always)]
            fn min(self, o: Self) -> Self {
                <$t>::min(self, o)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}

// The integer type of the floor and 2^(mantissa bits), from which every value is integral.
impl_scalar!(f32, ScalarKind::F32, std::f32::consts::PI, i32, 8_388_608.0);
impl_scalar!(f64, ScalarKind::F64, std::f64::consts::PI, i64, 4_503_599_627_370_496.0);
