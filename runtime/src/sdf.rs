//! Signed distance functions of the scene's boundary geometry (negative inside a solid).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SdfScene {
    pub primitives: Vec<SdfPrimitive>,
}
#[derive(Clone, Debug, PartialEq)]
pub enum SdfPrimitive {}
/// WGSL of `sdf(p)` and `sdf_grad(p)` over the `sdf_prims` binding.
pub const WGSL_LIBRARY: &str = "";
