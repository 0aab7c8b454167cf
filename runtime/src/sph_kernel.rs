//! SPH kernel functions W(r, h) with support radius h (W = 0 for |r| >= h), in the
//! convention and constants of Dehnen & Aly 2012, Table 1 (../shared/refs/sph_kernels).

use crate::scalar::Scalar;
use crate::svec::SVec;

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

#[derive(Clone, Copy, Debug, Default)]
pub struct WendlandC4;
#[derive(Clone, Copy, Debug, Default)]
pub struct CubicSpline;

/// WGSL definitions of `w`, `grad_w` and `dw_dh` for `kind` in dimension `dim`.
pub fn wgsl_library(kind: SphKernelKind, dim: u32) -> String {
    let _ = (kind, dim);
    String::new()
}
