//! Operations the generated CPU code calls, with the semantics WGSL gives them, so that
//! both backends compute the same thing: integer arithmetic wraps, `x / 0 == x`,
//! `x % 0 == 0`, shift counts are taken mod 32, float-to-integer conversion saturates.

use crate::scalar::Scalar;

/// `abs`, `min`, `max`, `clamp` on every numeric DSL type.
pub trait DslNum: Copy {
    fn dsl_abs(self) -> Self;
    fn dsl_min(self, o: Self) -> Self;
    fn dsl_max(self, o: Self) -> Self;
    /// `min(max(self, lo), hi)`, WGSL's definition (never panics, unlike `Ord::clamp`).
    #[inline(always)]
    fn dsl_clamp(self, lo: Self, hi: Self) -> Self {
        self.dsl_max(lo).dsl_min(hi)
    }
}

macro_rules! impl_dsl_num {
    ($($t:ty => $abs:ident),*) => {$(
        impl DslNum for $t {
            #[inline(always)]
            fn dsl_abs(self) -> Self {
                self.$abs()
            }
            #[inline(always)]
            fn dsl_min(self, o: Self) -> Self {
                self.min(o)
            }
            #[inline(always)]
            fn dsl_max(self, o: Self) -> Self {
                self.max(o)
            }
        }
    )*};
}
impl_dsl_num!(f32 => abs, f64 => abs, i32 => wrapping_abs);

impl DslNum for u32 {
    #[inline(always)]
    fn dsl_abs(self) -> Self {
        self
    }
    #[inline(always)]
    fn dsl_min(self, o: Self) -> Self {
        self.min(o)
    }
    #[inline(always)]
    fn dsl_max(self, o: Self) -> Self {
        self.max(o)
    }
}

/// Integer division, remainder and shifts with WGSL semantics.
pub trait DslInt: Copy {
    fn dsl_add(self, o: Self) -> Self;
    fn dsl_sub(self, o: Self) -> Self;
    fn dsl_mul(self, o: Self) -> Self;
    fn dsl_div(self, o: Self) -> Self;
    fn dsl_rem(self, o: Self) -> Self;
    fn dsl_shl(self, s: u32) -> Self;
    fn dsl_shr(self, s: u32) -> Self;
}

macro_rules! impl_dsl_int {
    ($($t:ty),*) => {$(
        impl DslInt for $t {
            #[inline(always)]
            fn dsl_add(self, o: Self) -> Self {
                self.wrapping_add(o)
            }
            #[inline(always)]
            fn dsl_sub(self, o: Self) -> Self {
                self.wrapping_sub(o)
            }
            #[inline(always)]
            fn dsl_mul(self, o: Self) -> Self {
                self.wrapping_mul(o)
            }
            #[inline(always)]
            fn dsl_div(self, o: Self) -> Self {
                if o == 0 { self } else { self.wrapping_div(o) }
            }
            #[inline(always)]
            fn dsl_rem(self, o: Self) -> Self {
                if o == 0 { 0 } else { self.wrapping_rem(o) }
            }
            #[inline(always)]
            fn dsl_shl(self, s: u32) -> Self {
                self.wrapping_shl(s)
            }
            #[inline(always)]
            fn dsl_shr(self, s: u32) -> Self {
                self.wrapping_shr(s)
            }
        }
    )*};
}
impl_dsl_int!(u32, i32);

/// Conversions between the DSL's numeric types (`as`, `to_real`, `to_u32`, `to_i32`).
pub trait DslCast: Copy {
    fn dsl_to_real<S: Scalar>(self) -> S;
    fn dsl_to_u32(self) -> u32;
    fn dsl_to_i32(self) -> i32;
}

impl DslCast for f32 {
    #[inline(always)]
    fn dsl_to_real<S: Scalar>(self) -> S {
        S::from_f64(self as f64)
    }
    #[inline(always)]
    fn dsl_to_u32(self) -> u32 {
        self as u32
    }
    #[inline(always)]
    fn dsl_to_i32(self) -> i32 {
        self as i32
    }
}
impl DslCast for f64 {
    #[inline(always)]
    fn dsl_to_real<S: Scalar>(self) -> S {
        S::from_f64(self)
    }
    #[inline(always)]
    fn dsl_to_u32(self) -> u32 {
        self as u32
    }
    #[inline(always)]
    fn dsl_to_i32(self) -> i32 {
        self as i32
    }
}
impl DslCast for u32 {
    #[inline(always)]
    fn dsl_to_real<S: Scalar>(self) -> S {
        S::from_u32(self)
    }
    #[inline(always)]
    fn dsl_to_u32(self) -> u32 {
        self
    }
    #[inline(always)]
    fn dsl_to_i32(self) -> i32 {
        self as i32
    }
}
impl DslCast for i32 {
    #[inline(always)]
    fn dsl_to_real<S: Scalar>(self) -> S {
        S::from_i32(self)
    }
    #[inline(always)]
    fn dsl_to_u32(self) -> u32 {
        self as u32
    }
    #[inline(always)]
    fn dsl_to_i32(self) -> i32 {
        self
    }
}
