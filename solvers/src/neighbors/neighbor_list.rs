//! Compressed neighbour lists from a cell structure: for each query particle i, every
//! particle j of the target set with |x_i - x_j| < h_ij, h_ij = (h_i + h_j) / 2, found in
//! the 3^d cells around i's cell. Two passes of the same kernel: count, exclusive scan into
//! offsets, fill. The order (cells by offset, particles by sorted index) is the same on
//! every backend.

use super::cell_structure::{CellStructure, EMPTY_BUCKET, Scratch, cell_hash};
use super::grid::{cell_coordinate, morton_key};
use adasph_runtime::{Backend, ElemType, KernelLaunch, NeighborBuffers, ParticleSet, RuntimeError, kernel};

/// One pass over the cells around each query particle: counts its neighbours into `count`
/// and, when `write_list == 1`, writes them to `list` from `offsets[i]` on.
#[kernel]
pub fn neighbor_pass(
    x: Field<Vec>,
    h: Field<Real>,
    target_x: Array<Vec>,
    target_h: Array<Real>,
    cell_begin: Array<u32>,
    cell_key: Array<u32>,
    cell_hash_sorted: Array<u32>,
    cell_by_hash: Array<u32>,
    bucket_begin: Array<u32>,
    offsets: Array<u32>,
    origin: Param<Vec>,
    cell_size: Param<Real>,
    grid_max: Param<Vec>,
    shift: Param<u32>,
    cells: Param<u32>,
    write_list: Param<u32>,
    count: Out<u32>,
    list: Scatter<u32>,
) {
    let cx = to_i32(cell_coordinate(x[i], origin, cell_size, grid_max, 0u32));
    let cy = to_i32(cell_coordinate(x[i], origin, cell_size, grid_max, 1u32));
    let cz = to_i32(cell_coordinate(x[i], origin, cell_size, grid_max, 2u32));
    let gx = to_i32(component(grid_max, 0u32));
    let gy = to_i32(component(grid_max, 1u32));
    let gz = to_i32(component(grid_max, 2u32));
    let mut base = 0u32;
    if write_list == 1 {
        base = offsets[i];
    }
    let around = select(DIM == 2, 9u32, 27u32);
    let mut found = 0u32;
    for c in 0..around {
        let nx = cx + to_i32(c % 3) - 1;
        let ny = cy + to_i32((c / 3) % 3) - 1;
        let nz = select(DIM == 2, cz, cz + to_i32(c / 9) - 1);
        if nx < 0 || ny < 0 || nz < 0 || nx > gx || ny > gy || nz > gz {
            continue;
        }
        let key: u32 = morton_key(to_u32(nx), to_u32(ny), to_u32(nz));
        let bucket: u32 = cell_hash(key, shift);
        let first = bucket_begin[bucket];
        if first == 4294967295u32 {
            continue;
        }
        let mut cell = cells;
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
        if cell == cells {
            continue;
        }
        for j in cell_begin[cell]..cell_begin[cell + 1] {
            let r = x[i] - target_x[j];
            let hij = 0.5 * (h[i] + target_h[j]);
            if dot(r, r) < hij * hij {
                if write_list == 1 {
                    list[base + found] = j;
                }
                found += 1;
            }
        }
    }
    count[i] = found;
}

const _: () = assert!(
    EMPTY_BUCKET == 4294967295u32,
    "neighbor_pass spells EMPTY_BUCKET as a literal"
);

/// The neighbour list of a query set in a target set's cell structure.
#[derive(Debug, Default)]
pub struct NeighborList {
    counts: Scratch,
    offsets: Scratch,
    list: Scratch,
    dummy_offsets: Scratch,
    dummy_list: Scratch,
    pairs: usize,
    particles: usize,
}

impl NeighborList {
    pub fn new() -> Self {
        Self::default()
    }

    /// Build the list of `query`'s neighbours in `target`, whose cell structure is `cells`
    /// (for a set's own neighbours, `query` and `target` are the same set). Both sets have
    /// the fields `x` (Vec) and `h` (Real).
    pub fn build(
        &mut self,
        backend: &mut dyn Backend,
        query: &ParticleSet,
        target: &ParticleSet,
        cells: &CellStructure,
    ) -> Result<NeighborBuffers, RuntimeError> {
        let n = query.len();
        self.particles = n;
        let counts = self.counts.ensure(backend, ElemType::U32, n)?;
        let offsets = self.offsets.ensure(backend, ElemType::U32, n + 1)?;
        let dummy_offsets = self.dummy_offsets.ensure(backend, ElemType::U32, 1)?;
        let dummy_list = self.dummy_list.ensure(backend, ElemType::U32, 1)?;
        let grid = match cells.grid() {
            Some(g) if n > 0 && cells.particles() > 0 => g,
            _ => {
                // Nobody has neighbours: offsets all zero.
                backend.fill(offsets, adasph_runtime::ParamValue::U32(0))?;
                self.pairs = 0;
                let list = self.list.ensure(backend, ElemType::U32, 1)?;
                return Ok(NeighborBuffers { offsets, list });
            }
        };
        let missing = |name: &str| RuntimeError::NoSuchField {
            set: target.name().to_string(),
            field: name.to_string(),
        };
        let target_x = target.buffer("x").ok_or_else(|| missing("x"))?;
        let target_h = target.buffer("h").ok_or_else(|| missing("h"))?;
        let launch = |write: bool, offsets, list| {
            KernelLaunch::new(&neighbor_pass, query)
                .buffer("target_x", target_x)
                .buffer("target_h", target_h)
                .buffer("cell_begin", cells.cell_begin.get())
                .buffer("cell_key", cells.cell_key.get())
                .buffer("cell_hash_sorted", cells.cell_hash_sorted())
                .buffer("cell_by_hash", cells.cell_by_hash.get())
                .buffer("bucket_begin", cells.bucket_begin.get())
                .buffer("offsets", offsets)
                .vec("origin", grid.origin)
                .real("cell_size", grid.cell_size)
                .vec("grid_max", grid.grid_max)
                .u32("shift", cells.hash_shift())
                .u32("cells", cells.cells() as u32)
                .u32("write_list", write as u32)
                .buffer("count", counts)
                .buffer("list", list)
        };
        launch(false, dummy_offsets, dummy_list).run(backend)?;
        let pairs = backend.exclusive_scan(counts, offsets, n)? as usize;
        self.pairs = pairs;
        let list = self.list.ensure(backend, ElemType::U32, pairs)?;
        launch(true, offsets, list).run(backend)?;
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
            &mut self.counts,
            &mut self.offsets,
            &mut self.list,
            &mut self.dummy_offsets,
            &mut self.dummy_list,
        ] {
            s.release(backend);
        }
    }
}
