//! Neighbour search on every backend, written as DSL kernels plus the backend's sort and
//! scan: a Morton-sorted compact cell structure with a hash table (Winchenbach & Kolb 2019)
//! and compressed neighbour lists for a support radius per particle, h_ij = (h_i + h_j) / 2.

pub mod cell_structure;
pub mod constrained;
pub mod grid;
pub mod hash_collisions;
pub mod multilevel;
pub mod neighbor_list;

pub use cell_structure::CellStructure;
pub use constrained::{ConstraintError, ConstraintStats, NeighborConstraint};
pub use grid::{CellGrid, GridError};
pub use multilevel::{LevelGrid, MultiLevelSearch, MultiLevelStats};
pub use neighbor_list::NeighborList;

use adasph_runtime::{
    Backend, KernelLaunch, KernelMeta, NeighborBuffers, PERIOD_PARAM, ParamValue, ParticleSet, RuntimeError,
};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NeighborError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    #[error(transparent)]
    Constraint(#[from] ConstraintError),
}

impl From<adasph_runtime::BackendError> for NeighborError {
    fn from(e: adasph_runtime::BackendError) -> Self {
        NeighborError::Runtime(e.into())
    }
}

/// Figures of the last build.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NeighborStats {
    pub particles: usize,
    pub occupied_cells: usize,
    pub hash_table_size: usize,
    pub pairs: usize,
    pub cell_size: f64,
}

/// A set's own neighbour search over a fixed domain: sorts the set by cell every update.
#[derive(Debug)]
pub struct NeighborSearch {
    dim: u32,
    lo: [f64; 3],
    hi: [f64; 3],
    periodic: [bool; 3],
    cells: CellStructure,
    list: NeighborList,
}

impl NeighborSearch {
    /// Every kernel the neighbour search launches.
    pub const KERNELS: &'static [&'static KernelMeta] = &[
        &grid::max_support,
        &grid::smallest_support,
        &grid::cell_keys,
        &cell_structure::mark_runs,
        &cell_structure::write_cells,
        &cell_structure::hash_cells,
        &cell_structure::write_buckets,
        &cell_structure::write_dense_cells,
        &neighbor_list::neighbor_cells,
        &neighbor_list::neighbor_pass,
        &neighbor_list::max_count,
        &neighbor_list::compact_neighbors,
        &hash_collisions::hash_collision_count,
    ];

    /// A search over the domain `[lo, hi]` (particles outside it are clamped into the
    /// boundary cells: their neighbour sets stay exact).
    pub fn new(dim: u32, lo: [f64; 3], hi: [f64; 3]) -> Self {
        NeighborSearch {
            dim,
            lo,
            hi,
            periodic: [false; 3],
            cells: CellStructure::new(),
            list: NeighborList::new(),
        }
    }

    /// The axes flagged in `periodic` wrap around `[lo, hi)`: neighbours are found across the
    /// two ends, and the set's `period` parameter (the DSL's `min_image`) is set on update.
    /// The particles must lie in `[lo, hi)` along those axes (`wrap_positions`).
    pub fn with_periodic(mut self, periodic: [bool; 3]) -> Self {
        self.periodic = periodic;
        self
    }

    /// Look cells up in the hash table alone, whatever the grid (no dense table).
    pub fn hash_only(mut self) -> Self {
        self.cells = CellStructure::hash_only();
        self
    }

    /// Bound the list by `constraint` (WHK16): supports of particles it cannot hold shrink.
    pub fn with_constraint(mut self, constraint: Option<NeighborConstraint>) -> Self {
        self.list.constraint = constraint;
        self
    }

    /// What the constraint did in the last build (zeros without one).
    pub fn constraint_stats(&self) -> ConstraintStats {
        self.list.constraint_stats()
    }

    /// Sort `set` by cell (all its fields are reordered) and build its neighbour list.
    /// The set has the fields `x` (Vec) and `h` (Real).
    pub fn update(
        &mut self,
        backend: &mut dyn Backend,
        set: &mut ParticleSet,
    ) -> Result<NeighborBuffers, NeighborError> {
        if set.is_empty() {
            return self.list.build(backend, set, &CellStructure::new());
        }
        let mut support = |kernel| -> Result<f64, RuntimeError> {
            Ok(KernelLaunch::new(kernel, set)
                .run(backend)?
                .as_real()
                .unwrap_or(f64::NAN))
        };
        let (h_min, h_max) = (support(&grid::smallest_support)?, support(&grid::max_support)?);
        let grid = CellGrid::periodic(self.dim, self.lo, self.hi, h_max, self.periodic)?;
        set.set_param(PERIOD_PARAM, ParamValue::Vec(grid.period));
        self.cells.build(backend, set, grid)?;
        self.list.build_with_supports(backend, set, &self.cells, (h_min, h_max))
    }

    pub fn cells(&self) -> &CellStructure {
        &self.cells
    }

    pub fn stats(&self) -> NeighborStats {
        NeighborStats {
            particles: self.list.particles(),
            occupied_cells: self.cells.cells(),
            hash_table_size: self.cells.table_size(),
            pairs: self.list.pairs(),
            cell_size: self.cells.grid().map_or(0.0, |g| g.cell_size),
        }
    }

    /// Occupied cells of the last build that share a hash bucket with another cell.
    pub fn hash_collisions(&self, backend: &mut dyn Backend, set: &ParticleSet) -> Result<u32, NeighborError> {
        let Some(hashes) = self.cells.sorted_hashes() else {
            return Ok(0);
        };
        Ok(KernelLaunch::new(&hash_collisions::hash_collision_count, set)
            .count(self.cells.cells())
            .buffer("hash", hashes)
            .run(backend)?
            .as_u32()
            .unwrap_or(0))
    }

    /// Free the device buffers of the search.
    pub fn release(&mut self, backend: &mut dyn Backend) {
        self.cells.release(backend);
        self.list.release(backend);
    }
}
