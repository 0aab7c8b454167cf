//! adasph-solvers: the physics modules, written as DSL kernels plus host-side control.

pub mod adaptivity;
pub mod boundary;
pub mod density;
pub mod dfsph;
pub mod fluid;
pub mod iisph;
pub mod neighbors;
pub mod own_pressure;
pub mod simulation;
pub mod split_patterns;
pub mod wcsph;

use adasph_runtime::KernelMeta;

/// Every kernel of the physics modules (what `adasph shaders` writes and the shader and
/// cross-backend tests cover).
pub fn kernels() -> Vec<&'static KernelMeta> {
    let mut all: Vec<&'static KernelMeta> = vec![&density::density];
    all.extend_from_slice(neighbors::NeighborSearch::KERNELS);
    all.extend_from_slice(&[
        &fluid::fluid_density,
        &fluid::fluid_density_gradients,
        &fluid::gravity,
        &fluid::xsph_viscosity,
        &fluid::artificial_viscosity,
        &fluid::laplacian_viscosity,
        &fluid::advance_velocity,
        &fluid::advance_position,
        &fluid::wrap_positions,
        &fluid::max_speed,
        &fluid::min_support,
        &fluid::kinetic_energy,
        &fluid::compression_sum,
        &fluid::compression_max,
        &fluid::escaped_count,
        &wcsph::tait_pressure,
        &wcsph::pressure_acceleration,
        &dfsph::dfsph_density_factor,
        &dfsph::dfsph_density_pressure,
        &dfsph::dfsph_divergence_pressure,
        &dfsph::accumulate_pressure,
        &dfsph::accumulate_divergence_pressure,
        &dfsph::pressure_velocity_update,
        &dfsph::warm_start_pressure,
        &dfsph::deviation_sum,
        &iisph::iisph_predict_advection,
        &iisph::iisph_dij_pj,
        &iisph::iisph_pressure_iteration,
        &iisph::iisph_pressure_velocity,
        &boundary::particles::boundary_volume,
        &boundary::particles::particle_boundary_terms,
        &boundary::particles::particle_boundary_friction,
        &boundary::particles::wall_ghost_velocity,
        &boundary::sdf::sdf_boundary_terms,
        &boundary::sdf::sdf_keep_out,
    ]);
    for k in neighbors::MultiLevelSearch::KERNELS {
        if !all.iter().any(|q| std::ptr::eq(*q, *k)) {
            all.push(k);
        }
    }
    all.extend_from_slice(neighbors::constrained::CONSTRAINT_KERNELS);
    all.extend_from_slice(adaptivity::KERNELS);
    all.extend_from_slice(adaptivity::CORRECTION_KERNELS);
    all.extend_from_slice(&[
        &adaptivity::surface_distance::surface_distance_step,
        &adaptivity::surface_distance::surface_distance_commit,
        &adaptivity::sizing::target_mass_from_distance,
    ]);
    all
}
