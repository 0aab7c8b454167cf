//! Graded initial sampling: an adaptive scene starts with its particles at the sizes the
//! sizing function asks for, instead of on one lattice that the adaptation must first merge
//! or split. A block's finest lattice is merged in aligned cells of 2^l x 2^l (x 2^l)
//! lattice points: a cell becomes one particle at their centroid, with their summed mass
//! 2^(l d) m_f and the support 2^l h_f, when that mass is at most the target at the cell's
//! point closest to a free face; otherwise it is divided into 2^d cells. So every particle
//! starts at lambda <= 1, in the middle of the keep band: accepting up to the split threshold
//! (lambda = 2) put coarse particles at the edge of it, and the first small change of their
//! surface distance split 32 of them at once in the Martin & Moyce column, which diverged
//! three steps later.
//! Each level is thus a lattice of its own spacing at the rest density (the lattice mass is
//! scale-invariant for h proportional to the spacing), and the children of a cell hold
//! exactly its mass.
//!
//! A block face is free unless what lies just outside it is a wall or another block; the
//! distance of a lattice point to a free face counts from the block's outermost layer, as the
//! run's surface distance does (its surface particles are that layer).

use super::sizing::SurfaceDistanceSizing;
use adasph_runtime::scene::{FluidBlock, Scene};
use adasph_runtime::{SVec, SdfScene};

/// Particles of a graded sampling, `dimension` values per vector.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GradedSampling {
    pub positions: Vec<f64>,
    pub velocities: Vec<f64>,
    pub masses: Vec<f64>,
    pub supports: Vec<f64>,
}

impl GradedSampling {
    pub fn len(&self) -> usize {
        self.masses.len()
    }
    pub fn is_empty(&self) -> bool {
        self.masses.is_empty()
    }
}

/// One block face: the lattice axis and whether it is the face at the block's max side.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Face {
    axis: usize,
    max_side: bool,
}

/// Samples every fluid block of `scene` (at its finest `particle_spacing`) graded by
/// `sizing`; `open(p)` tells whether the point p (three components) is open to the air: not
/// in a wall and not in a fluid block. The blocks' `jitter` does not apply.
pub fn graded_sampling(
    scene: &Scene,
    sizing: &SurfaceDistanceSizing,
    open: &dyn Fn([f64; 3]) -> bool,
) -> GradedSampling {
    let dim = if scene.dimension == 2 { 2 } else { 3 };
    // The coarsest level whose spacing 2^l s_f stays within alpha^(1/d) s_f.
    let levels = (sizing.spacing_ratio_max.max(1.0).log2() + 1e-9).floor() as u32;
    let mut out = GradedSampling::default();
    for block in &scene.fluid {
        let lattice = scene.block_lattice(block);
        if lattice[..dim].iter().any(|l| l.0 == 0) {
            continue;
        }
        let faces = free_faces(scene, block, dim, open);
        let sampler = BlockSampler {
            block,
            lattice,
            dim,
            faces,
            spacing: scene.particle_spacing,
            sizing,
        };
        let top = 1u64 << levels;
        let cells: [u64; 3] = std::array::from_fn(|k| if k < dim { lattice[k].0.div_ceil(top) } else { 1 });
        for cz in 0..cells[2] {
            for cy in 0..cells[1] {
                for cx in 0..cells[0] {
                    sampler.cell(levels, [cx * top, cy * top, cz * top], &mut out);
                }
            }
        }
    }
    out
}

/// The faces of `block` with open space just outside: probed at 3^(d-1) points across the
/// face, one finest spacing outside it. A face partly against a wall counts as free (finer
/// particles there, never coarser than asked for).
fn free_faces(scene: &Scene, block: &FluidBlock, dim: usize, open: &dyn Fn([f64; 3]) -> bool) -> Vec<Face> {
    let s = scene.particle_spacing;
    let mut faces = Vec::new();
    for axis in 0..dim {
        for max_side in [false, true] {
            let others: Vec<usize> = (0..dim).filter(|&k| k != axis).collect();
            let probes = 3usize.pow(others.len() as u32);
            let free = (0..probes).any(|p| {
                let mut point = [0.0; 3];
                point[axis] = if max_side {
                    block.max[axis] + s
                } else {
                    block.min[axis] - s
                };
                let mut code = p;
                for &k in &others {
                    let f = [0.25, 0.5, 0.75][code % 3];
                    code /= 3;
                    point[k] = block.min[k] + f * (block.max[k] - block.min[k]);
                }
                open(point)
            });
            if free {
                faces.push(Face { axis, max_side });
            }
        }
    }
    faces
}

struct BlockSampler<'a> {
    block: &'a FluidBlock,
    lattice: [(u64, f64); 3],
    dim: usize,
    faces: Vec<Face>,
    spacing: f64,
    sizing: &'a SurfaceDistanceSizing,
}

impl BlockSampler<'_> {
    /// The cell of level `level` whose first lattice index is `first`: one particle, or its
    /// 2^d sub-cells.
    fn cell(&self, level: u32, first: [u64; 3], out: &mut GradedSampling) {
        let width = 1u64 << level;
        let count = |k: usize| if k < self.dim { self.lattice[k].0 } else { 1 };
        if (0..self.dim).any(|k| first[k] >= count(k)) {
            return;
        }
        let inside = (0..self.dim).all(|k| first[k] + width <= count(k));
        let mass = self.sizing.finest_mass * (width as f64).powi(self.dim as i32);
        let last: [u64; 3] = std::array::from_fn(|k| (first[k] + width).min(count(k)) - 1);
        if level == 0 || (inside && mass <= self.sizing.target_mass_at(self.distance(first, last), self.dim as u32)) {
            let s = self.spacing;
            for (k, &index) in first.iter().enumerate().take(self.dim) {
                let centre = index as f64 + 0.5 * (width - 1) as f64 + self.lattice[k].1;
                out.positions.push(self.block.min[k] + centre * s);
                out.velocities.push(self.block.velocity[k]);
            }
            out.masses.push(mass);
            out.supports.push(self.sizing.finest_support * width as f64);
            return;
        }
        let half = width / 2;
        let z_children = if self.dim == 3 { 2 } else { 1 };
        for cz in 0..z_children {
            for cy in 0..2 {
                for cx in 0..2 {
                    let sub = [first[0] + cx * half, first[1] + cy * half, first[2] + cz * half];
                    self.cell(level - 1, sub, out);
                }
            }
        }
    }

    /// The smallest distance from the cell's lattice points (indices `first..=last`) to a free
    /// face, counted from the outermost layer; infinite without free faces.
    fn distance(&self, first: [u64; 3], last: [u64; 3]) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let layers = if f.max_side {
                    self.lattice[f.axis].0 - 1 - last[f.axis]
                } else {
                    first[f.axis]
                };
                layers as f64 * self.spacing
            })
            .fold(f64::INFINITY, f64::min)
    }
}

/// Whether the point `p` of `scene` is open to the air: after wrapping periodic axes into the
/// domain, neither in a fluid block nor in a wall of `sdf` (the scene's geometry, meshes
/// included).
pub fn open_to_air(scene: &Scene, sdf: &SdfScene, p: [f64; 3]) -> bool {
    let dim = if scene.dimension == 2 { 2 } else { 3 };
    let mut q = p;
    for (k, c) in q.iter_mut().enumerate().take(dim) {
        if scene.periodic[k] {
            let (lo, hi) = (scene.domain.min[k], scene.domain.max[k]);
            *c = lo + (*c - lo).rem_euclid(hi - lo);
        }
    }
    let in_fluid = scene
        .fluid
        .iter()
        .any(|b| (0..dim).all(|k| q[k] >= b.min[k] && q[k] <= b.max[k]));
    let in_wall = if dim == 2 {
        sdf.distance(SVec::<f64, 2>([q[0], q[1]])) < 0.0
    } else {
        sdf.distance(SVec::<f64, 3>(q)) < 0.0
    };
    !in_fluid && !in_wall
}
