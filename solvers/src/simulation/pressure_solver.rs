//! The pressure solvers behind one trait: each turns the non-pressure accelerations into the
//! velocities of the position update, and may correct the velocity divergence first.

use crate::dfsph::*;
use crate::fluid::advance_velocity;
use crate::wcsph::{pressure_acceleration, tait_pressure};
use adasph_runtime::scene::SolverSpec;
use adasph_runtime::{Backend, BufferId, KernelLaunch, KernelMeta, NeighborBuffers, ParticleSet, RuntimeError};

/// What a solver sees of the step.
pub struct StepContext<'a> {
    pub backend: &'a mut dyn Backend,
    pub fluid: &'a ParticleSet,
    pub neighbors: NeighborBuffers,
    pub rest_density: f64,
    /// The wall pressure factor (see `boundary::PRESSURE_MIRROR`).
    pub beta: f64,
    pub dt: f64,
    /// The previous step's dt (0 at the first step), for warm starts.
    pub dt_previous: f64,
    /// 100 mean max(rho / rho0 - 1, 0) of the densities at the start of the step.
    pub density_error_percent: f64,
    /// m / h^d of a rest lattice (`own_pressure_weight`).
    pub support_mass_density: f64,
    /// grad W_ij per pair of `neighbors` (`fluid_density_gradients`), where the step keeps
    /// them (`PressureSolver::reads_pair_gradients`).
    pub grad_w_ij: Option<BufferId>,
}

impl StepContext<'_> {
    /// The step's pair gradients; an error names them if the step keeps none.
    pub fn pair_gradients(&self) -> Result<BufferId, RuntimeError> {
        self.grad_w_ij.ok_or_else(|| RuntimeError::NoSuchField {
            set: self.fluid.name().to_string(),
            field: "grad_w_ij (per pair)".to_string(),
        })
    }
}

/// Iterations and the final error of a solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    pub iterations: u32,
    /// The solver's own measure at its last iteration, in percent.
    pub error_percent: f64,
}

pub trait PressureSolver: Send {
    fn name(&self) -> &'static str;
    fn kernels(&self) -> Vec<&'static KernelMeta>;
    /// After the densities are known, before the non-pressure forces (DFSPH: the factor and
    /// the divergence solve). `dt` is still the previous step's.
    fn prepare(&mut self, _ctx: &mut StepContext<'_>) -> Result<SolveReport, RuntimeError> {
        Ok(SolveReport::default())
    }
    /// Its own density pass, where it has one: a kernel that writes what
    /// `fluid_density_gradients` writes (it is launched with the same bindings, and `beta`,
    /// the wall pressure factor) and the solver's own per-particle terms, so that `prepare`
    /// need not pass over the pairs again.
    fn density_kernel(&self) -> Option<&'static KernelMeta> {
        None
    }
    /// Whether its kernels read the step's grad W_ij per pair (`StepContext::grad_w_ij`).
    fn reads_pair_gradients(&self) -> bool {
        false
    }
    /// The wall pressure factor beta of its pressure terms.
    fn wall_pressure_factor(&self) -> f64 {
        crate::boundary::PRESSURE_MIRROR
    }
    /// The largest stable dt of the solver itself (WCSPH: the speed of sound).
    fn max_dt(&self, _min_support: f64) -> f64 {
        f64::INFINITY
    }
    /// Given the non-pressure acceleration `a`, leave in `v` the velocity for x += dt v.
    fn pressure_step(&mut self, ctx: &mut StepContext<'_>) -> Result<SolveReport, RuntimeError>;
    /// The fields whose sum is the physical pressure (what frames show and validation compares).
    fn pressure_fields(&self) -> &'static [&'static str] {
        &["p"]
    }
    /// Host-side state a checkpoint must carry to continue bit for bit.
    fn state(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
    fn restore_state(&mut self, _state: &[(String, f64)]) {}
}

/// WCSPH with the Tait equation (Becker & Teschner 2007).
pub struct Wcsph {
    pub stiffness: f64,
    pub gamma: f64,
    pub speed_of_sound: f64,
    pub cfl: f64,
}

impl PressureSolver for Wcsph {
    fn name(&self) -> &'static str {
        "wcsph"
    }
    fn kernels(&self) -> Vec<&'static KernelMeta> {
        vec![&tait_pressure, &pressure_acceleration]
    }
    fn max_dt(&self, min_support: f64) -> f64 {
        // Acoustic CFL condition: a signal crosses at most a fraction of the support per step.
        self.cfl * 0.4 * min_support / self.speed_of_sound
    }
    fn pressure_step(&mut self, ctx: &mut StepContext<'_>) -> Result<SolveReport, RuntimeError> {
        let b = &mut *ctx.backend;
        KernelLaunch::new(&tait_pressure, ctx.fluid)
            .real("rho0", ctx.rest_density)
            .real("stiffness", self.stiffness)
            .real("gamma", self.gamma)
            .run(b)?;
        KernelLaunch::new(&pressure_acceleration, ctx.fluid)
            .real("beta", ctx.beta)
            .neighbors(None, ctx.neighbors)
            .run(b)?;
        KernelLaunch::new(&advance_velocity, ctx.fluid)
            .real("dt", ctx.dt)
            .run(b)?;
        Ok(SolveReport::default())
    }
}

/// DFSPH (Bender & Koschier 2015, 2017).
pub struct Dfsph {
    pub density_tolerance_percent: f64,
    pub divergence_tolerance_percent: f64,
    pub min_iterations: u32,
    pub divergence_min_iterations: u32,
    pub max_iterations: u32,
    pub warm_start: bool,
    /// Whether the last density / divergence solve reached its tolerance: a solve that hit
    /// the iteration limit (a violent start) leaves pressures that would kick the next step
    /// twice if re-applied, so its warm start is skipped.
    pub density_converged: bool,
    pub divergence_converged: bool,
    /// The dt each solve last ran with: warm starts rescale to the current dt.
    pub density_dt: f64,
    pub divergence_dt: f64,
}

impl Dfsph {
    pub fn from_spec(s: &SolverSpec) -> Self {
        Dfsph {
            density_converged: false,
            divergence_converged: false,
            density_dt: 0.0,
            divergence_dt: 0.0,
            density_tolerance_percent: s.density_tolerance_percent,
            divergence_tolerance_percent: s.divergence_tolerance_percent,
            min_iterations: s.min_iterations,
            divergence_min_iterations: s.divergence_min_iterations,
            max_iterations: s.max_iterations,
            warm_start: s.warm_start,
        }
    }

    fn update_velocity(&self, ctx: &mut StepContext<'_>) -> Result<(), RuntimeError> {
        KernelLaunch::new(&pressure_velocity_update, ctx.fluid)
            .buffer("grad_w_ij", ctx.pair_gradients()?)
            .real("beta", ctx.beta)
            .real("dt", ctx.dt)
            .neighbors(None, ctx.neighbors)
            .run(&mut *ctx.backend)?;
        Ok(())
    }

    /// Jacobi iterations: `solve.kernel` measures the error of the current velocities and
    /// proposes increments; while the mean deviation is over `solve.tolerance_percent` (or
    /// fewer than `solve.min_iterations` were made) `solve.accumulate` adds them to the
    /// pressure and its increments and they are applied to the velocities. The error reported
    /// is that of the final velocities.
    fn iterate(&self, ctx: &mut StepContext<'_>, solve: &Solve) -> Result<SolveReport, RuntimeError> {
        let n = ctx.fluid.len().max(1) as f64;
        let mut report = SolveReport::default();
        loop {
            self.measure(ctx, solve)?;
            let sum = KernelLaunch::new(&deviation_sum, ctx.fluid).run(&mut *ctx.backend)?;
            report.error_percent = 100.0 * sum.as_real().unwrap_or(f64::NAN) / n;
            let converged =
                report.iterations >= solve.min_iterations && report.error_percent <= solve.tolerance_percent;
            if converged || report.iterations >= self.max_iterations {
                break;
            }
            KernelLaunch::new(solve.accumulate, ctx.fluid).run(&mut *ctx.backend)?;
            self.update_velocity(ctx)?;
            report.iterations += 1;
        }
        Ok(report)
    }

    /// `solve.kernel`: each particle's deviation under the current velocities and the
    /// increment that would remove it.
    fn measure(&self, ctx: &mut StepContext<'_>, solve: &Solve) -> Result<(), RuntimeError> {
        let mut launch = KernelLaunch::new(solve.kernel, ctx.fluid)
            .buffer("grad_w_ij", ctx.pair_gradients()?)
            .real("rho0", ctx.rest_density)
            .real("dt", ctx.dt)
            .real("support_mass_density", ctx.support_mass_density)
            .neighbors(None, ctx.neighbors);
        if let Some(min_neighbors) = solve.min_neighbors {
            launch = launch.u32("min_neighbors", min_neighbors);
        }
        launch.run(&mut *ctx.backend)?;
        Ok(())
    }

    /// The buffers of a pressure and its increments.
    fn pressure_buffers(ctx: &StepContext<'_>, total: &str, step: &str) -> Result<(BufferId, BufferId), RuntimeError> {
        let buffer = |name: &str| {
            ctx.fluid.buffer(name).ok_or_else(|| RuntimeError::NoSuchField {
                set: ctx.fluid.name().into(),
                field: name.into(),
            })
        };
        Ok((buffer(total)?, buffer(step)?))
    }

    /// Start the pressure `total` and the increments `step` of a solve: from the last step's
    /// increments times `scale` (applied to the velocities), or from zero.
    fn start_from(
        &self,
        ctx: &mut StepContext<'_>,
        (total, step): (BufferId, BufferId),
        scale: f64,
        converged: bool,
    ) -> Result<(), RuntimeError> {
        if self.warm_start && converged && ctx.dt_previous > 0.0 {
            KernelLaunch::new(&warm_start_pressure, ctx.fluid)
                .buffer("p", total)
                .buffer("p_step", step)
                .real("scale", scale)
                .run(&mut *ctx.backend)?;
            self.update_velocity(ctx)?;
        } else {
            for id in [total, step] {
                ctx.backend.fill(id, adasph_runtime::ParamValue::Real(0.0))?;
            }
        }
        Ok(())
    }
}

/// One of DFSPH's two solves: its error-and-increment kernel, the kernel that accumulates
/// applied increments, and its stopping rule.
struct Solve {
    kernel: &'static KernelMeta,
    accumulate: &'static KernelMeta,
    tolerance_percent: f64,
    min_iterations: u32,
    /// The kernel's `min_neighbors` parameter, where it has one.
    min_neighbors: Option<u32>,
}

/// old / new, 0 when there was no old step.
fn ratio(old: f64, new: f64) -> f64 {
    if old > 0.0 && new > 0.0 { old / new } else { 0.0 }
}

impl PressureSolver for Dfsph {
    fn name(&self) -> &'static str {
        "dfsph"
    }
    fn kernels(&self) -> Vec<&'static KernelMeta> {
        vec![
            &dfsph_density_factor,
            &dfsph_density_pressure,
            &dfsph_divergence_pressure,
            &accumulate_pressure,
            &accumulate_divergence_pressure,
            &pressure_velocity_update,
            &warm_start_pressure,
            &deviation_sum,
        ]
    }

    /// beta = 1 (SPlisHSPlasH's choice): with beta = 2 the factor's (g_f + 2 g_b) . (g_f + g_b)
    /// can vanish for a particle whose wall over-compensates its fluid neighbours, and alpha
    /// explodes; with 1 it is a square.
    fn wall_pressure_factor(&self) -> f64 {
        1.0
    }

    /// Both solves apply pressures (Bender & Koschier 2017): the divergence part pv, with the
    /// previous dt, and the density part p; their sum holds the fluid up.
    fn pressure_fields(&self) -> &'static [&'static str] {
        &["p", "pv"]
    }

    fn state(&self) -> Vec<(String, f64)> {
        vec![
            ("dfsph_density_converged".into(), self.density_converged as u8 as f64),
            (
                "dfsph_divergence_converged".into(),
                self.divergence_converged as u8 as f64,
            ),
            ("dfsph_density_dt".into(), self.density_dt),
            ("dfsph_divergence_dt".into(), self.divergence_dt),
        ]
    }

    fn restore_state(&mut self, state: &[(String, f64)]) {
        for (name, value) in state {
            match name.as_str() {
                "dfsph_density_converged" => self.density_converged = *value != 0.0,
                "dfsph_divergence_converged" => self.divergence_converged = *value != 0.0,
                "dfsph_density_dt" => self.density_dt = *value,
                "dfsph_divergence_dt" => self.divergence_dt = *value,
                _ => {}
            }
        }
    }

    fn reads_pair_gradients(&self) -> bool {
        true
    }

    /// The factor alpha comes with the density (`dfsph_density_factor`).
    fn density_kernel(&self) -> Option<&'static KernelMeta> {
        Some(&dfsph_density_factor)
    }

    fn prepare(&mut self, ctx: &mut StepContext<'_>) -> Result<SolveReport, RuntimeError> {
        if ctx.dt_previous <= 0.0 {
            return Ok(SolveReport::default());
        }
        // The divergence solve runs with the previous step's dt on the velocities it produced
        // (Bender & Koschier 2017, Alg. 1, moved to the start of the next step).
        let dt = ctx.dt;
        ctx.dt = ctx.dt_previous;
        // As SPlisHSPlasH: half of the last divergence correction, as the same velocity change
        // (dp dt kept), since it is a velocity correction, not a physical pressure.
        let scale = 0.5 * ratio(self.divergence_dt, ctx.dt);
        let solve = Solve {
            kernel: &dfsph_divergence_pressure,
            accumulate: &accumulate_divergence_pressure,
            tolerance_percent: self.divergence_tolerance_percent,
            min_iterations: self.divergence_min_iterations,
            // SPlisHSPlasH's particle-deficiency limits: 20 neighbours in 3-D, 7 in 2-D.
            min_neighbors: Some(if ctx.backend.dim() == 2 { 7 } else { 20 }),
        };
        let buffers = Self::pressure_buffers(ctx, "pv", "pv_step")?;
        self.start_from(ctx, buffers, scale, self.divergence_converged)?;
        let report = self.iterate(ctx, &solve);
        self.divergence_dt = ctx.dt;
        ctx.dt = dt;
        let report = report?;
        self.divergence_converged = report.error_percent <= self.divergence_tolerance_percent;
        Ok(report)
    }

    fn pressure_step(&mut self, ctx: &mut StepContext<'_>) -> Result<SolveReport, RuntimeError> {
        KernelLaunch::new(&advance_velocity, ctx.fluid)
            .real("dt", ctx.dt)
            .run(&mut *ctx.backend)?;
        // As SPlisHSPlasH: the last correction as the same displacement (dp dt^2 kept). With
        // the pressure itself kept instead, a growing CFL step re-applies more than was needed
        // and the scheme gains energy at CFL factor 1.
        let scale = ratio(self.density_dt, ctx.dt).powi(2);
        let solve = Solve {
            kernel: &dfsph_density_pressure,
            accumulate: &accumulate_pressure,
            tolerance_percent: self.density_tolerance_percent,
            min_iterations: self.min_iterations,
            min_neighbors: None,
        };
        let buffers = Self::pressure_buffers(ctx, "p", "p_step")?;
        self.start_from(ctx, buffers, scale, self.density_converged)?;
        let report = self.iterate(ctx, &solve)?;
        self.density_dt = ctx.dt;
        self.density_converged = report.error_percent <= self.density_tolerance_percent;
        Ok(report)
    }
}
