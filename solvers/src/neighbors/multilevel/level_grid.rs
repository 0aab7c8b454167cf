//! The nested grids of the multi-level structure (Winchenbach & Kolb 2019, sec. 4): level l
//! has cells of size c_l = c_0 2^l, and its cell coordinates are the finest ones shifted
//! right by l, so its Morton key is the finest key shifted right by d l and a level-l cell
//! is a contiguous range of the particles sorted by finest key.

use crate::neighbors::grid::{CellGrid, GridError, bits_per_axis, cell_coordinate};
use adasph_runtime::{func, kernel};

/// Levels at most: 2^7 = 128 between the finest and the coarsest cell covers any spread of
/// support an adaptive scene uses; beyond it the finest cells grow (still exact, slower).
pub const MAX_LEVELS: u32 = 8;

/// The level of each particle: the first whose cells cover its support, c_l >= h_i (WK19:
/// each particle searches the cells of its own resolution), the coarsest if none does.
#[kernel]
pub fn particle_levels(h: Field<Real>, base_cell: Param<Real>, levels: Param<u32>, level: Out<u32>) {
    let mut l = 0u32;
    for k in 1..levels {
        // c_{k-1} = c_0 2^(k-1) is exact in floating point, so the level is exact too.
        if base_cell * to_real(1u32 << (k - 1u32)) < h[i] {
            l += 1u32;
        }
    }
    level[i] = l;
}

/// The coordinate along `axis` of the level-`level` cell of `p`: the clamped finest
/// coordinate shifted right by `level` (so all levels nest exactly, whatever the rounding).
#[func]
pub fn level_coordinate(p: Vec, origin: Vec, cell_size: Vec, grid_max: Vec, axis: u32, level: u32) -> i32 {
    to_i32(cell_coordinate(p, origin, cell_size, grid_max, axis) >> level)
}

/// The largest cell coordinate along `axis` at `level`.
#[func]
pub fn level_grid_max(grid_max: Vec, axis: u32, level: u32) -> i32 {
    to_i32(to_u32(component(grid_max, axis)) >> level)
}

/// The levels over a domain: the finest grid, its cell size c_0 and the number of levels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelGrid {
    pub dim: u32,
    pub origin: [f64; 3],
    /// c_0: the finest cells' size along a non-periodic axis (at least the smallest support
    /// where the key bits allow; the coarsest level's c_0 2^(levels - 1) >= the largest).
    pub base_cell: f64,
    /// Levels built, 1 ..= [`MAX_LEVELS`].
    pub levels: u32,
    /// The finest cells' width per axis (a periodic axis tiles its period exactly, with a
    /// multiple of 2^(levels - 1) cells so that every level tiles it).
    pub cell_extent: [f64; 3],
    /// The largest finest cell coordinate per axis; level l's is this shifted right by l.
    pub grid_max: [f64; 3],
    /// The period per axis, 0 where the axis is not periodic.
    pub period: [f64; 3],
}

impl LevelGrid {
    /// Levels for supports in `[h_min, h_max]` over `[lo, hi]`, at most `max_levels`.
    /// c_0 = h_max / 2^(levels - 1) with the most levels such that c_0 >= h_min: the
    /// coarsest cell is exactly h_max, as the single-level grid's.
    pub fn new(
        dim: u32,
        lo: [f64; 3],
        hi: [f64; 3],
        h_min: f64,
        h_max: f64,
        periodic: [bool; 3],
        max_levels: u32,
    ) -> Result<LevelGrid, GridError> {
        for h in [h_min, h_max] {
            if !(h.is_finite() && h > 0.0) {
                return Err(GridError::BadSupport(h));
            }
        }
        let axes = dim as usize;
        let mut extent = 0.0f64;
        for k in 0..axes {
            let e = hi[k] - lo[k];
            if !(e.is_finite() && e > 0.0) {
                return Err(GridError::BadDomain {
                    axis: k,
                    lo: lo[k],
                    hi: hi[k],
                });
            }
            extent = extent.max(e);
        }
        let per_axis = (1u64 << bits_per_axis(dim)) as f64;
        // The finest cells may not be smaller than the key bits allow.
        let smallest_cell = extent / per_axis * (1.0 + 1e-6);
        let max_levels = max_levels.clamp(1, MAX_LEVELS);
        let mut levels = 1u32;
        while levels < max_levels && h_max / f64::from(1u32 << levels) >= h_min.max(smallest_cell) {
            levels += 1;
        }
        let base_cell = if levels == 1 {
            h_max.max(smallest_cell)
        } else {
            h_max / f64::from(1u32 << (levels - 1))
        };
        let coarsest_scale = f64::from(1u32 << (levels - 1));
        let mut grid_max = [0.0; 3];
        let mut cell_extent = [base_cell; 3];
        let mut period = [0.0; 3];
        for k in 0..axes {
            let length = hi[k] - lo[k];
            if periodic[k] {
                let coarse = (length / (base_cell * coarsest_scale))
                    .floor()
                    .min(per_axis / coarsest_scale);
                if coarse < 3.0 {
                    return Err(GridError::PeriodTooShort {
                        axis: k,
                        period: length,
                        support: h_max,
                    });
                }
                let cells = coarse * coarsest_scale;
                cell_extent[k] = length / cells;
                grid_max[k] = cells - 1.0;
                period[k] = length;
            } else {
                grid_max[k] = (length / base_cell).ceil().clamp(1.0, per_axis) - 1.0;
            }
        }
        Ok(LevelGrid {
            dim,
            origin: lo,
            base_cell,
            levels,
            cell_extent,
            grid_max,
            period,
        })
    }

    /// c_l, the cell size of `level` (along a non-periodic axis).
    pub fn cell_size(&self, level: u32) -> f64 {
        self.base_cell * f64::from(1u32 << level)
    }

    /// The level of a particle of support `h` (as `particle_levels`).
    pub fn level_of(&self, h: f64) -> u32 {
        (1..self.levels).filter(|&k| self.cell_size(k - 1) < h).count() as u32
    }

    /// Bits of the finest Morton key.
    pub fn key_bits(&self) -> u32 {
        bits_per_axis(self.dim) * self.dim
    }

    /// Level `level` as a single-level grid (its keys are the finest shifted by d level).
    pub fn level(&self, level: u32) -> CellGrid {
        let scale = f64::from(1u32 << level);
        let mut cell_extent = self.cell_extent;
        let mut grid_max = self.grid_max;
        for k in 0..3 {
            cell_extent[k] *= scale;
            grid_max[k] = ((grid_max[k] as u32) >> level) as f64;
        }
        CellGrid {
            dim: self.dim,
            origin: self.origin,
            cell_size: self.cell_size(level),
            cell_extent,
            grid_max,
            period: self.period,
        }
    }

    /// The axes that wrap around, one bit each.
    pub fn wrap_mask(&self) -> u32 {
        (0..3).filter(|&k| self.period[k] > 0.0).map(|k| 1u32 << k).sum()
    }
}
