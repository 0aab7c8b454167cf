//! Spatial adaptivity (Winchenbach, Hochstetter & Kolb 2017; Winchenbach & Kolb 2021): every
//! adaptation pass computes the sizing function, classifies the particles, merges, shares and
//! splits them, and compacts the set, all as DSL kernels plus the backend's scan and gather,
//! so the particle count changes on the device without a host round trip per particle.

pub mod blending;
pub mod classify;
pub mod commit;
pub mod draining;
pub mod graded_sampling;
pub mod merge;
pub mod pattern_correction;
pub mod redistribute;
pub mod sizing;
pub mod split;
pub mod surface_distance;

pub use sizing::{SizingContext, SizingFunction, SurfaceDistanceSizing};

use crate::neighbors::cell_structure::Scratch;
use crate::split_patterns::{PatternError, PatternKind, pattern_table};
use adasph_runtime::scene::{AdaptivitySpec, SplitPatternChoice};
use adasph_runtime::{
    Backend, BufferId, ElemType, HostData, KernelLaunch, KernelMeta, NeighborBuffers, ParticleSet, RuntimeError,
    SphKernelKind,
};
use blending::{apply_blend_density, blend_decay, blend_viscosity, blending_count, start_split_blend};
use classify::{MERGE_BELOW, SHARE_ABOVE, SPLIT_ABOVE, class_count, classify_particles};
use commit::{SUPPORT_MASS_FLOOR, adapt_commit_mass, max_mass, min_mass, relax_support};
use draining::{drain_apply, drain_velocity_change, drain_weight_sum, light_count};
use merge::merge_select;
use pattern_correction::{apply_pattern_shift, pattern_correction_step, record_hidden_jump, split_density_error_sum};
use redistribute::{
    gave_count, merge_acceptance, merge_confirm, redistribute_apply, redistribution_weights, share_acceptance,
};
use split::{children_per_pass, place_children, split_count, successor_count, successor_sources};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdaptivityError {
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Pattern(#[from] PatternError),
}

impl From<adasph_runtime::BackendError> for AdaptivityError {
    fn from(e: adasph_runtime::BackendError) -> Self {
        AdaptivityError::Runtime(RuntimeError::Backend(e))
    }
}

/// What one adaptation pass did (the stats.csv columns).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AdaptStats {
    /// Particles split.
    pub splits: u32,
    /// Merges (each removes one particle).
    pub merges: u32,
    /// Particles that shared their excess mass with their neighbours.
    pub shares: u32,
    /// Merging particles that gave part of their mass (they are removed by a later pass).
    pub drains: u32,
    /// Particles whose density is being blended.
    pub blending: u32,
    pub min_mass: f64,
    pub max_mass: f64,
}

/// The fixed kernels of the module (the sizing function adds its own).
pub const KERNELS: &[&KernelMeta] = &[
    &classify_particles,
    &class_count,
    &merge_select,
    &redistribution_weights,
    &merge_acceptance,
    &merge_confirm,
    &share_acceptance,
    &redistribute_apply,
    &gave_count,
    &adapt_commit_mass,
    &relax_support,
    &successor_count,
    &successor_sources,
    &place_children,
    &split_count,
    &apply_blend_density,
    &start_split_blend,
    &blend_viscosity,
    &blend_decay,
    &blending_count,
    &drain_weight_sum,
    &drain_velocity_change,
    &drain_apply,
    &light_count,
    &min_mass,
    &max_mass,
];

/// The kernels of the online pattern correction, enabled by `pattern_correction` > 0.
pub const CORRECTION_KERNELS: &[&KernelMeta] = &[
    &record_hidden_jump,
    &pattern_correction_step,
    &apply_pattern_shift,
    &split_density_error_sum,
];

/// The adaptivity module of one fluid set.
pub struct Adaptivity {
    sizing: Box<dyn SizingFunction>,
    rest_density: f64,
    support_ref: f64,
    mass_ref: f64,
    blend_rate: f64,
    transfer_rate: f64,
    blend_viscosity: f64,
    every: u32,
    /// Steps of the online pattern correction after a pass that split (0: none).
    correction_steps: u32,
    /// Supports from a wall within which a particle to be split shares instead.
    split_wall_clearance: f64,
    passes: u64,
    initialised: bool,
    /// Particles blending after the last pass; `None` before the first (a resumed run may
    /// start with blends under way).
    blending: Option<u32>,
    pattern_offsets: BufferId,
    pattern_fractions: BufferId,
    first_successor: Scratch,
    source: Scratch,
    child: Scratch,
}

impl Adaptivity {
    /// The module for a scene's `adaptivity` settings: `finest_mass` and `finest_support`
    /// are the mass and support of a particle at the finest spacing, which every particle's
    /// support follows (h = h_f (m / m_f)^(1/d)).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        backend: &mut dyn Backend,
        spec: &AdaptivitySpec,
        sizing: Box<dyn SizingFunction>,
        kernel: SphKernelKind,
        support_factor: f64,
        rest_density: f64,
        finest_mass: f64,
        finest_support: f64,
    ) -> Result<Self, AdaptivityError> {
        let dim = backend.dim();
        let kind = match spec.split_pattern {
            SplitPatternChoice::Regular => PatternKind::Regular,
            SplitPatternChoice::Optimised => PatternKind::Optimised,
        };
        let table = pattern_table(kind, dim, kernel, support_factor)?;
        let children = table.mass_fractions.len();
        let pattern_offsets = backend.alloc(ElemType::Vec, children)?;
        backend.upload(pattern_offsets, &HostData::Vec(table.offsets))?;
        let pattern_fractions = backend.alloc(ElemType::Real, children)?;
        backend.upload(pattern_fractions, &HostData::Real(table.mass_fractions))?;
        Ok(Adaptivity {
            sizing,
            rest_density,
            support_ref: finest_support,
            mass_ref: finest_mass,
            blend_rate: 1.0 / spec.blend_steps.max(1) as f64,
            transfer_rate: 1.0 / spec.transfer_steps.max(1) as f64,
            blend_viscosity: spec.blend_viscosity,
            every: spec.every.max(1),
            correction_steps: spec.pattern_correction,
            split_wall_clearance: spec.split_wall_clearance,
            passes: 0,
            initialised: false,
            blending: None,
            pattern_offsets,
            pattern_fractions,
            first_successor: Scratch::default(),
            source: Scratch::default(),
            child: Scratch::default(),
        })
    }

    /// After the fields were replaced (a restored checkpoint): what the last pass counted
    /// no longer holds.
    pub fn fields_replaced(&mut self) {
        self.blending = None;
    }

    /// Every kernel the module launches, the sizing function's included.
    pub fn kernels(&self) -> Vec<&'static KernelMeta> {
        let mut k = KERNELS.to_vec();
        if self.correction_steps > 0 {
            k.extend_from_slice(CORRECTION_KERNELS);
        }
        k.extend(self.sizing.kernels());
        k
    }

    /// Steps of the online pattern correction the host runs after a pass that split, each
    /// on a fresh density summation (`correct_pattern`).
    pub fn correction_steps(&self) -> u32 {
        self.correction_steps
    }

    /// One step of the online pattern correction (pattern_correction.rs): `neighbors`, the
    /// wall terms and `rho` are those of the children's current positions.
    pub fn correct_pattern(
        &self,
        backend: &mut dyn Backend,
        fluid: &ParticleSet,
        neighbors: NeighborBuffers,
    ) -> Result<(), RuntimeError> {
        KernelLaunch::new(&pattern_correction_step, fluid)
            .neighbors(None, neighbors)
            .real("damping", pattern_correction::DAMPING)
            .real("max_shift", pattern_correction::MAX_SHIFT)
            .run(backend)?;
        KernelLaunch::new(&apply_pattern_shift, fluid).run(backend)?;
        Ok(())
    }

    /// sum_k (rho_k - rho_pre,k)^2 over the last split's fresh blending particles, from the
    /// current `rho` (before the next step's blend); `None` without the correction's fields.
    pub fn pattern_error(&self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<Option<f64>, RuntimeError> {
        if self.correction_steps == 0 {
            return Ok(None);
        }
        Ok(KernelLaunch::new(&split_density_error_sum, fluid)
            .run(backend)?
            .as_real())
    }

    /// Fields the host initialises, with their initial value.
    pub fn initial_fields(&self) -> Vec<(&'static str, f64)> {
        self.sizing.initial_fields()
    }

    /// The blended density, after the density summation.
    pub fn blend_density(&self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<(), RuntimeError> {
        KernelLaunch::new(&apply_blend_density, fluid).run(backend)?;
        Ok(())
    }

    /// The blending particles' viscosity, with the other non-pressure accelerations (none
    /// while nothing blends).
    pub fn add_blend_viscosity(
        &self,
        backend: &mut dyn Backend,
        fluid: &ParticleSet,
        neighbors: NeighborBuffers,
        dt: f64,
    ) -> Result<(), RuntimeError> {
        if self.blend_viscosity > 0.0 && self.blending != Some(0) {
            KernelLaunch::new(&blend_viscosity, fluid)
                .neighbors(None, neighbors)
                .real("coefficient", self.blend_viscosity)
                .real("dt", dt)
                .run(backend)?;
        }
        Ok(())
    }

    /// After the pressure solve: draining particles are carried by their neighbours
    /// (draining.rs, a pair exchange); `support_mass_density` is the pressure solvers' (`own_pressure_weight`).
    /// Skipped when no particle is light enough to be carried.
    pub fn carry_draining(
        &self,
        backend: &mut dyn Backend,
        fluid: &ParticleSet,
        neighbors: NeighborBuffers,
        support_mass_density: f64,
    ) -> Result<(), RuntimeError> {
        let light = KernelLaunch::new(&light_count, fluid)
            .real("support_mass_density", support_mass_density)
            .run(backend)?
            .as_u32()
            .unwrap_or(u32::MAX);
        if light == 0 {
            return Ok(());
        }
        KernelLaunch::new(&drain_weight_sum, fluid)
            .neighbors(None, neighbors)
            .run(backend)?;
        KernelLaunch::new(&drain_velocity_change, fluid)
            .neighbors(None, neighbors)
            .real("support_mass_density", support_mass_density)
            .run(backend)?;
        KernelLaunch::new(&drain_apply, fluid).run(backend)?;
        Ok(())
    }

    /// One adaptation pass at the end of a step: `neighbors` are the step's lists (the set
    /// has not been reordered since). The set's particle count changes. `refresh_walls`
    /// recomputes the wall terms at the advanced positions; the pass calls it only when it
    /// splits, since only a split's blend reads them (blending.rs `start_split_blend`).
    pub fn adapt(
        &mut self,
        backend: &mut dyn Backend,
        fluid: &mut ParticleSet,
        neighbors: NeighborBuffers,
        refresh_walls: &mut dyn FnMut(&mut dyn Backend, &ParticleSet) -> Result<(), RuntimeError>,
    ) -> Result<AdaptStats, AdaptivityError> {
        KernelLaunch::new(&blend_decay, fluid)
            .real("rate", self.blend_rate)
            .run(backend)?;
        self.passes += 1;
        let mut stats = AdaptStats::default();
        if (self.passes - 1).is_multiple_of(self.every as u64) {
            self.sizing.compute(
                backend,
                &SizingContext {
                    fluid,
                    neighbors,
                    rest_density: self.rest_density,
                    first: !self.initialised,
                },
            )?;
            self.initialised = true;
            self.pass(backend, fluid, neighbors, refresh_walls, &mut stats)?;
        }
        let count = |k: &'static KernelMeta, b: &mut dyn Backend, f: &ParticleSet| -> Result<u32, RuntimeError> {
            Ok(KernelLaunch::new(k, f).run(b)?.as_u32().unwrap_or(0))
        };
        stats.blending = count(&blending_count, backend, fluid)?;
        self.blending = Some(stats.blending);
        let real = |k: &'static KernelMeta, b: &mut dyn Backend, f: &ParticleSet| -> Result<f64, RuntimeError> {
            Ok(KernelLaunch::new(k, f).run(b)?.as_real().unwrap_or(f64::NAN))
        };
        stats.min_mass = real(&min_mass, backend, fluid)?;
        stats.max_mass = real(&max_mass, backend, fluid)?;
        Ok(stats)
    }

    fn support(&self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<(), RuntimeError> {
        KernelLaunch::new(&relax_support, fluid)
            .real("support_ref", self.support_ref)
            .real("mass_ref", self.mass_ref)
            .real("floor", SUPPORT_MASS_FLOOR)
            .real("shrink", self.transfer_rate / backend.dim() as f64)
            .run(backend)?;
        Ok(())
    }

    fn pass(
        &mut self,
        backend: &mut dyn Backend,
        fluid: &mut ParticleSet,
        nb: NeighborBuffers,
        refresh_walls: &mut dyn FnMut(&mut dyn Backend, &ParticleSet) -> Result<(), RuntimeError>,
        stats: &mut AdaptStats,
    ) -> Result<(), AdaptivityError> {
        KernelLaunch::new(&classify_particles, fluid)
            .real("split_above", SPLIT_ABOVE)
            .real("share_above", SHARE_ABOVE)
            .real("merge_below", MERGE_BELOW)
            .real("wall_clearance", self.split_wall_clearance)
            .run(backend)?;
        let n = fluid.len();
        let class_total = |which: u32, b: &mut dyn Backend, f: &ParticleSet| -> Result<u32, RuntimeError> {
            Ok(KernelLaunch::new(&class_count, f)
                .u32("which", which)
                .run(b)?
                .as_u32()
                .unwrap_or(0))
        };
        if class_total(classify::MERGE, backend, fluid)? > 0 || class_total(classify::SHARE, backend, fluid)? > 0 {
            KernelLaunch::new(&merge_select, fluid)
                .neighbors(None, nb)
                .u32("seed", self.passes as u32)
                .run(backend)?;
            for (k, rated) in [
                (&redistribution_weights, true),
                (&merge_acceptance, true),
                (&merge_confirm, false),
                (&share_acceptance, true),
                (&redistribute_apply, false),
            ] {
                let mut l = KernelLaunch::new(k, fluid).neighbors(None, nb);
                if rated {
                    l = l.real("rate", self.transfer_rate);
                }
                l.run(backend)?;
            }
            let gave = |which: u32, b: &mut dyn Backend, f: &ParticleSet| -> Result<u32, RuntimeError> {
                Ok(KernelLaunch::new(&gave_count, f)
                    .u32("which", which)
                    .run(b)?
                    .as_u32()
                    .unwrap_or(0))
            };
            stats.merges = gave(1, backend, fluid)?;
            stats.shares = gave(2, backend, fluid)?;
            stats.drains = gave(3, backend, fluid)?;
            KernelLaunch::new(&adapt_commit_mass, fluid).run(backend)?;
        }
        self.support(backend, fluid)?;
        KernelLaunch::new(&successor_count, fluid)
            .u32("max_children", children_per_pass(backend.dim()))
            .run(backend)?;
        stats.splits = KernelLaunch::new(&split_count, fluid)
            .run(backend)?
            .as_u32()
            .unwrap_or(0);
        if stats.splits == 0 && stats.merges == 0 {
            return Ok(());
        }
        if stats.splits > 0 {
            refresh_walls(backend, fluid)?;
            if self.correction_steps > 0 {
                KernelLaunch::new(&record_hidden_jump, fluid).run(backend)?;
            }
            KernelLaunch::new(&start_split_blend, fluid)
                .neighbors(None, nb)
                .run(backend)?;
        }
        let first = self.first_successor.ensure(backend, ElemType::U32, n + 1)?;
        let successors = fluid
            .buffer("successors")
            .expect("the adaptivity plan has `successors`");
        let total = backend.exclusive_scan(successors, first, n)? as usize;
        if total > fluid.capacity() {
            fluid.reserve(backend, total + total / 2)?;
        }
        let source = self.source.ensure(backend, ElemType::U32, total)?;
        let child = self.child.ensure(backend, ElemType::U32, total)?;
        KernelLaunch::new(&successor_sources, fluid)
            .buffer("first_successor", first)
            .buffer("source", source)
            .buffer("child", child)
            .run(backend)?;
        fluid.gather_all_into(backend, source, total)?;
        KernelLaunch::new(&place_children, fluid)
            .buffer("child", child)
            .buffer("pattern_offsets", self.pattern_offsets)
            .buffer("pattern_fractions", self.pattern_fractions)
            .real("support_ref", self.support_ref)
            .real("mass_ref", self.mass_ref)
            .real("floor", SUPPORT_MASS_FLOOR)
            .run(backend)?;
        Ok(())
    }

    /// Free the module's device buffers.
    pub fn release(&mut self, backend: &mut dyn Backend) {
        backend.free(self.pattern_offsets);
        backend.free(self.pattern_fractions);
        self.first_successor.release(backend);
        self.source.release(backend);
        self.child.release(backend);
    }
}
