//! Boundary handling as kernels: every model provides, for each fluid particle, the boundary's
//! density contribution `boundary_density` (rho_b,i) and gradient sum `boundary_gradient`
//! (g_b,i, the boundary counterpart of sum_j m_j grad W_ij). The pressure solvers use only
//! these two fields, so no solver branches on the boundary method.

pub mod mesh_sampling;
pub mod particles;
pub mod sampling;
pub mod sdf;

pub use particles::{ParticleBoundary, WallOptions};
pub use sdf::SdfBoundary;

use crate::neighbors::CellStructure;
use adasph_runtime::{Backend, KernelMeta, ParticleSet, RuntimeError};

/// The pressure term of a wall mirrors the fluid particle's pressure onto it (p_b = p_i,
/// rho_b = rho_i), so a wall term is beta = 2 times p_i / rho_i^2 g_b (Akinci et al. 2012
/// use 1; with 2 a uniform pressure exerts no net force on a particle with a complete
/// neighbourhood, so hydrostatic pressure is right up to the wall).
pub const PRESSURE_MIRROR: f64 = 2.0;

/// A boundary model.
pub trait BoundaryModel: Send {
    fn name(&self) -> &'static str;
    /// The kernels it launches on the fluid set (for the fluid's field plan).
    fn fluid_kernels(&self) -> Vec<&'static KernelMeta>;
    /// Kernels it launches once, on its own data, when it is built.
    fn setup_kernels(&self) -> Vec<&'static KernelMeta> {
        Vec::new()
    }
    /// Compute `boundary_density` and `boundary_gradient` for the fluid's current positions.
    /// `fluid_cells` is the fluid's single-level cell structure of its current order, where
    /// there is one (a boundary may share its grid).
    fn update(
        &mut self,
        backend: &mut dyn Backend,
        fluid: &ParticleSet,
        fluid_cells: Option<&CellStructure>,
    ) -> Result<(), RuntimeError>;
    /// Called after positions advance.
    fn after_advance(&mut self, _backend: &mut dyn Backend, _fluid: &ParticleSet) -> Result<(), RuntimeError> {
        Ok(())
    }
    /// Boundary particles, if the model has any.
    fn particles(&self) -> usize {
        0
    }
    /// No-slip walls: add the wall friction (kinematic viscosity `nu`) to the fluid's
    /// accelerations `a` after [`BoundaryModel::update`] (`fluid_cells`: the fluid's cell
    /// structure, for the walls' ghost velocities). Only models built with friction
    /// implement it (scene validation allows it for particle boundaries only).
    fn add_friction(
        &mut self,
        _backend: &mut dyn Backend,
        _fluid: &ParticleSet,
        _fluid_cells: &crate::neighbors::CellStructure,
        _nu: f64,
        _rho0: f64,
    ) -> Result<(), RuntimeError> {
        Err(RuntimeError::Backend(adasph_runtime::BackendError::Unsupported(
            format!("wall friction with the {} boundary model", self.name()),
        )))
    }
}
