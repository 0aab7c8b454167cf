//! IISPH (Ihmsen et al. 2014) behind the `PressureSolver` trait: predict advection, relaxed
//! Jacobi iterations on the pressure, then the pressure acceleration (docs/solvers.md).

use super::pressure_solver::{PressureSolver, SolveReport, StepContext};
use crate::dfsph::deviation_sum;
use crate::fluid::advance_velocity;
use crate::iisph::*;
use adasph_runtime::scene::SolverSpec;
use adasph_runtime::{KernelLaunch, KernelMeta, RuntimeError};

/// The paper's relaxation factor of the Jacobi iterations.
pub const IISPH_OMEGA: f64 = 0.5;

/// The paper's warm start: p^0 = 1/2 p(t - dt).
pub const IISPH_WARM_START: f64 = 0.5;

/// Implicit incompressible SPH (Ihmsen, Cornelis, Solenthaler, Horvath & Teschner 2014).
/// Its state between steps is the pressure field `p` alone (carried by checkpoints with
/// every field), so it has no host-side state.
pub struct Iisph {
    /// Mean predicted density error that ends the iterations, in percent.
    pub density_tolerance_percent: f64,
    pub min_iterations: u32,
    pub max_iterations: u32,
    pub warm_start: bool,
    pub omega: f64,
}

impl Iisph {
    pub fn from_spec(s: &SolverSpec) -> Self {
        Iisph {
            density_tolerance_percent: s.density_tolerance_percent,
            min_iterations: s.min_iterations,
            max_iterations: s.max_iterations,
            warm_start: s.warm_start,
            omega: IISPH_OMEGA,
        }
    }
}

impl PressureSolver for Iisph {
    fn name(&self) -> &'static str {
        "iisph"
    }

    fn kernels(&self) -> Vec<&'static KernelMeta> {
        // `advance_velocity` is a core kernel.
        vec![
            &iisph_predict_advection,
            &iisph_dij_pj,
            &iisph_pressure_iteration,
            &deviation_sum,
            &iisph_pressure_velocity,
        ]
    }

    /// beta = 1, as the paper's boundary force (Akinci et al. 2012) and SPlisHSPlasH: then
    /// a_ii = -dt^2 / rho_i^2 [|g_f + g_b|^2 + sum_j m_i m_j |grad W_ij|^2] is never positive,
    /// whereas with 2 the term (g_f + 2 g_b) . (g_f + g_b) can change its sign near a wall.
    fn wall_pressure_factor(&self) -> f64 {
        1.0
    }

    fn pressure_step(&mut self, ctx: &mut StepContext<'_>) -> Result<SolveReport, RuntimeError> {
        // v_adv = v + dt a_nonpressure.
        KernelLaunch::new(&advance_velocity, ctx.fluid)
            .real("dt", ctx.dt)
            .run(&mut *ctx.backend)?;
        let warm = if self.warm_start && ctx.dt_previous > 0.0 {
            IISPH_WARM_START
        } else {
            0.0
        };
        KernelLaunch::new(&iisph_predict_advection, ctx.fluid)
            .real("beta", ctx.beta)
            .real("dt", ctx.dt)
            .real("warm_start", warm)
            .neighbors(None, ctx.neighbors)
            .run(&mut *ctx.backend)?;

        // As SPlisHSPlasH: iterate until the mean error is under the tolerance and at least
        // `min_iterations` were made, at most `max_iterations`.
        let n = ctx.fluid.len().max(1) as f64;
        let mut report = SolveReport::default();
        let mut converged = false;
        while (!converged || report.iterations < self.min_iterations) && report.iterations < self.max_iterations {
            KernelLaunch::new(&iisph_dij_pj, ctx.fluid)
                .real("dt", ctx.dt)
                .neighbors(None, ctx.neighbors)
                .run(&mut *ctx.backend)?;
            KernelLaunch::new(&iisph_pressure_iteration, ctx.fluid)
                .real("rho0", ctx.rest_density)
                .real("dt", ctx.dt)
                .real("omega", self.omega)
                .real("support_mass_density", ctx.support_mass_density)
                .neighbors(None, ctx.neighbors)
                .run(&mut *ctx.backend)?;
            let sum = KernelLaunch::new(&deviation_sum, ctx.fluid).run(&mut *ctx.backend)?;
            report.error_percent = 100.0 * sum.as_real().unwrap_or(f64::NAN) / n;
            report.iterations += 1;
            converged = report.error_percent <= self.density_tolerance_percent;
        }

        KernelLaunch::new(&iisph_pressure_velocity, ctx.fluid)
            .real("beta", ctx.beta)
            .real("dt", ctx.dt)
            .neighbors(None, ctx.neighbors)
            .run(&mut *ctx.backend)?;
        Ok(report)
    }
}
