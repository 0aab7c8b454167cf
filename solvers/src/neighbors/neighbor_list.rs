//! Compressed neighbour lists of a set in its own cell structure: for each particle i, every
//! particle j with |x_i - x_j| < h_ij, h_ij = (h_i + h_j) / 2, found in the 3^d cells around
//! i's cell. The cells around each occupied cell are looked up in the hash table once per
//! cell (`neighbor_cells`), not once per particle. One candidate pass counts each particle's
//! neighbours and keeps the first `width` of them in a fixed-width row; after the exclusive
//! scan into offsets the rows are compacted into the list. Only when a particle has more than
//! `width` neighbours does a second candidate pass write the list. The order (cells by
//! offset, particles by sorted index) is the same on every backend and in either path.

use super::NeighborError;
use super::cell_structure::{CellStructure, EMPTY_BUCKET, Scratch, cell_hash};
use super::constrained::{
    ConstraintError, ConstraintState, ConstraintStats, MAX_SUPPORT_ITERATIONS, NeighborConstraint,
};
use super::grid::{cell_coordinate, dense_index, max_support, morton_key, smallest_support};
use adasph_runtime::{Backend, ElemType, KernelLaunch, NeighborBuffers, ParticleSet, RuntimeError, func, kernel};

/// For each query point q, the occupied cells around its cell: `around[3^d q + k]` is the
/// cell at offset k (x fastest, offsets -1, 0, 1), or `cells` where that cell is empty or
/// outside the grid. With `by_cell == 1` the points are the occupied cells of the structure
/// itself, each standing in for all its particles by its first one (they share the cell's
/// clamped coordinates); otherwise they are the particles `x[q]` of another set. Along an
/// axis whose bit is set in `wrap` (periodic), the offsets wrap around the grid. With
/// `use_dense == 1` a cell is read from the structure's dense table, else found by its hash.
#[kernel]
pub fn neighbor_cells(
    x: Array<Vec>,
    cell_begin: Array<u32>,
    cell_key: Array<u32>,
    cell_hash_sorted: Array<u32>,
    cell_by_hash: Array<u32>,
    bucket_begin: Array<u32>,
    dense: Array<u32>,
    origin: Param<Vec>,
    cell_size: Param<Vec>,
    grid_max: Param<Vec>,
    wrap: Param<u32>,
    shift: Param<u32>,
    cells: Param<u32>,
    by_cell: Param<u32>,
    use_dense: Param<u32>,
    around: Scatter<u32>,
) {
    let mut p = x[i];
    if by_cell == 1 {
        p = x[cell_begin[i]];
    }
    let cx = to_i32(cell_coordinate(p, origin, cell_size, grid_max, 0u32));
    let cy = to_i32(cell_coordinate(p, origin, cell_size, grid_max, 1u32));
    let cz = to_i32(cell_coordinate(p, origin, cell_size, grid_max, 2u32));
    let gx = to_i32(component(grid_max, 0u32));
    let gy = to_i32(component(grid_max, 1u32));
    let gz = to_i32(component(grid_max, 2u32));
    let stride = select(DIM == 2, 9u32, 27u32);
    for c in 0..stride {
        let mut nx = cx + to_i32(c % 3) - 1;
        let mut ny = cy + to_i32((c / 3) % 3) - 1;
        let mut nz = select(DIM == 2, cz, cz + to_i32(c / 9) - 1);
        if (wrap & 1u32) != 0u32 {
            nx = select(nx < 0, gx, select(nx > gx, 0, nx));
        }
        if (wrap & 2u32) != 0u32 {
            ny = select(ny < 0, gy, select(ny > gy, 0, ny));
        }
        if (wrap & 4u32) != 0u32 {
            nz = select(nz < 0, gz, select(nz > gz, 0, nz));
        }
        let mut cell = cells;
        let inside = nx >= 0 && ny >= 0 && nz >= 0 && nx <= gx && ny <= gy && nz <= gz;
        if inside && use_dense == 1u32 {
            cell = dense[dense_index(to_u32(nx), to_u32(ny), to_u32(nz), grid_max)];
        } else if inside {
            let key: u32 = morton_key(to_u32(nx), to_u32(ny), to_u32(nz));
            let bucket: u32 = cell_hash(key, shift);
            let first = bucket_begin[bucket];
            if first != 4294967295u32 {
                for k in first..cells {
                    if cell_hash_sorted[k] != bucket {
                        break;
                    }
                    let candidate = cell_by_hash[k];
                    if cell_key[candidate] == key {
                        cell = candidate;
                        break;
                    }
                }
            }
        }
        around[i * stride + c] = cell;
    }
}

/// The distance from `p` to the lower (`above == 0`) or upper face of its own cell along
/// `axis`, 0 where negative. The boundary cells hold the clamped particles outside the grid
/// (`cell_coordinate`): a point beyond the grid is farther from the cells across its faces
/// than these distances, so a cell they rule out holds no neighbour either.
#[func]
pub fn face_gap(p: Vec, origin: Vec, cell_size: Vec, grid_max: Vec, axis: u32, above: u32) -> Real {
    let c = to_real(cell_coordinate(p, origin, cell_size, grid_max, axis));
    let lower = component(origin, axis) + c * component(cell_size, axis);
    let mut gap = component(p, axis) - lower;
    if above == 1u32 {
        gap = lower + component(cell_size, axis) - component(p, axis);
    }
    max(gap, 0.0)
}

/// The squared gap for the cell at offset `o` (0, 1, 2 for -1, 0, +1) along one axis.
#[func]
pub fn offset_gap_squared(o: u32, below: Real, above: Real) -> Real {
    let mut g = 0.0;
    if o == 0u32 {
        g = below;
    }
    if o == 2u32 {
        g = above;
    }
    g * g
}

/// One candidate pass over the cells around each particle's cell (particle i is in cell
/// `run_rank[i] + run_start[i] - 1`): counts its neighbours into `count` and writes them to
/// `list`: from `offsets[i]` on when `write_list == 1`, else the first `width` of them to the
/// row `i (width + 1) ..`, whose last slot is a spill (a count over `width` tells the host
/// that the rows do not suffice).
/// A cell whose box is at least sqrt(`reach_squared`) (>= every h_ij) away from x_i is
/// skipped: with x_i uniform in its cell and the reach one cell, a corner cell with
/// probability 1 - pi/6 and an edge cell with 1 - pi/4, 6.4 of the 27 cells in 3-D on
/// average (the benchmark: 4 % fewer instructions in all). Where every particle has the same
/// support (`uniform_support` > 0, the value), h_ij is that value and not formed per pair.
#[kernel]
pub fn neighbor_pass(
    x: Field<Vec>,
    h: Field<Real>,
    target_x: Array<Vec>,
    target_h: Array<Real>,
    run_start: Array<u32>,
    run_rank: Array<u32>,
    cell_begin: Array<u32>,
    around: Array<u32>,
    offsets: Array<u32>,
    cells: Param<u32>,
    width: Param<u32>,
    write_list: Param<u32>,
    origin: Param<Vec>,
    cell_size: Param<Vec>,
    grid_max: Param<Vec>,
    reach_squared: Param<Real>,
    uniform_support: Param<Real>,
    period: Param<Vec>,
    count: Out<u32>,
    list: Scatter<u32>,
) {
    let stride = select(DIM == 2, 9u32, 27u32);
    let row = (run_rank[i] + run_start[i] - 1u32) * stride;
    // The next slot to write, and the row's spill slot: the loops carry one index, not a
    // count added to the row's start (fewer live values, no spills in the candidate loops).
    let mut base = i * (width + 1u32);
    if write_list == 1 {
        base = offsets[i];
    }
    let spill = base + width;
    let mut slot = base;
    let xi = x[i];
    let hi = h[i];
    let below_x = face_gap(xi, origin, cell_size, grid_max, 0u32, 0u32);
    let above_x = face_gap(xi, origin, cell_size, grid_max, 0u32, 1u32);
    let below_y = face_gap(xi, origin, cell_size, grid_max, 1u32, 0u32);
    let above_y = face_gap(xi, origin, cell_size, grid_max, 1u32, 1u32);
    let below_z = face_gap(xi, origin, cell_size, grid_max, 2u32, 0u32);
    let above_z = face_gap(xi, origin, cell_size, grid_max, 2u32, 1u32);
    // The cells in the order of `around` (x fastest); in 2-D the one z layer is the middle.
    let z_first = select(DIM == 2, 1u32, 0u32);
    let z_end = select(DIM == 2, 2u32, 3u32);
    for oz in z_first..z_end {
        let gap_z = offset_gap_squared(oz, below_z, above_z);
        for oy in 0u32..3u32 {
            let gap_y = offset_gap_squared(oy, below_y, above_y);
            // A row out of reach without its x gap is out of reach with it (rounding is
            // monotonic), so the test below decides as it would cell by cell.
            if gap_y + gap_z >= reach_squared {
                continue;
            }
            for ox in 0u32..3u32 {
                let gap = offset_gap_squared(ox, below_x, above_x) + gap_y + gap_z;
                if gap >= reach_squared {
                    continue;
                }
                let cell = around[row + (oz - z_first) * 9u32 + oy * 3u32 + ox];
                if cell == cells {
                    continue;
                }
                let begin = cell_begin[cell];
                let end = cell_begin[cell + 1];
                if write_list == 0 {
                    // Rows: every candidate is stored, at the slot after the accepted ones (the
                    // spill slot past the `width` entries catches the rest), so the loop has
                    // no accept branch: about a fifth of the candidates are accepted, in no
                    // predictable order.
                    if uniform_support > 0.0 {
                        // 0.5 (h + h) == h exactly: the same test as below.
                        let h2 = uniform_support * uniform_support;
                        for j in begin..end {
                            let r = min_image(xi - target_x[j], period);
                            list[min(slot, spill)] = j;
                            slot += select(dot(r, r) < h2, 1u32, 0u32);
                        }
                    } else {
                        for j in begin..end {
                            let r = min_image(xi - target_x[j], period);
                            let hij = 0.5 * (hi + target_h[j]);
                            list[min(slot, spill)] = j;
                            slot += select(dot(r, r) < hij * hij, 1u32, 0u32);
                        }
                    }
                } else if uniform_support > 0.0 {
                    let h2 = uniform_support * uniform_support;
                    for j in begin..end {
                        let r = min_image(xi - target_x[j], period);
                        if dot(r, r) < h2 {
                            list[slot] = j;
                            slot += 1u32;
                        }
                    }
                } else {
                    for j in begin..end {
                        let r = min_image(xi - target_x[j], period);
                        let hij = 0.5 * (hi + target_h[j]);
                        if dot(r, r) < hij * hij {
                            list[slot] = j;
                            slot += 1u32;
                        }
                    }
                }
            }
        }
    }
    count[i] = slot - base;
}

/// Copy each particle's row (`neighbor_pass` with `write_list == 0`, no count over `width`)
/// into the compressed list.
#[kernel]
pub fn compact_neighbors(
    count: Field<u32>,
    rows: Array<u32>,
    offsets: Array<u32>,
    width: Param<u32>,
    list: Scatter<u32>,
) {
    let base = offsets[i];
    let row = i * (width + 1u32);
    for k in 0..count[i] {
        list[base + k] = rows[row + k];
    }
}

/// The largest neighbour count.
#[kernel(reduce = max)]
pub fn max_count(count: Field<u32>) -> u32 {
    count[i]
}

const _: () = assert!(
    EMPTY_BUCKET == 4294967295u32,
    "neighbor_cells spells EMPTY_BUCKET as a literal"
);

/// Rows wider than this many entries in all are not used (memory): two candidate passes.
const MAX_ROW_ENTRIES: usize = 1 << 26;

/// Fill `around` (see [`neighbor_cells`]) for the occupied cells of `cells` (`query` is
/// `None`) or for the particles of `query`, in the grid of `cells`. Returns the buffer.
pub(crate) fn around_cells(
    backend: &mut dyn Backend,
    set: &ParticleSet,
    cells: &CellStructure,
    query: Option<&ParticleSet>,
    around: &mut Scratch,
) -> Result<adasph_runtime::BufferId, RuntimeError> {
    match query {
        Some(q) => around_points(backend, cells, q, None, around),
        None => around_points(backend, cells, set, Some(cells), around),
    }
}

/// Fill `around` for the occupied cells of `by_cells` (a structure of `points` in the same
/// grid as `cells`: all particles of a cell share its cells around), or with `by_cells`
/// `None` for every particle of `points`, looked up in `cells`. Returns the buffer.
pub(crate) fn around_points(
    backend: &mut dyn Backend,
    cells: &CellStructure,
    points: &ParticleSet,
    by_cells: Option<&CellStructure>,
    around: &mut Scratch,
) -> Result<adasph_runtime::BufferId, RuntimeError> {
    let grid = cells.grid().expect("the cell structure was built");
    let stride = if grid.dim == 2 { 9 } else { 27 };
    let count = by_cells.map_or(points.len(), CellStructure::cells);
    let x = points.buffer("x").ok_or_else(|| RuntimeError::NoSuchField {
        set: points.name().to_string(),
        field: "x".to_string(),
    })?;
    let id = around.ensure(backend, ElemType::U32, stride * count)?;
    if count == 0 {
        return Ok(id);
    }
    let dense = cells.dense_table();
    KernelLaunch::new(&neighbor_cells, points)
        .count(count)
        .buffer("x", x)
        .buffer("cell_begin", by_cells.unwrap_or(cells).cell_begin.get())
        // Without a table, a buffer the kernel does not read stands in for it.
        .buffer("dense", dense.unwrap_or(cells.cell_key.get()))
        .u32("use_dense", dense.is_some() as u32)
        .buffer("cell_key", cells.cell_key.get())
        .buffer("cell_hash_sorted", cells.cell_hash_sorted())
        .buffer("cell_by_hash", cells.cell_by_hash.get())
        .buffer("bucket_begin", cells.bucket_begin.get())
        .vec("origin", grid.origin)
        .vec("cell_size", grid.cell_extent)
        .vec("grid_max", grid.grid_max)
        .u32("wrap", grid.wrap_mask())
        .u32("shift", cells.hash_shift())
        .u32("cells", cells.cells() as u32)
        .u32("by_cell", by_cells.is_some() as u32)
        .buffer("around", id)
        .run(backend)?;
    Ok(id)
}

/// The neighbour list of a set in its own cell structure.
#[derive(Debug, Default)]
pub struct NeighborList {
    around: Scratch,
    counts: Scratch,
    offsets: Scratch,
    rows: Scratch,
    list: Scratch,
    dummy: Scratch,
    /// The `list` of the first pass when no rows are used (a written buffer may not also be
    /// bound as `offsets`, which is `dummy` in that pass).
    dummy_rows: Scratch,
    /// Entries per row of the first pass; grows when a particle has more neighbours (fixed
    /// at the constraint's width where there is one).
    width: usize,
    pairs: usize,
    particles: usize,
    /// The bound of a constrained list (WHK16; none: every neighbour, any count).
    pub constraint: Option<NeighborConstraint>,
    constraint_state: ConstraintState,
}

impl NeighborList {
    pub fn new() -> Self {
        NeighborList {
            width: 64,
            ..Self::default()
        }
    }

    /// What the constraint did in the last build (zeros without one).
    pub fn constraint_stats(&self) -> ConstraintStats {
        self.constraint_state.stats
    }

    /// Build the list of `set`'s neighbours in its own cell structure `cells` (built from
    /// the set in its current order). The set has the fields `x` (Vec) and `h` (Real); with
    /// a constraint, the supports it cannot hold are reduced in `h`.
    pub fn build(
        &mut self,
        backend: &mut dyn Backend,
        set: &ParticleSet,
        cells: &CellStructure,
    ) -> Result<NeighborBuffers, NeighborError> {
        let mut support = |kernel| {
            KernelLaunch::new(kernel, set)
                .run(backend)
                .map(|r| r.as_real().unwrap_or(f64::NAN))
        };
        let supports = (support(&smallest_support)?, support(&max_support)?);
        self.build_with_supports(backend, set, cells, supports)
    }

    /// [`NeighborList::build`] with the smallest and largest support of `set` given (the
    /// search reduces the largest for its grid anyway): when they are equal the candidate
    /// pass forms no h_ij.
    pub fn build_with_supports(
        &mut self,
        backend: &mut dyn Backend,
        set: &ParticleSet,
        cells: &CellStructure,
        (smallest, largest): (f64, f64),
    ) -> Result<NeighborBuffers, NeighborError> {
        let n = set.len();
        self.particles = n;
        self.constraint_state.stats = ConstraintStats::default();
        if let Some(c) = self.constraint {
            self.width = c.width as usize;
        }
        let counts = self.counts.ensure(backend, ElemType::U32, n)?;
        let offsets = self.offsets.ensure(backend, ElemType::U32, n + 1)?;
        let dummy = self.dummy.ensure(backend, ElemType::U32, 1)?;
        if n == 0 || cells.particles() != n || cells.grid().is_none() {
            // Nobody has neighbours: offsets all zero.
            backend.fill(offsets, adasph_runtime::ParamValue::U32(0))?;
            self.pairs = 0;
            let list = self.list.ensure(backend, ElemType::U32, 1)?;
            return Ok(NeighborBuffers { offsets, list });
        }
        let around = around_cells(backend, set, cells, None, &mut self.around)?;
        let missing = |name: &str| RuntimeError::NoSuchField {
            set: set.name().to_string(),
            field: name.to_string(),
        };
        let x = set.buffer("x").ok_or_else(|| missing("x"))?;
        let h = set.buffer("h").ok_or_else(|| missing("h"))?;
        let width = if n * self.width <= MAX_ROW_ENTRIES || self.constraint.is_some() {
            self.width
        } else {
            0
        };
        let rows = if width > 0 {
            self.rows.ensure(backend, ElemType::U32, n * (width + 1))?
        } else {
            // Count only: each particle's spill slot is all its row.
            self.dummy_rows.ensure(backend, ElemType::U32, n)?
        };
        let grid = cells.grid().expect("checked above");
        // Every h_ij is at most the cell size; the margin covers the f32 rounding of the
        // cell faces (a relative 1e-6 of the coordinates).
        let reach_squared = (grid.cell_size * (1.0 + 1e-4)).powi(2);
        let mut uniform_support = if smallest == largest && smallest > 0.0 {
            smallest
        } else {
            0.0
        };
        let launch = |write: bool, offsets, list, uniform_support: f64| {
            KernelLaunch::new(&neighbor_pass, set)
                .buffer("target_x", x)
                .buffer("target_h", h)
                .buffer("run_start", cells.run_start.get())
                .buffer("run_rank", cells.run_rank.get())
                .buffer("cell_begin", cells.cell_begin.get())
                .buffer("around", around)
                .buffer("offsets", offsets)
                .u32("cells", cells.cells() as u32)
                .u32("width", width as u32)
                .u32("write_list", write as u32)
                .vec("origin", grid.origin)
                .vec("cell_size", grid.cell_extent)
                .vec("grid_max", grid.grid_max)
                .real("reach_squared", reach_squared)
                .real("uniform_support", uniform_support)
                .buffer("count", counts)
                .buffer("list", list)
        };
        launch(false, dummy, rows, uniform_support).run(backend)?;
        if let Some(constraint) = self.constraint {
            // Reduced supports are no longer uniform; the grid's cells still cover them all.
            while !self.constraint_state.check(backend, set, counts, &constraint)? {
                if self.constraint_state.stats.support_iterations > MAX_SUPPORT_ITERATIONS {
                    return Err(ConstraintError {
                        width: constraint.width,
                        capacity: constraint.capacity(n),
                    }
                    .into());
                }
                uniform_support = 0.0;
                launch(false, dummy, rows, uniform_support).run(backend)?;
            }
        }
        let most = KernelLaunch::new(&max_count, set)
            .buffer("count", counts)
            .run(backend)?
            .as_u32()
            .unwrap_or(u32::MAX) as usize;
        let pairs = backend.exclusive_scan(counts, offsets, n)? as usize;
        self.pairs = pairs;
        let list = self.list.ensure(backend, ElemType::U32, pairs)?;
        if most <= width {
            KernelLaunch::new(&compact_neighbors, set)
                .buffer("count", counts)
                .buffer("rows", rows)
                .buffer("offsets", offsets)
                .u32("width", width as u32)
                .buffer("list", list)
                .run(backend)?;
        } else {
            launch(true, offsets, list, uniform_support).run(backend)?;
            // Room for the next build (the list is the same either way).
            if self.constraint.is_none() {
                self.width = self.width.max((most + most / 4).next_multiple_of(8));
            }
        }
        Ok(NeighborBuffers { offsets, list })
    }

    /// Neighbour pairs in the last build (each ordered pair once, i with itself included).
    pub fn pairs(&self) -> usize {
        self.pairs
    }
    pub fn particles(&self) -> usize {
        self.particles
    }

    pub fn release(&mut self, backend: &mut dyn Backend) {
        for s in [
            &mut self.around,
            &mut self.counts,
            &mut self.offsets,
            &mut self.rows,
            &mut self.list,
            &mut self.dummy,
            &mut self.dummy_rows,
        ] {
            s.release(backend);
        }
        self.constraint_state.release(backend);
    }
}
