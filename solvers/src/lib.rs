//! adasph-solvers: the physics modules, written as DSL kernels plus host-side control.

pub mod density;
pub mod neighbors;

use adasph_runtime::KernelMeta;

/// Every kernel of the physics modules (what `adasph shaders` writes and the shader and
/// cross-backend tests cover).
pub fn kernels() -> Vec<&'static KernelMeta> {
    let mut all: Vec<&'static KernelMeta> = vec![&density::density];
    all.extend_from_slice(neighbors::NeighborSearch::KERNELS);
    all
}
