//! The time loop: a scene's fluid, its boundary model, pressure solver and non-pressure
//! modules on one backend, advanced step by step with the per-step statistics.

pub mod fluid_search;
pub mod iisph_solver;
pub mod pressure_solver;

pub use iisph_solver::Iisph;
pub use pressure_solver::{Dfsph, PressureSolver, SolveReport, StepContext, Wcsph};

use crate::adaptivity::graded_sampling::{graded_sampling, open_to_air};
use crate::adaptivity::{AdaptStats, Adaptivity, AdaptivityError, SurfaceDistanceSizing};
use crate::boundary::{BoundaryModel, ParticleBoundary, SdfBoundary, WallOptions};
use crate::fluid::*;
use crate::neighbors::cell_structure::Scratch;
use crate::neighbors::{ConstraintStats, NeighborConstraint, NeighborError, NeighborSearch};
use adasph_runtime::output::Checkpoint;
use adasph_runtime::scene::{BoundaryMethod, InitialSampling, Scene, Shape, SolverKind, ViscosityKind, WallFriction};
use adasph_runtime::{
    Backend, BackendError, BackendSelector, BufferId, ElemType, FieldPlan, HostData, KernelLaunch, KernelMeta,
    MemoryReport, NeighborBuffers, ParticleSet, RuntimeError,
};
use fluid_search::FluidSearch;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulationError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Neighbors(#[from] NeighborError),
    #[error("step {step} (t = {time:.6} s): {reason}; the run stops here, the output written so far is intact")]
    Diverged { step: u64, time: f64, reason: String },
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("scene: {0}")]
    Unsupported(String),
    #[error(transparent)]
    Scene(#[from] adasph_runtime::scene::SceneError),
    #[error("adaptivity: {0}")]
    Adaptivity(#[from] AdaptivityError),
}

impl From<adasph_runtime::FieldError> for SimulationError {
    fn from(e: adasph_runtime::FieldError) -> Self {
        SimulationError::Runtime(RuntimeError::Field(e))
    }
}

impl From<BackendError> for SimulationError {
    fn from(e: BackendError) -> Self {
        SimulationError::Runtime(RuntimeError::Backend(e))
    }
}

/// One row of stats.csv.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    pub step: u64,
    pub time: f64,
    pub dt: f64,
    pub particles: usize,
    pub fluid_mass: f64,
    pub pressure_iterations: u32,
    pub divergence_iterations: u32,
    pub solver_density_error_percent: f64,
    pub density_error_percent: f64,
    pub density_error_max_percent: f64,
    pub kinetic_energy: f64,
    pub escaped: u32,
    pub max_speed: f64,
    /// What the step's adaptation did (zeros without adaptivity, whose min/max mass are the
    /// uniform particle mass).
    pub adapt: AdaptStats,
    /// Levels of the neighbour search's cell structure.
    pub levels: u32,
    /// Occupied cells sharing a hash bucket with another cell.
    pub hash_collisions: u32,
    /// What the constrained neighbour list did in the step's last search (zeros without one).
    pub constraint: ConstraintStats,
}

impl StepStats {
    /// The values in the order of `adasph_runtime::output::STEP_COLUMNS`.
    pub fn row(&self) -> Vec<f64> {
        vec![
            self.step as f64,
            self.time,
            self.dt,
            self.particles as f64,
            self.fluid_mass,
            self.pressure_iterations as f64,
            self.divergence_iterations as f64,
            self.solver_density_error_percent,
            self.density_error_percent,
            self.density_error_max_percent,
            self.kinetic_energy,
            self.escaped as f64,
            self.adapt.splits as f64,
            self.adapt.merges as f64,
            self.adapt.shares as f64,
            self.adapt.blending as f64,
            self.adapt.min_mass,
            self.adapt.max_mass,
            self.levels as f64,
            self.hash_collisions as f64,
            self.constraint.overflow_particles as f64,
            self.constraint.reduced_supports as f64,
            self.constraint.support_iterations as f64,
        ]
    }
}

/// The non-pressure modules a scene enables (each allocates and launches only its kernels).
fn viscosity_kernel(kind: ViscosityKind) -> Option<&'static KernelMeta> {
    match kind {
        ViscosityKind::None => None,
        ViscosityKind::Xsph => Some(&xsph_viscosity),
        ViscosityKind::Artificial => Some(&artificial_viscosity),
        ViscosityKind::Laplacian => Some(&laplacian_viscosity),
    }
}

/// The kernels every fluid runs.
const CORE_KERNELS: &[&KernelMeta] = &[
    &gravity,
    &advance_velocity,
    &advance_position,
    &max_speed,
    &min_support,
    &kinetic_energy,
    &compression_sum,
    &compression_max,
    &escaped_count,
];

/// The kernels every fluid runs, with its density kernel.
/// The core's kernels: the density pass, unless the solver brings its own (listed with the
/// solver's kernels), and `CORE_KERNELS`.
fn core_kernels(solver: &dyn PressureSolver, density: &'static KernelMeta) -> Vec<&'static KernelMeta> {
    let own = solver.density_kernel().is_some();
    (!own)
        .then_some(density)
        .into_iter()
        .chain(CORE_KERNELS.iter().copied())
        .collect()
}

/// The kernels of a scene with periodic axes.
const PERIODIC_KERNELS: &[&KernelMeta] = &[&wrap_positions];

/// `Simulation::relieve_level_seams`: two passes, after which the settling takes the
/// largest density to rho0 (1 + 2e-4) in the Martin & Moyce column; more passes take more
/// mass (docs/adaptivity.md, The start).
const SEAM_RELIEF_PASSES: u32 = 2;

/// The particle mass that makes a lattice of spacing `dx` have exactly the rest density:
/// m = rho0 / sum_k W(k dx, h) over the lattice offsets k. With rho0 dx^d instead, the
/// interior of a fresh block starts compressed by the kernel's lattice-sum error (4.6 % for
/// Wendland C4 with h = 2 dx in 2-D) and the solvers' first steps react to that.
pub fn lattice_mass(kind: adasph_runtime::SphKernelKind, dim: u32, dx: f64, h: f64, rho0: f64) -> f64 {
    use adasph_runtime::SVec;
    use adasph_runtime::sph_kernel::w_of;
    let reach = (h / dx).ceil() as i64 + 1;
    let mut sum = 0.0;
    for a in -reach..=reach {
        for b in -reach..=reach {
            if dim == 2 {
                sum += w_of::<f64, 2>(kind, SVec([a as f64 * dx, b as f64 * dx]), h);
            } else {
                for c in -reach..=reach {
                    sum += w_of::<f64, 3>(kind, SVec([a as f64 * dx, b as f64 * dx, c as f64 * dx]), h);
                }
            }
        }
    }
    rho0 / sum
}

/// Steps that settle a graded start or one against SDF walls (`Simulation::settle`). Since
/// the SDF walls count a corner's other walls, 20 left the adaptive Martin & Moyce start at
/// a/dx = 40 at 1.14 rho0 on its coarse/fine interface (first step: 11.6 %); 60 leave 0.19 %.
const SETTLE_STEPS: u32 = 60;

pub struct Simulation {
    scene: Scene,
    backend: Box<dyn Backend>,
    plan: FieldPlan,
    fluid: ParticleSet,
    search: FluidSearch,
    boundary: Box<dyn BoundaryModel>,
    solver: Box<dyn PressureSolver>,
    viscosity: Option<&'static KernelMeta>,
    /// The solver's own density pass (`PressureSolver::density_kernel`), else `fluid_density`,
    /// or `fluid_density_gradients` where a module reads grad W_ij per pair (`pair_gradients`
    /// holds them).
    density_kernel: &'static KernelMeta,
    pair_gradients: Option<Scratch>,
    adaptivity: Option<Adaptivity>,
    /// The split density error at the start of each online correction step of the last step.
    pattern_errors: Vec<f64>,
    /// The uniform particle mass, for the min/max mass columns without adaptivity.
    particle_mass: f64,
    /// m / h^d of a rest lattice, the same at every spacing (`own_pressure_weight`).
    support_mass_density: f64,
    time: f64,
    step: u64,
    dt_previous: f64,
    /// True while a graded start settles (`settle`): no gravity, no adaptation, and the
    /// velocities are cleared after every step.
    settling: bool,
    speed_limit: f64,
    /// 10 times the free-fall speed over the domain's height (WCSPH and artificial viscosity).
    speed_of_sound: f64,
}

impl Simulation {
    /// Build the scene on a backend: sample the fluid, the boundary, plan and allocate the
    /// fields of the enabled modules only.
    pub fn new(scene: Scene, selector: BackendSelector) -> Result<Self, SimulationError> {
        let backend = adasph_backends::create_backend(selector, scene.dimension)?;
        Self::with_backend(scene, backend)
    }

    pub fn with_backend(scene: Scene, mut backend: Box<dyn Backend>) -> Result<Self, SimulationError> {
        let dim = scene.dimension;
        backend.set_sph_kernel(scene.kernel);
        let b = backend.as_mut();
        let h = scene.support_radius();
        let rho0 = scene.rest_density;
        let meshes = scene.load_meshes()?;
        let sdf = scene.sdf_scene_with_meshes(&meshes)?;
        b.set_sdf(&sdf)?;
        let friction = scene.viscosity.walls == WallFriction::NoSlip;
        let shape_velocity = |k: usize| scene.boundary.velocities.get(k).copied().unwrap_or([0.0; 3]);
        // The search grid reaches beyond the domain (escaping particles keep exact
        // neighbours), except along a periodic axis, whose cells tile the period. The search
        // sets the fluid's `period` parameter on every update, before any pair kernel runs.
        // Particle walls build their cells over the same bounds.
        let margin = 4.0 * h;
        let lo = std::array::from_fn(|k| scene.domain.min[k] - if scene.periodic[k] { 0.0 } else { margin });
        let hi = std::array::from_fn(|k| scene.domain.max[k] + if scene.periodic[k] { 0.0 } else { margin });
        let wall_options = WallOptions {
            fluid_grid: Some((lo, hi)),
            periodic: scene.periodic,
            friction,
            // The SDF scene lists the analytic shapes in order, then the meshes' grids.
            primitive_velocities: scene
                .boundary
                .shapes
                .iter()
                .enumerate()
                .filter(|(_, s)| !matches!(s, Shape::Mesh { .. }))
                .map(|(k, _)| shape_velocity(k))
                .collect(),
            mesh_velocities: meshes.iter().map(|m| shape_velocity(m.index)).collect(),
        };
        let boundary: Box<dyn BoundaryModel> = match scene.boundary.method {
            BoundaryMethod::Particles => Box::new(ParticleBoundary::with_options(
                b,
                &sdf.primitives,
                &meshes.iter().map(|m| m.mesh.clone()).collect::<Vec<_>>(),
                dim,
                scene.domain.min,
                scene.domain.max,
                scene.particle_spacing,
                h,
                rho0,
                &wall_options,
            )?),
            BoundaryMethod::Sdf => Box::new(SdfBoundary::new(b, scene.kernel, dim, rho0)?),
        };
        let s = &scene.solver;
        let height = (scene.domain.max[1] - scene.domain.min[1]).abs();
        let g = scene.gravity.iter().map(|c| c * c).sum::<f64>().sqrt();
        let v_free_fall = (2.0 * g * height).sqrt();
        // The largest speed the scene starts with: without gravity it alone sets the flow's
        // speed scale.
        let v0 = scene
            .fluid
            .iter()
            .map(|b| b.velocity.iter().map(|c| c * c).sum::<f64>().sqrt())
            .fold(0.0f64, f64::max);
        // Monaghan's rule, c = 10 times the largest expected speed: density errors ~1 %.
        let speed_of_sound = if s.speed_of_sound > 0.0 {
            s.speed_of_sound
        } else {
            10.0 * v_free_fall.max(v0).max(1e-3)
        };
        let solver: Box<dyn PressureSolver> = match s.kind {
            SolverKind::Dfsph => Box::new(Dfsph::from_spec(s)),
            SolverKind::Wcsph => {
                let c = speed_of_sound;
                let stiffness = if s.stiffness > 0.0 {
                    s.stiffness
                } else {
                    rho0 * c * c / s.gamma
                };
                Box::new(Wcsph {
                    stiffness,
                    gamma: s.gamma,
                    speed_of_sound: c,
                    cfl: scene.time.cfl,
                })
            }
            SolverKind::Iisph => Box::new(Iisph::from_spec(s)),
        };
        let viscosity = viscosity_kernel(scene.viscosity.kind);
        let pair_gradients =
            (solver.reads_pair_gradients() || scene.viscosity.kind == ViscosityKind::Laplacian).then(Scratch::default);
        let density_kernel: &'static KernelMeta = match (solver.density_kernel(), &pair_gradients) {
            (Some(k), _) => k,
            (None, Some(_)) => &fluid_density_gradients,
            (None, None) => &fluid_density,
        };

        let mut plan = FieldPlan::new("fluid");
        for (name, ty) in [
            ("x", ElemType::Vec),
            ("v", ElemType::Vec),
            ("m", ElemType::Real),
            ("h", ElemType::Real),
        ] {
            plan.initialise(name, ty)?;
        }
        plan.add_module("core", &core_kernels(solver.as_ref(), density_kernel))?;
        plan.add_module(&format!("boundary ({})", boundary.name()), &boundary.fluid_kernels())?;
        plan.add_module(solver.name(), &solver.kernels())?;
        if let Some(k) = viscosity {
            plan.add_module("viscosity", &[k])?;
        }
        if scene.periodic.contains(&true) {
            plan.add_module("periodic", PERIODIC_KERNELS)?;
        }
        let mut graded = None;
        let adaptivity = match &scene.adaptivity {
            Some(spec) => {
                let sizing = SurfaceDistanceSizing::for_scene(&scene, spec);
                if spec.initial_sampling == InitialSampling::Graded {
                    graded = Some(graded_sampling(&scene, &sizing, &|p| open_to_air(&scene, &sdf, p)));
                }
                let finest_mass = sizing.finest_mass;
                let a = Adaptivity::new(
                    b,
                    spec,
                    Box::new(sizing),
                    scene.kernel,
                    scene.support_factor,
                    rho0,
                    finest_mass,
                    h,
                )?;
                plan.add_module("adaptivity", &a.kernels())?;
                for (name, _) in a.initial_fields() {
                    plan.initialise(name, ElemType::Real)?;
                }
                Some(a)
            }
            None => None,
        };
        plan.validate()?;

        // A graded start comes sampled; otherwise every block is one lattice, of the initial
        // spacing in an adaptive scene (refined near the surface by the adaptation).
        let initial_spacing = scene
            .adaptivity
            .as_ref()
            .and_then(|a| a.initial_spacing)
            .unwrap_or(scene.particle_spacing);
        let initial_support = scene.support_factor * initial_spacing;
        let mass = lattice_mass(scene.kernel, dim, initial_spacing, initial_support, rho0);
        let graded_start = graded.is_some();
        let (x, v, m, support) = match graded {
            Some(g) => (g.positions, g.velocities, g.masses, g.supports),
            None => {
                let sampled = Scene {
                    particle_spacing: initial_spacing,
                    ..scene.clone()
                };
                let x = sampled.fluid_positions();
                let n = x.len() / dim as usize;
                (x, sampled.fluid_velocities(), vec![mass; n], vec![initial_support; n])
            }
        };
        let n = m.len();
        let fluid = match adaptivity {
            Some(_) => ParticleSet::allocate_with_capacity(b, &plan, n, 2 * n)?,
            None => ParticleSet::allocate(b, &plan, n)?,
        };
        fluid.upload(b, "x", &HostData::Vec(x))?;
        fluid.upload(b, "v", &HostData::Vec(v))?;
        fluid.upload(b, "m", &HostData::Real(m))?;
        fluid.upload(b, "h", &HostData::Real(support))?;
        if let Some(a) = &adaptivity {
            for (name, value) in a.initial_fields() {
                fluid.fill(b, name, adasph_runtime::ParamValue::Real(value))?;
            }
        }
        // A graded start, and any start against SDF walls, is relaxed at rest first: the SDF
        // wall integral lambda(d) is the continuous one while the fluid's own sum is a lattice
        // sum, so a block tiling a box from its walls starts 2 to 6 % compressed along them.
        let sdf_walls = scene.boundary.method == adasph_runtime::scene::BoundaryMethod::Sdf;
        let settle = (graded_start || sdf_walls) && scene.fluid.iter().all(|b| b.velocity == [0.0; 3]);
        let support_mass_density =
            lattice_mass(scene.kernel, dim, scene.particle_spacing, h, rho0) / h.powi(dim as i32);
        let mut sim = Simulation {
            search: FluidSearch::new(
                dim,
                (lo, hi),
                scene.periodic,
                scene.adaptivity.is_some(),
                scene.constrained_neighbors.map(|c| {
                    NeighborConstraint::from_support_factor(
                        dim,
                        scene.support_factor,
                        c.width_factor,
                        c.overflow_fraction,
                    )
                }),
            ),
            speed_limit: 50.0 * (v_free_fall + v0) + 10.0,
            speed_of_sound,
            scene,
            backend,
            plan,
            fluid,
            boundary,
            solver,
            viscosity,
            density_kernel,
            pair_gradients,
            adaptivity,
            pattern_errors: Vec::new(),
            particle_mass: mass,
            support_mass_density,
            time: 0.0,
            step: 0,
            dt_previous: 0.0,
            settling: false,
        };
        if graded_start {
            sim.relieve_level_seams()?;
        }
        if settle {
            sim.settle(SETTLE_STEPS)?;
        }
        Ok(sim)
    }

    /// Relaxes a graded start at rest: where particle sizes change, the summed density of the
    /// sampled lattices errs by up to about 3 %, which the first pressure solve would turn into
    /// velocities of e h / dt (3.5 m/s in the Martin & Moyce column at a/dx = 60). `steps`
    /// steps without gravity and adaptation, each followed by clearing the velocities, move
    /// the particles instead; time and step count then start from zero.
    fn settle(&mut self, steps: u32) -> Result<(), SimulationError> {
        self.settling = true;
        for _ in 0..steps {
            self.step()?;
        }
        self.settling = false;
        self.time = 0.0;
        self.step = 0;
        self.dt_previous = 0.0;
        Ok(())
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    pub fn steps(&self) -> u64 {
        self.step
    }
    pub fn particles(&self) -> usize {
        self.fluid.len()
    }
    pub fn boundary_particles(&self) -> usize {
        self.boundary.particles()
    }
    pub fn backend(&self) -> &dyn Backend {
        self.backend.as_ref()
    }
    pub fn plan(&self) -> &FieldPlan {
        &self.plan
    }
    /// Every kernel of the enabled modules, each once: at most one pipeline each.
    pub fn enabled_kernels(&self) -> Vec<&'static KernelMeta> {
        let mut all: Vec<&'static KernelMeta> = Vec::new();
        let setup = self.boundary.setup_kernels();
        for k in self.modules().into_iter().flat_map(|(_, k)| k).chain(setup) {
            if !all.iter().any(|q| std::ptr::eq(*q, k)) {
                all.push(k);
            }
        }
        all
    }

    /// The enabled modules and their kernels (the neighbour search's included).
    pub fn modules(&self) -> Vec<(String, Vec<&'static KernelMeta>)> {
        let mut m = vec![
            (
                "neighbours".to_string(),
                match self.search {
                    FluidSearch::Single(_) => NeighborSearch::KERNELS.to_vec(),
                    FluidSearch::MultiLevel(_) => crate::neighbors::MultiLevelSearch::KERNELS.to_vec(),
                },
            ),
            (
                "core".to_string(),
                core_kernels(self.solver.as_ref(), self.density_kernel),
            ),
            (
                format!("boundary ({})", self.boundary.name()),
                self.boundary.fluid_kernels(),
            ),
            (self.solver.name().to_string(), self.solver.kernels()),
        ];
        if let Some(k) = self.viscosity {
            m.push(("viscosity".to_string(), vec![k]));
        }
        if self.scene.periodic.contains(&true) {
            m.push(("periodic".to_string(), PERIODIC_KERNELS.to_vec()));
        }
        if self.scene.constrained_neighbors.is_some() {
            m.push((
                "constrained neighbours".to_string(),
                crate::neighbors::constrained::CONSTRAINT_KERNELS.to_vec(),
            ));
        }
        if let Some(a) = &self.adaptivity {
            m.push(("adaptivity".to_string(), a.kernels()));
        }
        m
    }
    pub fn memory_report(&self) -> MemoryReport {
        let scalar = if self.backend.selector() == BackendSelector::CpuF64 {
            8
        } else {
            4
        };
        self.plan.memory_report(self.fluid.len(), scalar, self.scene.dimension)
    }
    /// A fluid field, downloaded (in the current, cell-sorted order).
    pub fn download(&mut self, field: &str) -> Result<HostData, SimulationError> {
        Ok(self.fluid.download(self.backend.as_mut(), field)?)
    }

    /// Replace a fluid field (in the current order, as [`Self::download`] gives it): for
    /// tests and stress runs that start from a state no scene describes.
    pub fn upload(&mut self, field: &str, data: &HostData) -> Result<(), SimulationError> {
        Ok(self.fluid.upload(self.backend.as_mut(), field, data)?)
    }

    fn reduce_real(&mut self, kernel: &'static KernelMeta, rho0: Option<f64>) -> Result<f64, SimulationError> {
        let mut l = KernelLaunch::new(kernel, &self.fluid);
        if let Some(r) = rho0 {
            l = l.real("rho0", r);
        }
        Ok(l.run(self.backend.as_mut())?.as_real().unwrap_or(f64::NAN))
    }

    /// The neighbour search, the wall terms and the summed density `rho` at the current
    /// positions (with the pair gradients where the step keeps them).
    fn sum_density(&mut self) -> Result<(NeighborBuffers, Option<BufferId>), SimulationError> {
        if self.scene.constrained_neighbors.is_some() && self.adaptivity.is_none() {
            // The constraint's reductions last one search: every search starts from the
            // scene's support (adaptive supports are restored from the masses by the
            // adaptation's `relax_support`).
            let h = self.fluid.buffer("h").expect("every fluid has supports");
            self.backend
                .fill(h, adasph_runtime::ParamValue::Real(self.scene.support_radius()))?;
        }
        let nb = self.search.update(self.backend.as_mut(), &mut self.fluid)?;
        self.boundary
            .update(self.backend.as_mut(), &self.fluid, self.search.single_level_cells())?;
        let grad_w_ij = match &mut self.pair_gradients {
            Some(scratch) => {
                let pairs = self.backend.buffer_len(nb.list)?;
                Some(scratch.ensure(self.backend.as_mut(), ElemType::Vec, pairs)?)
            }
            None => None,
        };
        let mut density = KernelLaunch::new(self.density_kernel, &self.fluid).neighbors(None, nb);
        if let Some(g) = grad_w_ij {
            density = density.buffer("grad_w_ij", g);
        }
        if self.solver.density_kernel().is_some() {
            density = density.real("beta", self.solver.wall_pressure_factor());
        }
        density.run(self.backend.as_mut())?;
        Ok((nb, grad_w_ij))
    }

    /// Takes the excess mass out of a graded start's over-dense particles: m_i *= min(1,
    /// rho0 / rho_i), in `SEAM_RELIEF_PASSES` passes. Where its levels' lattices meet, and in
    /// the first layer against SDF walls, the start sums over rho0 (up to 10.3 % in the Martin
    /// & Moyce column at a/dx = 60; 3.1 % and 1.1 % after one and two passes, which take 0.62
    /// and 0.74 % of the mass; the settling does the rest). Particles at or under rho0, the
    /// free surface among them, keep their mass. Without it the start settles by pushing its
    /// free faces out (the column's front stood at Z = 1.021, 2.5 finest spacings ahead of
    /// the sampled block; 1.0003 with it), and DFSPH, which corrects only compression, never
    /// draws them back.
    fn relieve_level_seams(&mut self) -> Result<(), SimulationError> {
        let rho0 = self.scene.rest_density;
        for _ in 0..SEAM_RELIEF_PASSES {
            self.sum_density()?;
            let (HostData::Real(rho), HostData::Real(mut m)) = (
                self.fluid.download(self.backend.as_mut(), "rho")?,
                self.fluid.download(self.backend.as_mut(), "m")?,
            ) else {
                unreachable!("rho and m are Real fields");
            };
            for (m, rho) in m.iter_mut().zip(&rho) {
                *m *= (rho0 / rho).min(1.0);
            }
            self.fluid.upload(self.backend.as_mut(), "m", &HostData::Real(m))?;
        }
        Ok(())
    }

    /// The online pattern correction after a pass that split (adaptivity/pattern_correction.rs):
    /// each step sums the density at the children's current positions, with the search and
    /// the wall terms, and moves them down the gradient of the split's density error. The
    /// error each step started from is kept (`pattern_correction_errors`). After it `rho`
    /// holds the unblended sum of the last correction step (the next step sums it anew).
    fn correct_split_patterns(&mut self) -> Result<(), SimulationError> {
        let steps = self.correction_steps();
        for _ in 0..steps {
            self.pattern_correction_step()?;
        }
        if steps > 0 {
            // The moved children, like advanced particles.
            self.wrap_and_keep_out()?;
        }
        Ok(())
    }

    /// Steps of the online pattern correction after a pass that splits (0 without it).
    fn correction_steps(&self) -> u32 {
        self.adaptivity.as_ref().map_or(0, Adaptivity::correction_steps)
    }

    /// Moved particles back into a periodic box and out of the walls.
    fn wrap_and_keep_out(&mut self) -> Result<(), SimulationError> {
        let b = self.backend.as_mut();
        if self.scene.periodic.contains(&true) {
            let d = &self.scene.domain;
            KernelLaunch::new(&wrap_positions, &self.fluid)
                .vec("domain_center", std::array::from_fn(|k| 0.5 * (d.min[k] + d.max[k])))
                .run(b)?;
        }
        self.boundary.after_advance(b, &self.fluid)?;
        Ok(())
    }

    /// One step of the online pattern correction: the search, the wall terms and the density
    /// at the current positions, the split density error (kept), and the children's move
    /// (field `pattern_shift`). The step runs `adaptivity.pattern_correction` of them after a
    /// pass that splits; a test can run one more. A no-op without the correction.
    pub fn pattern_correction_step(&mut self) -> Result<(), SimulationError> {
        if self.correction_steps() == 0 {
            return Ok(());
        }
        let (nb, _) = self.sum_density()?;
        if let Some(a) = &self.adaptivity {
            if let Some(e) = a.pattern_error(self.backend.as_mut(), &self.fluid)? {
                self.pattern_errors.push(e);
            }
            a.correct_pattern(self.backend.as_mut(), &self.fluid, nb)?;
        }
        Ok(())
    }

    /// sum_k (rho_k - rho_pre,k)^2 (kg^2/m^6) over the fresh blending particles of the last
    /// step's split, at the current positions (a fresh search and density summation, which
    /// reorders the set and leaves `rho` the unblended sum): the error the online pattern
    /// correction lowers. Meaningful after a step that split, before the next; `None` without
    /// the correction.
    pub fn split_density_error(&mut self) -> Result<Option<f64>, SimulationError> {
        if self.correction_steps() == 0 {
            return Ok(None);
        }
        self.sum_density()?;
        let a = self.adaptivity.as_ref().expect("checked above");
        Ok(a.pattern_error(self.backend.as_mut(), &self.fluid)?)
    }

    /// The split density error at the start of each correction step of the last step (empty
    /// if it did not split or the correction is off).
    pub fn pattern_correction_errors(&self) -> &[f64] {
        &self.pattern_errors
    }

    /// Advance one time step.
    pub fn step(&mut self) -> Result<StepStats, SimulationError> {
        let rho0 = self.scene.rest_density;
        let n = self.fluid.len();
        let (nb, grad_w_ij) = self.sum_density()?;
        if let Some(a) = &self.adaptivity {
            a.blend_density(self.backend.as_mut(), &self.fluid)?;
        }
        let count = n.max(1) as f64;
        let density_error_percent = 100.0 * self.reduce_real(&compression_sum, Some(rho0))? / count;
        let density_error_max_percent = 100.0 * self.reduce_real(&compression_max, Some(rho0))?.max(0.0);

        let mut ctx = StepContext {
            backend: self.backend.as_mut(),
            fluid: &self.fluid,
            neighbors: nb,
            rest_density: rho0,
            beta: self.solver.wall_pressure_factor(),
            dt: self.dt_previous,
            dt_previous: self.dt_previous,
            density_error_percent,
            support_mass_density: self.support_mass_density,
            grad_w_ij,
        };
        let divergence = self.solver.prepare(&mut ctx)?;

        // Non-pressure accelerations: gravity, then the enabled viscosity.
        let b = self.backend.as_mut();
        KernelLaunch::new(&gravity, &self.fluid)
            .vec(
                "g",
                self.scene.gravity.map(|c| {
                    if self.settling {
                        0.0
                    } else {
                        c * self.scene.time.gravity_fraction(self.time)
                    }
                }),
            )
            .run(b)?;
        let v_max = KernelLaunch::new(&max_speed, &self.fluid)
            .run(b)?
            .as_real()
            .unwrap_or(f64::NAN);
        if !v_max.is_finite() || v_max > self.speed_limit {
            return Err(SimulationError::Diverged {
                step: self.step + 1,
                time: self.time,
                reason: format!("the largest speed is {v_max} m/s (limit {:.1} m/s)", self.speed_limit),
            });
        }
        let h_min = KernelLaunch::new(&min_support, &self.fluid)
            .run(b)?
            .as_real()
            .unwrap_or(f64::NAN);
        let t = &self.scene.time;
        // The CFL spacing is at least the finest one: adaptivity makes particles lighter than
        // the finest only in passing (a draining particle, the light child of an uneven
        // split pattern), and they move with finest neighbours. Their supports, down to
        // 0.71 h_f, cost the Martin & Moyce column at a/dx = 40 34 % more steps (5,455
        // instead of 4,062). Uniform scenes keep h_min, bit for bit.
        let cfl_support = if self.adaptivity.is_some() {
            h_min.max(self.scene.support_radius())
        } else if self.scene.constrained_neighbors.is_some() {
            // Supports a constrained list reduced do not shrink the spacing: the largest is
            // the scene's, as the backend holds it (the same step as without the constraint).
            KernelLaunch::new(&crate::neighbors::grid::max_support, &self.fluid)
                .run(b)?
                .as_real()
                .unwrap_or(f64::NAN)
        } else {
            h_min
        };
        let spacing = cfl_support / self.scene.support_factor;
        // CFL condition as SPlisHSPlasH states it: dt = cfl 0.4 (2 r) / v_max.
        let mut dt = t.cfl * 0.4 * spacing / v_max.max(1e-9);
        dt = dt.min(self.solver.max_dt(h_min));
        if self.scene.viscosity.kind == ViscosityKind::Laplacian && self.scene.viscosity.coefficient > 0.0 {
            // Explicit viscosity: dt <= 0.125 l^2 / nu (Morris et al. 1997, eq. 28), with
            // Morris's smoothing length l = h / 2 (the cubic spline's support is 2 l).
            dt = dt.min(0.125 * (0.5 * h_min).powi(2) / self.scene.viscosity.coefficient);
        }
        dt = dt.clamp(t.dt_min, t.dt_max);
        if self.step == 0 {
            dt = dt.min(t.first_dt());
        }
        if let Some(k) = self.viscosity {
            let mut l = KernelLaunch::new(k, &self.fluid).neighbors(None, nb);
            l = match self.scene.viscosity.kind {
                ViscosityKind::Xsph => l.real("coefficient", self.scene.viscosity.coefficient).real("dt", dt),
                ViscosityKind::Artificial => l
                    .real("alpha", self.scene.viscosity.coefficient)
                    .real("speed_of_sound", self.speed_of_sound),
                ViscosityKind::Laplacian => l
                    .real("nu", self.scene.viscosity.coefficient)
                    .buffer("grad_w_ij", grad_w_ij.expect("kept for the Laplacian viscosity")),
                ViscosityKind::None => l,
            };
            l.run(b)?;
        }
        if let Some(a) = &self.adaptivity {
            a.add_blend_viscosity(b, &self.fluid, nb, dt)?;
        }
        if self.scene.viscosity.walls == WallFriction::NoSlip {
            self.boundary.add_friction(
                b,
                &self.fluid,
                self.search.cells(),
                self.scene.viscosity.coefficient,
                rho0,
            )?;
        }

        let mut ctx = StepContext {
            backend: self.backend.as_mut(),
            fluid: &self.fluid,
            neighbors: nb,
            rest_density: rho0,
            beta: self.solver.wall_pressure_factor(),
            dt,
            dt_previous: self.dt_previous,
            density_error_percent,
            support_mass_density: self.support_mass_density,
            grad_w_ij,
        };
        let pressure = self.solver.pressure_step(&mut ctx)?;
        let b = self.backend.as_mut();
        if let Some(a) = &self.adaptivity {
            a.carry_draining(b, &self.fluid, nb, self.support_mass_density)?;
        }
        KernelLaunch::new(&advance_position, &self.fluid)
            .real("dt", dt)
            .run(b)?;
        self.wrap_and_keep_out()?;
        let b = self.backend.as_mut();
        if self.settling {
            self.fluid.fill(b, "v", adasph_runtime::ParamValue::Vec([0.0; 3]))?;
        }
        let adapt = match &mut self.adaptivity {
            Some(a) if !self.settling => {
                // The wall terms at the advanced positions, for a split's blend, which starts
                // from the density summed there (adaptivity/blending.rs `start_split_blend`);
                // the pass asks for them only when it splits. (Not in the search's order any
                // more: adaptivity runs the multi-level search.)
                let boundary = &mut self.boundary;
                a.adapt(b, &mut self.fluid, nb, &mut |b, fluid| boundary.update(b, fluid, None))?
            }
            _ => AdaptStats {
                min_mass: self.particle_mass,
                max_mass: self.particle_mass,
                ..AdaptStats::default()
            },
        };

        self.pattern_errors.clear();
        if adapt.splits > 0 {
            self.correct_split_patterns()?;
        }

        self.time += dt;
        self.step += 1;
        self.dt_previous = dt;
        let kinetic = self.reduce_real(&kinetic_energy, None)?;
        let b = self.backend.as_mut();
        let escaped = KernelLaunch::new(&escaped_count, &self.fluid)
            .vec("domain_min", self.scene.domain.min)
            .vec("domain_max", self.scene.domain.max)
            .run(b)?
            .as_u32()
            .unwrap_or(u32::MAX);
        if !kinetic.is_finite() {
            return Err(SimulationError::Diverged {
                step: self.step,
                time: self.time,
                reason: "the kinetic energy is not finite".into(),
            });
        }
        let fluid_mass = self.fluid_mass()?;
        let (levels, hash_collisions) = self.search.levels_and_collisions(self.backend.as_mut(), &self.fluid)?;
        Ok(StepStats {
            step: self.step,
            time: self.time,
            dt,
            particles: self.fluid.len(),
            fluid_mass,
            pressure_iterations: pressure.iterations,
            divergence_iterations: divergence.iterations,
            solver_density_error_percent: pressure.error_percent,
            density_error_percent,
            density_error_max_percent,
            kinetic_energy: kinetic,
            escaped,
            max_speed: v_max,
            adapt,
            levels,
            hash_collisions,
            constraint: self.search.constraint_stats(),
        })
    }

    /// The physical pressure of every fluid particle (the sum of the solver's pressure fields),
    /// in the current order; zeros if the solver keeps none.
    pub fn pressure(&mut self) -> Result<Vec<f64>, SimulationError> {
        let mut total = vec![0.0; self.fluid.len()];
        for name in self.solver.pressure_fields() {
            if self.fluid.buffer(name).is_some() {
                let part = self.download(name)?;
                total
                    .iter_mut()
                    .zip(part.as_real().unwrap_or_default())
                    .for_each(|(t, p)| *t += p);
            }
        }
        Ok(total)
    }

    /// The total fluid mass, summed on the host in f64 in sorted order: independent of the
    /// particle order, so it is exactly constant while no particle's mass changes.
    pub fn fluid_mass(&mut self) -> Result<f64, SimulationError> {
        let mut m = self.download("m")?.as_real().unwrap_or_default().to_vec();
        m.sort_by(f64::total_cmp);
        Ok(m.iter().sum())
    }

    /// Everything needed to continue bit for bit: time, step, the last dt and every field.
    pub fn checkpoint(&mut self) -> Result<Checkpoint, SimulationError> {
        let mut fields = Vec::new();
        let names: Vec<String> = self.fluid.field_names().map(str::to_string).collect();
        for f in names {
            let data = self.download(&f)?;
            fields.push((f, data));
        }
        Ok(Checkpoint {
            step: self.step,
            time: self.time,
            dt: self.dt_previous,
            scalars: self.solver.state(),
            sets: vec![("fluid".to_string(), self.fluid.len(), fields)],
        })
    }

    /// Continue from a checkpoint of the same scene.
    pub fn restore(&mut self, c: &Checkpoint) -> Result<(), SimulationError> {
        let (len, fields) = c
            .set("fluid")
            .ok_or_else(|| SimulationError::Checkpoint("no fluid set".into()))?;
        if len != self.fluid.len() && self.adaptivity.is_some() {
            self.fluid.reserve(self.backend.as_mut(), len)?;
            self.fluid.set_len(len)?;
        } else if len != self.fluid.len() {
            return Err(SimulationError::Checkpoint(format!(
                "the checkpoint has {len} fluid particles, the scene {}",
                self.fluid.len()
            )));
        }
        for (name, data) in fields {
            if self.fluid.buffer(name).is_none() {
                return Err(SimulationError::Checkpoint(format!(
                    "field `{name}` is not used by this scene's modules"
                )));
            }
            self.fluid.upload(self.backend.as_mut(), name, data)?;
        }
        self.solver.restore_state(&c.scalars);
        if let Some(a) = &mut self.adaptivity {
            a.fields_replaced();
        }
        self.step = c.step;
        self.time = c.time;
        self.dt_previous = c.dt;
        Ok(())
    }
}
