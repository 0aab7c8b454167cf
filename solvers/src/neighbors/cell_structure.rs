//! The compact cell structure of one particle set (Winchenbach & Kolb 2019): particles
//! sorted by the Morton key of their cell, the list of occupied cells each pointing at its
//! particle range, and a compact hash table from a cell's key to its occupied-cell entry.
//! Memory is proportional to the particles, not to the domain's volume. Where the grid has
//! at most `DENSE_CELLS_PER_PARTICLE` cells per particle, a table of every cell (the
//! occupied-cell index, or the count of occupied cells where empty) also answers
//! `neighbor_cells` in one read instead of a hash probe: at most 16 bytes per particle.

use super::grid::{CellGrid, cell_coordinate, cell_keys, dense_index};
use adasph_runtime::{Backend, BufferId, ElemType, KernelLaunch, ParamValue, ParticleSet, RuntimeError, func, kernel};

/// Marks an empty hash bucket.
pub const EMPTY_BUCKET: u32 = u32::MAX;

/// Fibonacci hashing of a cell key into `2^(32 - shift)` buckets.
#[func]
pub fn cell_hash(key: u32, shift: u32) -> u32 {
    (key * 2654435761u32) >> shift
}

/// 1 where a run of equal sorted keys starts.
#[kernel]
pub fn mark_runs(key: Array<u32>, run_start: Out<u32>) {
    let mut start = 1u32;
    if i > 0 {
        if key[i - 1] == key[i] {
            start = 0;
        }
    }
    run_start[i] = start;
}

/// Occupied cell c covers the sorted particles `cell_begin[c] .. cell_begin[c + 1]`.
#[kernel]
pub fn write_cells(
    key: Array<u32>,
    run_start: Array<u32>,
    run_rank: Array<u32>,
    cell_begin: Scatter<u32>,
    cell_key: Scatter<u32>,
) {
    if run_start[i] == 1 {
        cell_begin[run_rank[i]] = i;
        cell_key[run_rank[i]] = key[i];
    }
    if i + 1 == particle_count() {
        cell_begin[run_rank[i] + run_start[i]] = i + 1;
    }
}

/// The dense table: occupied cell i at its grid position (found from its first particle,
/// as `neighbor_cells` finds the cell of a query); the table was filled with the count of
/// occupied cells beforehand.
#[kernel]
pub fn write_dense_cells(
    x: Array<Vec>,
    cell_begin: Array<u32>,
    origin: Param<Vec>,
    cell_size: Param<Vec>,
    grid_max: Param<Vec>,
    dense: Scatter<u32>,
) {
    let p = x[cell_begin[i]];
    let cx = cell_coordinate(p, origin, cell_size, grid_max, 0u32);
    let cy = cell_coordinate(p, origin, cell_size, grid_max, 1u32);
    let cz = cell_coordinate(p, origin, cell_size, grid_max, 2u32);
    dense[dense_index(cx, cy, cz, grid_max)] = i;
}

/// The keys of a coarser nested grid: a finer Morton key with its low `shift` bits dropped.
#[kernel]
pub fn shift_keys(finer: Array<u32>, shift: Param<u32>, key: Out<u32>) {
    key[i] = finer[i] >> shift;
}

/// The hash of every occupied cell.
#[kernel]
pub fn hash_cells(cell_key: Array<u32>, shift: Param<u32>, hash: Out<u32>) {
    hash[i] = cell_hash(cell_key[i], shift);
}

/// Bucket b holds the hash-sorted cells `bucket_begin[b] ..` while their hash equals b.
#[kernel]
pub fn write_buckets(hash: Array<u32>, bucket_begin: Scatter<u32>) {
    let mut start = true;
    if i > 0 {
        if hash[i - 1] == hash[i] {
            start = false;
        }
    }
    if start {
        bucket_begin[hash[i]] = i;
    }
}

/// A grow-only device buffer.
#[derive(Debug, Default)]
pub(crate) struct Scratch {
    pub id: Option<BufferId>,
    pub len: usize,
}

impl Scratch {
    /// The buffer, reallocated when it holds fewer than `len` elements (at least 1).
    pub fn ensure(&mut self, backend: &mut dyn Backend, ty: ElemType, len: usize) -> Result<BufferId, RuntimeError> {
        let len = len.max(1);
        match self.id {
            Some(id) if self.len >= len => Ok(id),
            _ => {
                if let Some(old) = self.id.take() {
                    backend.free(old);
                }
                let cap = len + len / 4;
                let id = backend.alloc(ty, cap)?;
                self.id = Some(id);
                self.len = cap;
                Ok(id)
            }
        }
    }

    pub fn get(&self) -> BufferId {
        self.id.expect("the cell structure was built")
    }

    pub fn release(&mut self, backend: &mut dyn Backend) {
        if let Some(id) = self.id.take() {
            backend.free(id);
        }
        self.len = 0;
    }
}

/// A grid of at most this many cells per particle gets the dense table. The 3-D dam break:
/// 63,720 cells for 19,683 fluid particles (3.2), and its boundary 0.9.
pub const DENSE_CELLS_PER_PARTICLE: usize = 4;

/// The cell structure of a particle set, rebuilt by [`CellStructure::build`].
#[derive(Debug, Default)]
pub struct CellStructure {
    grid: Option<CellGrid>,
    particles: usize,
    cells: usize,
    table_size: usize,
    hash_shift: u32,
    keys: Scratch,
    perm: Scratch,
    pub(crate) run_start: Scratch,
    pub(crate) run_rank: Scratch,
    pub(crate) cell_begin: Scratch,
    pub(crate) cell_key: Scratch,
    cell_hash: Scratch,
    pub(crate) cell_by_hash: Scratch,
    pub(crate) bucket_begin: Scratch,
    dense: Scratch,
    /// Whether the last build wrote the dense table.
    dense_built: bool,
    /// Never build the dense table (the hash table alone answers every lookup).
    hash_only: bool,
}

impl CellStructure {
    pub fn new() -> Self {
        Self::default()
    }

    /// A structure that answers lookups from its hash table alone, whatever the grid.
    pub fn hash_only() -> Self {
        CellStructure {
            hash_only: true,
            ..Self::default()
        }
    }

    /// Sort `set` by cell (every field is reordered) and build its cells and hash table.
    /// The set must have the Vec field `x`.
    pub fn build(
        &mut self,
        backend: &mut dyn Backend,
        set: &mut ParticleSet,
        grid: CellGrid,
    ) -> Result<(), RuntimeError> {
        let n = set.len();
        if !self.prepare(backend, n, grid)? {
            return Ok(());
        }
        let keys = self.keys.get();
        let perm = self.perm.get();
        KernelLaunch::new(&cell_keys, set)
            .vec("origin", grid.origin)
            .vec("cell_size", grid.cell_extent)
            .vec("grid_max", grid.grid_max)
            .buffer("key", keys)
            .run(backend)?;
        backend.sort_by_key(keys, perm, n, grid.key_bits())?;
        set.gather_all(backend, perm)?;
        self.index_sorted(backend, set)
    }

    /// The cells and hash table of `grid` for a set already sorted by the keys of a finer
    /// grid nested in it (Winchenbach & Kolb 2019): `grid`'s keys are `finer_keys >> shift`,
    /// which that order already sorts, so nothing is reordered. The multi-level search builds
    /// its coarsest level this way for the callers of a single-level structure.
    pub fn build_nested(
        &mut self,
        backend: &mut dyn Backend,
        set: &ParticleSet,
        grid: CellGrid,
        finer_keys: BufferId,
        shift: u32,
    ) -> Result<(), RuntimeError> {
        if !self.prepare(backend, set.len(), grid)? {
            return Ok(());
        }
        KernelLaunch::new(&shift_keys, set)
            .buffer("finer", finer_keys)
            .u32("shift", shift)
            .buffer("key", self.keys.get())
            .run(backend)?;
        self.index_sorted(backend, set)
    }

    /// Size the per-particle buffers; an empty set gets an empty structure (returns false).
    fn prepare(&mut self, backend: &mut dyn Backend, n: usize, grid: CellGrid) -> Result<bool, RuntimeError> {
        self.grid = Some(grid);
        self.particles = n;
        self.dense_built = false;
        self.keys.ensure(backend, ElemType::U32, n)?;
        self.perm.ensure(backend, ElemType::U32, n)?;
        self.run_start.ensure(backend, ElemType::U32, n + 1)?;
        self.run_rank.ensure(backend, ElemType::U32, n + 1)?;
        if n == 0 {
            self.cells = 0;
            self.table_size = 2;
            self.hash_shift = 31;
            let begin = self.cell_begin.ensure(backend, ElemType::U32, 1)?;
            backend.fill(begin, ParamValue::U32(0))?;
            self.cell_key.ensure(backend, ElemType::U32, 1)?;
            self.cell_by_hash.ensure(backend, ElemType::U32, 1)?;
            self.cell_hash.ensure(backend, ElemType::U32, 1)?;
            let buckets = self.bucket_begin.ensure(backend, ElemType::U32, 2)?;
            backend.fill(buckets, ParamValue::U32(EMPTY_BUCKET))?;
            return Ok(false);
        }
        Ok(true)
    }

    /// Cells and hash table from the sorted keys in `keys`.
    fn index_sorted(&mut self, backend: &mut dyn Backend, set: &ParticleSet) -> Result<(), RuntimeError> {
        let n = set.len();
        let keys = self.keys.get();
        let run_start = self.run_start.get();
        let run_rank = self.run_rank.get();
        KernelLaunch::new(&mark_runs, set)
            .buffer("key", keys)
            .buffer("run_start", run_start)
            .run(backend)?;
        let cells = backend.exclusive_scan(run_start, run_rank, n)? as usize;
        self.cells = cells;
        let cell_begin = self.cell_begin.ensure(backend, ElemType::U32, cells + 1)?;
        let cell_key = self.cell_key.ensure(backend, ElemType::U32, cells)?;
        KernelLaunch::new(&write_cells, set)
            .buffer("key", keys)
            .buffer("run_start", run_start)
            .buffer("run_rank", run_rank)
            .buffer("cell_begin", cell_begin)
            .buffer("cell_key", cell_key)
            .run(backend)?;

        // A table of at least twice the occupied cells keeps the expected chain short.
        let table_size = (2 * cells).next_power_of_two().max(2);
        let table_bits = table_size.trailing_zeros();
        self.table_size = table_size;
        self.hash_shift = 32 - table_bits;
        let hash = self.cell_hash.ensure(backend, ElemType::U32, cells)?;
        let by_hash = self.cell_by_hash.ensure(backend, ElemType::U32, cells)?;
        let buckets = self.bucket_begin.ensure(backend, ElemType::U32, table_size)?;
        KernelLaunch::new(&hash_cells, set)
            .count(cells)
            .buffer("cell_key", cell_key)
            .u32("shift", self.hash_shift)
            .buffer("hash", hash)
            .run(backend)?;
        backend.sort_by_key(hash, by_hash, cells, table_bits)?;
        backend.fill(buckets, ParamValue::U32(EMPTY_BUCKET))?;
        KernelLaunch::new(&write_buckets, set)
            .count(cells)
            .buffer("hash", hash)
            .buffer("bucket_begin", buckets)
            .run(backend)?;

        let grid = self.grid.expect("set by prepare");
        let grid_cells = grid.cell_count();
        if !self.hash_only && grid_cells <= DENSE_CELLS_PER_PARTICLE * n && grid_cells < u32::MAX as usize {
            let x = set.buffer("x").ok_or_else(|| RuntimeError::NoSuchField {
                set: set.name().to_string(),
                field: "x".to_string(),
            })?;
            let dense = self.dense.ensure(backend, ElemType::U32, grid_cells)?;
            backend.fill(dense, ParamValue::U32(cells as u32))?;
            KernelLaunch::new(&write_dense_cells, set)
                .count(cells)
                .buffer("x", x)
                .buffer("cell_begin", cell_begin)
                .vec("origin", grid.origin)
                .vec("cell_size", grid.cell_extent)
                .vec("grid_max", grid.grid_max)
                .buffer("dense", dense)
                .run(backend)?;
            self.dense_built = true;
        }
        Ok(())
    }

    /// The dense table of the last build, if it wrote one.
    pub(crate) fn dense_table(&self) -> Option<BufferId> {
        self.dense.id.filter(|_| self.dense_built)
    }

    /// Whether the last build wrote the dense table (lookups read it, not the hash table).
    pub fn uses_dense_table(&self) -> bool {
        self.dense_built
    }

    pub fn grid(&self) -> Option<CellGrid> {
        self.grid
    }
    /// The hash of every occupied cell, sorted (after a build with at least one cell).
    pub(crate) fn sorted_hashes(&self) -> Option<BufferId> {
        self.cell_hash.id.filter(|_| self.cells > 0)
    }
    /// Occupied cells.
    pub fn cells(&self) -> usize {
        self.cells
    }
    pub fn particles(&self) -> usize {
        self.particles
    }
    /// Buckets of the hash table (a power of two).
    pub fn table_size(&self) -> usize {
        self.table_size
    }
    pub fn hash_shift(&self) -> u32 {
        self.hash_shift
    }
    pub(crate) fn cell_hash_sorted(&self) -> BufferId {
        self.cell_hash.get()
    }

    /// Free every buffer.
    pub fn release(&mut self, backend: &mut dyn Backend) {
        for s in [
            &mut self.keys,
            &mut self.perm,
            &mut self.run_start,
            &mut self.run_rank,
            &mut self.cell_begin,
            &mut self.cell_key,
            &mut self.cell_hash,
            &mut self.cell_by_hash,
            &mut self.bucket_begin,
            &mut self.dense,
        ] {
            s.release(backend);
        }
        self.dense_built = false;
    }
}
