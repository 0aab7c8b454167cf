//! The occupied cells of every level over the particles sorted by finest Morton key
//! (Winchenbach & Kolb 2019, sec. 4): since the level-l key is the finest key shifted right
//! by d l, a level-l cell is a run of equal shifted keys. All levels are marked in one
//! launch over `levels x n` entries (level l, particle p at l n + p) and ranked by one scan,
//! so the cells come out ordered by (level, key) without any per-level read-back.

use super::level_grid::{level_coordinate, level_grid_max};
use crate::neighbors::cell_structure::cell_hash;
use crate::neighbors::grid::morton_key;
use adasph_runtime::{func, kernel};

/// The bucket of a level's cell in the one hash table of all levels: the level offsets the
/// key (an odd multiplier), so equal keys of different levels spread apart.
#[func]
pub fn level_cell_hash(key: u32, level: u32, shift: u32) -> u32 {
    cell_hash(key + level * 1663821227u32, shift)
}

/// Entry l n + p: 1 where particle p starts a run of equal level-l keys.
#[kernel]
pub fn mark_level_runs(key: Array<u32>, particles: Param<u32>, run_start: Out<u32>) {
    let level = i / particles;
    let p = i - level * particles;
    let shift = level * DIM;
    let mut start = 1u32;
    if p > 0 {
        if (key[p - 1u32] >> shift) == (key[p] >> shift) {
            start = 0u32;
        }
    }
    run_start[i] = start;
}

/// Cell c (all levels, by level then key) holds the particles `cell_begin[c] .. cell_end[c]`;
/// its key is the level's (shifted) key.
#[kernel]
pub fn write_level_cells(
    key: Array<u32>,
    run_start: Array<u32>,
    run_rank: Array<u32>,
    particles: Param<u32>,
    cell_begin: Scatter<u32>,
    cell_end: Scatter<u32>,
    cell_key: Scatter<u32>,
    cell_level: Scatter<u32>,
) {
    let level = i / particles;
    let p = i - level * particles;
    let cell = run_rank[i] + run_start[i] - 1u32;
    if run_start[i] == 1u32 {
        cell_begin[cell] = p;
        cell_key[cell] = key[p] >> (level * DIM);
        cell_level[cell] = level;
    }
    if p + 1u32 == particles {
        cell_end[cell] = p + 1u32;
    } else if run_start[i + 1u32] == 1u32 {
        cell_end[cell] = p + 1u32;
    }
}

/// Each particle's cell at its own level, and a mark on that cell: only cells that hold a
/// particle of their own level are ever searched from, so only they get neighbour cells.
#[kernel]
pub fn own_level_cells(
    level: Array<u32>,
    run_start: Array<u32>,
    run_rank: Array<u32>,
    particles: Param<u32>,
    own_cell: Out<u32>,
    searched: Scatter<u32>,
) {
    let k = level[i] * particles + i;
    let cell = run_rank[k] + run_start[k] - 1u32;
    own_cell[i] = cell;
    // Every writer stores the same value.
    searched[cell] = 1u32;
}

/// The bucket of every occupied cell.
#[kernel]
pub fn hash_level_cells(cell_key: Array<u32>, cell_level: Array<u32>, shift: Param<u32>, hash: Out<u32>) {
    hash[i] = level_cell_hash(cell_key[i], cell_level[i], shift);
}

/// For each searched cell c of level l, the occupied level-l cells around it:
/// `around[3^d c + k]` is the cell at offset k (x fastest, offsets -1, 0, 1), or `cells` where
/// that cell is empty or outside the grid. Its first particle stands for all of its particles
/// (they share its clamped coordinates). Along an axis whose bit is set in `wrap` (periodic)
/// the offsets wrap around the level's grid.
#[kernel]
pub fn level_neighbor_cells(
    x: Array<Vec>,
    cell_begin: Array<u32>,
    cell_key: Array<u32>,
    cell_level: Array<u32>,
    searched: Array<u32>,
    cell_hash_sorted: Array<u32>,
    cell_by_hash: Array<u32>,
    bucket_begin: Array<u32>,
    origin: Param<Vec>,
    cell_size: Param<Vec>,
    grid_max: Param<Vec>,
    wrap: Param<u32>,
    shift: Param<u32>,
    cells: Param<u32>,
    around: Scatter<u32>,
) {
    if searched[i] == 1u32 {
        let level = cell_level[i];
        let p = x[cell_begin[i]];
        let cx = level_coordinate(p, origin, cell_size, grid_max, 0u32, level);
        let cy = level_coordinate(p, origin, cell_size, grid_max, 1u32, level);
        let cz = level_coordinate(p, origin, cell_size, grid_max, 2u32, level);
        let gx = level_grid_max(grid_max, 0u32, level);
        let gy = level_grid_max(grid_max, 1u32, level);
        let gz = level_grid_max(grid_max, 2u32, level);
        let stride = select(DIM == 2, 9u32, 27u32);
        for c in 0..stride {
            let mut nx = cx + to_i32(c % 3u32) - 1;
            let mut ny = cy + to_i32((c / 3u32) % 3u32) - 1;
            let mut nz = select(DIM == 2, cz, cz + to_i32(c / 9u32) - 1);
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
            if nx >= 0 && ny >= 0 && nz >= 0 && nx <= gx && ny <= gy && nz <= gz {
                let key: u32 = morton_key(to_u32(nx), to_u32(ny), to_u32(nz));
                let bucket: u32 = level_cell_hash(key, level, shift);
                let first = bucket_begin[bucket];
                if first != 4294967295u32 {
                    for k in first..cells {
                        if cell_hash_sorted[k] != bucket {
                            break;
                        }
                        let candidate = cell_by_hash[k];
                        if cell_key[candidate] == key && cell_level[candidate] == level {
                            cell = candidate;
                            break;
                        }
                    }
                }
            }
            around[i * stride + c] = cell;
        }
    }
}

/// 1 for a cell that shares its bucket with another cell (the hash-sorted buckets).
#[kernel(reduce = sum)]
pub fn colliding_cells(hash: Array<u32>) -> u32 {
    let mut shared = 0u32;
    if i > 0 {
        if hash[i - 1u32] == hash[i] {
            shared = 1u32;
        }
    }
    if i + 1u32 < particle_count() {
        if hash[i + 1u32] == hash[i] {
            shared = 1u32;
        }
    }
    shared
}

/// The entries equal to `value` (particles or cells of one level).
#[kernel(reduce = sum)]
pub fn entries_equal(values: Array<u32>, value: Param<u32>) -> u32 {
    select(values[i] == value, 1u32, 0u32)
}
