//! The uniform cell grid under the neighbour search: cell coordinates, Morton (Z-order)
//! keys (Winchenbach & Kolb 2019, sec. 4; Green 2008 for the uniform grid) and the support
//! reduction that sizes the cells.

use adasph_runtime::{func, kernel};

/// Spread the low 16 bits of `v` to the even bits (2-D Morton interleave).
#[func]
pub fn spread_bits_2(v: u32) -> u32 {
    let mut x = v & 0x0000ffffu32;
    x = (x | (x << 8)) & 0x00ff00ff;
    x = (x | (x << 4)) & 0x0f0f0f0f;
    x = (x | (x << 2)) & 0x33333333;
    x = (x | (x << 1)) & 0x55555555;
    x
}

/// Spread the low 10 bits of `v` to every third bit (3-D Morton interleave).
#[func]
pub fn spread_bits_3(v: u32) -> u32 {
    let mut x = v & 0x000003ffu32;
    x = (x | (x << 16)) & 0x030000ff;
    x = (x | (x << 8)) & 0x0300f00f;
    x = (x | (x << 4)) & 0x030c30c3;
    x = (x | (x << 2)) & 0x09249249;
    x
}

/// The Morton key of integer cell coordinates (`cz` is ignored in 2-D).
#[func]
pub fn morton_key(cx: u32, cy: u32, cz: u32) -> u32 {
    let mut key = spread_bits_3(cx) | (spread_bits_3(cy) << 1) | (spread_bits_3(cz) << 2);
    if DIM == 2 {
        key = spread_bits_2(cx) | (spread_bits_2(cy) << 1);
    }
    key
}

/// The cell coordinate of `p` along `axis`, clamped into the grid. Clamping is 1-Lipschitz,
/// so two points within one cell width stay in the same or adjacent cells: particles outside
/// the domain keep exact neighbour sets (their cells are merely crowded). `cell_size` holds
/// the cell width per axis (a periodic axis tiles its period exactly).
#[func]
pub fn cell_coordinate(p: Vec, origin: Vec, cell_size: Vec, grid_max: Vec, axis: u32) -> u32 {
    let c = floor((component(p, axis) - component(origin, axis)) / component(cell_size, axis));
    to_u32(clamp(c, 0.0, component(grid_max, axis)))
}

/// The position of cell (cx, cy, cz) in a table of every cell of the grid, x fastest.
#[func]
pub fn dense_index(cx: u32, cy: u32, cz: u32, grid_max: Vec) -> u32 {
    let nx = to_u32(component(grid_max, 0u32)) + 1u32;
    let ny = to_u32(component(grid_max, 1u32)) + 1u32;
    cx + nx * (cy + ny * cz)
}

/// The Morton key of the cell holding each particle.
#[kernel]
pub fn cell_keys(x: Field<Vec>, origin: Param<Vec>, cell_size: Param<Vec>, grid_max: Param<Vec>, key: Out<u32>) {
    let cx = cell_coordinate(x[i], origin, cell_size, grid_max, 0u32);
    let cy = cell_coordinate(x[i], origin, cell_size, grid_max, 1u32);
    let cz = cell_coordinate(x[i], origin, cell_size, grid_max, 2u32);
    key[i] = morton_key(cx, cy, cz);
}

/// The largest support radius: the cell size of a single-level grid.
#[kernel(reduce = max)]
pub fn max_support(h: Field<Real>) -> Real {
    h[i]
}

/// The smallest support radius: with the largest it fixes the levels of the multi-level
/// search, and `NeighborList::build` tests whether every support is the same.
#[kernel(reduce = min)]
pub fn smallest_support(h: Field<Real>) -> Real {
    h[i]
}

/// Bits per axis of the Morton key: 3 x 10 = 30 bits in 3-D, 2 x 16 = 32 bits in 2-D.
pub fn bits_per_axis(dim: u32) -> u32 {
    if dim == 2 { 16 } else { 10 }
}

/// A uniform grid over the scene's domain with cells at least one support radius wide.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellGrid {
    pub dim: u32,
    pub origin: [f64; 3],
    /// The width of the cells of a non-periodic axis (at least the largest support).
    pub cell_size: f64,
    /// The cell width per axis: `cell_size`, except along a periodic axis, whose period the
    /// cells tile exactly (a whole number of cells, each at least `cell_size` wide).
    pub cell_extent: [f64; 3],
    /// The largest cell coordinate per axis (cells per axis - 1); 0 for the unused axis.
    pub grid_max: [f64; 3],
    /// The period per axis (`hi - lo` of a periodic axis), 0 where the axis is not periodic.
    pub period: [f64; 3],
}

impl CellGrid {
    /// The grid for support radii up to `h_max` over `[lo, hi]`. Cells grow beyond `h_max`
    /// when the domain would need more cells per axis than the key holds.
    pub fn new(dim: u32, lo: [f64; 3], hi: [f64; 3], h_max: f64) -> Result<CellGrid, GridError> {
        Self::periodic(dim, lo, hi, h_max, [false; 3])
    }

    /// As [`CellGrid::new`], with the axes flagged in `periodic` wrapping around: the cells
    /// of such an axis tile `[lo, hi)` exactly and the cells at its two ends are neighbours.
    /// A periodic axis needs at least 3 cells (3 `h_max`): with fewer, the cells on either
    /// side of a cell would be the same cell and a pair would be listed twice.
    pub fn periodic(
        dim: u32,
        lo: [f64; 3],
        hi: [f64; 3],
        h_max: f64,
        periodic: [bool; 3],
    ) -> Result<CellGrid, GridError> {
        if !(h_max.is_finite() && h_max > 0.0) {
            return Err(GridError::BadSupport(h_max));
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
        let cell_size = h_max.max(extent / per_axis * (1.0 + 1e-6));
        let mut grid_max = [0.0; 3];
        let mut cell_extent = [cell_size; 3];
        let mut period = [0.0; 3];
        for k in 0..axes {
            let length = hi[k] - lo[k];
            if periodic[k] {
                let cells = (length / cell_size).floor().min(per_axis);
                if cells < 3.0 {
                    return Err(GridError::PeriodTooShort {
                        axis: k,
                        period: length,
                        support: h_max,
                    });
                }
                cell_extent[k] = length / cells;
                grid_max[k] = cells - 1.0;
                period[k] = length;
            } else {
                let cells = (length / cell_size).ceil().clamp(1.0, per_axis);
                grid_max[k] = cells - 1.0;
            }
        }
        Ok(CellGrid {
            dim,
            origin: lo,
            cell_size,
            cell_extent,
            grid_max,
            period,
        })
    }

    /// Whether a kernel given the parameters of `self` and of `other` (`origin`,
    /// `cell_extent`, `grid_max`, `period`) in `f32` (`in_f32`) or `f64` puts every point
    /// in the same cell: the two grids are one on the device. Supports summed in f32 differ
    /// from the f64 values a scene gives in the last digits, which f32 does not see.
    pub fn same_on_device(&self, other: &CellGrid, in_f32: bool) -> bool {
        let same = |a: &[f64; 3], b: &[f64; 3]| {
            (0..3).all(|k| {
                if in_f32 {
                    a[k] as f32 == b[k] as f32
                } else {
                    a[k] == b[k]
                }
            })
        };
        self.dim == other.dim
            && same(&self.origin, &other.origin)
            && same(&self.cell_extent, &other.cell_extent)
            && same(&self.grid_max, &other.grid_max)
            && same(&self.period, &other.period)
    }

    /// Bits of the Morton key in use.
    pub fn key_bits(&self) -> u32 {
        bits_per_axis(self.dim) * self.dim
    }

    /// Cells of the grid (occupied or not).
    pub fn cell_count(&self) -> usize {
        (0..self.dim as usize).map(|k| self.grid_max[k] as usize + 1).product()
    }

    /// The axes that wrap around, one bit each (bit k: axis k), for `neighbor_cells`.
    pub fn wrap_mask(&self) -> u32 {
        (0..3).filter(|&k| self.period[k] > 0.0).map(|k| 1u32 << k).sum()
    }

    /// The host-side cell coordinates of a point (the same clamping as the kernels).
    pub fn cell_of(&self, p: &[f64]) -> [u32; 3] {
        let mut c = [0u32; 3];
        for k in 0..self.dim as usize {
            let v = ((p[k] - self.origin[k]) / self.cell_extent[k]).floor();
            c[k] = v.clamp(0.0, self.grid_max[k]) as u32;
        }
        c
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("the largest support radius is {0}; it must be positive and finite")]
    BadSupport(f64),
    #[error("the domain is empty along axis {axis}: [{lo}, {hi}]")]
    BadDomain { axis: usize, lo: f64, hi: f64 },
    #[error(
        "periodic axis {axis}: the period {period} is shorter than 3 support radii (3 x {support}); a periodic axis needs at least 3 cells"
    )]
    PeriodTooShort { axis: usize, period: f64, support: f64 },
}
