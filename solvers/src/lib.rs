//! adasph-solvers: the physics modules, written as DSL kernels plus host-side control.

pub mod density;
pub mod neighbors;
