//! A host-side uniform grid of points (hash map from cell to point indices) for the few
//! host computations that need nearby points: the picture's particle size and the
//! validation's spray filter. The solvers' neighbour search is the DSL one.

use std::collections::HashMap;

pub struct PointGrid {
    dim: usize,
    origin: [f64; 3],
    cell: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl PointGrid {
    /// `points` (`dim` coordinates each, in order) binned into cells of size `cell` from
    /// `origin`.
    pub fn new<'a>(points: impl IntoIterator<Item = &'a [f64]>, dim: usize, origin: [f64; 3], cell: f64) -> Self {
        let mut grid = PointGrid {
            dim,
            origin,
            cell,
            cells: HashMap::new(),
        };
        for (i, p) in points.into_iter().enumerate() {
            let key = grid.key(p);
            grid.cells.entry(key).or_default().push(i);
        }
        grid
    }

    fn key(&self, p: &[f64]) -> [i64; 3] {
        std::array::from_fn(|k| {
            if k < self.dim {
                ((p[k] - self.origin[k]) / self.cell).floor() as i64
            } else {
                0
            }
        })
    }

    /// Every point index in the 3^dim cells around `p`'s cell: all points closer to `p` than
    /// one cell size, and some farther.
    pub fn for_each_near(&self, p: &[f64], mut f: impl FnMut(usize)) {
        let c = self.key(p);
        let zr: i64 = if self.dim == 3 { 1 } else { 0 };
        for dz in -zr..=zr {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(list) = self.cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        list.iter().for_each(|&j| f(j));
                    }
                }
            }
        }
    }
}
