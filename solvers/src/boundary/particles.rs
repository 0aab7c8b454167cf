//! Particle boundaries (Akinci et al. 2012): layers of boundary particles b a support thick
//! behind the solid surfaces, each with the pseudo-mass Psi_b = rho0 V_b (Akinci's volume
//! V_b = 1 / sum_k W_bk, eq. 4, capped at the lattice volume; see `boundary_volume`). A fluid
//! particle sees rho_b,i = sum_b Psi_b W_ib and g_b,i = sum_b Psi_b grad W_ib.

use super::{BoundaryModel, mesh_sampling, sampling};
use crate::neighbors::cell_structure::Scratch;
use crate::neighbors::neighbor_list::around_cells;
use crate::neighbors::{CellGrid, CellStructure, NeighborList};
use adasph_runtime::{
    Backend, ElemType, FieldPlan, HostData, KernelLaunch, KernelMeta, ParticleSet, RuntimeError, SdfPrimitive,
    TriangleMesh, kernel,
};

/// Psi_b = rho0 V_b with Akinci's V_b = 1 / sum_k W(x_b - x_k, h_bk) over the boundary's own
/// neighbours (eq. 4), at most the lattice volume (`max_psi` = rho0 V_lattice). In a wall
/// a support thick, every particle's own sum misses the fluid side or the outside, so the
/// Akinci volume exceeds the lattice one (twice it on a flat face) and would over-count the
/// wall; only where the sampling is denser than the lattice (curved layers) is it smaller.
#[kernel]
pub fn boundary_volume(x: Field<Vec>, h: Field<Real>, rho0: Param<Real>, max_psi: Param<Real>, psi: Out<Real>) {
    let mut sum = 0.0;
    for k in neighbors() {
        sum += w(x[i] - x[k], 0.5 * (h[i] + h[k]));
    }
    psi[i] = min(rho0 / sum, max_psi);
}

/// The boundary's density contribution and gradient sum at every fluid particle, straight
/// from the boundary's cell structure: `around` holds, for each fluid particle, the occupied
/// boundary cells around it (`neighbor_cells`), so no fluid-boundary list is built. Only
/// pairs within the support are summed, in cell order: the sums of a list would be the same.
#[kernel]
pub fn particle_boundary_terms(
    x: Field<Vec>,
    h: Field<Real>,
    boundary_x: Array<Vec>,
    boundary_h: Array<Real>,
    boundary_psi: Array<Real>,
    cell_begin: Array<u32>,
    around: Array<u32>,
    cells: Param<u32>,
    boundary_density: Out<Real>,
    boundary_gradient: Out<Vec>,
) {
    let mut density = 0.0;
    let mut gradient = vec_zero();
    let stride = select(DIM == 2, 9u32, 27u32);
    for c in 0..stride {
        let cell = around[i * stride + c];
        if cell == cells {
            continue;
        }
        for b in cell_begin[cell]..cell_begin[cell + 1] {
            let r = x[i] - boundary_x[b];
            let hib = 0.5 * (h[i] + boundary_h[b]);
            if dot(r, r) < hib * hib {
                density += boundary_psi[b] * w(r, hib);
                gradient += boundary_psi[b] * grad_w(r, hib);
            }
        }
    }
    boundary_density[i] = density;
    boundary_gradient[i] = gradient;
}

/// Boundary particles sampled on the scene's primitives and their cell structure (built
/// once: the boundary is static).
pub struct ParticleBoundary {
    set: ParticleSet,
    cells: CellStructure,
    /// The boundary cells around each fluid particle.
    around: Scratch,
}

impl ParticleBoundary {
    /// Sample `primitives` and `meshes` at `spacing` (the fluid's), give each particle the
    /// support `h`, sort them and compute their volumes. The boundary is static: this runs once.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        backend: &mut dyn Backend,
        primitives: &[SdfPrimitive],
        meshes: &[TriangleMesh],
        dim: u32,
        lo: [f64; 3],
        hi: [f64; 3],
        spacing: f64,
        h: f64,
        rho0: f64,
    ) -> Result<Self, RuntimeError> {
        // Walls as thick as the support (ceil(h / spacing) layers): Akinci et al. 2012 use one
        // layer, whose volumes V_b = 1 / sum_k W_bk stand in for the missing layers only
        // roughly; with h = 3 dx a fluid lattice next to one layer started 2.5 % compressed
        // on average (7.5 % at most) and the 3-D column was blown apart in its first steps.
        // With the capped volumes of a full support of layers it starts at the rest density.
        let layers = ((h / spacing - 1e-9).ceil() as usize).max(1);
        let max_psi = crate::simulation::lattice_mass(backend.sph_kernel(), dim, spacing, h, rho0);
        let mut positions = sampling::sample_surfaces(primitives, spacing, layers, dim, lo, hi);
        // Meshes: one layer on the surface (see docs/solvers.md, known limits).
        positions.extend(mesh_sampling::sample_meshes(meshes, spacing, lo, hi));
        let n = positions.len() / dim as usize;
        let mut plan = FieldPlan::new("boundary");
        plan.initialise("x", ElemType::Vec)?;
        plan.initialise("h", ElemType::Real)?;
        plan.add_module("particle boundary", &[&boundary_volume])?;
        plan.validate()?;
        let mut set = ParticleSet::allocate(backend, &plan, n)?;
        set.upload(backend, "x", &HostData::Vec(positions))?;
        set.upload(backend, "h", &HostData::Real(vec![h; n]))?;
        let margin = 2.0 * h + layers as f64 * spacing;
        let grid_lo = std::array::from_fn(|k| lo[k] - margin);
        let grid_hi = std::array::from_fn(|k| hi[k] + margin);
        let grid = CellGrid::new(dim, grid_lo, grid_hi, h).map_err(|e| {
            RuntimeError::Backend(adasph_runtime::BackendError::Unsupported(format!("boundary grid: {e}")))
        })?;
        let mut cells = CellStructure::new();
        cells.build(backend, &mut set, grid)?;
        let mut own = NeighborList::new();
        let nb = own.build(backend, &set, &cells)?;
        KernelLaunch::new(&boundary_volume, &set)
            .real("rho0", rho0)
            .real("max_psi", max_psi)
            .neighbors(None, nb)
            .run(backend)?;
        own.release(backend);
        Ok(ParticleBoundary {
            set,
            cells,
            around: Scratch::default(),
        })
    }

    /// The boundary particles (fields x, h, psi).
    pub fn set(&self) -> &ParticleSet {
        &self.set
    }

    /// Free its device buffers.
    pub fn release(self, backend: &mut dyn Backend) {
        let ParticleBoundary {
            set,
            mut cells,
            mut around,
        } = self;
        set.free(backend);
        cells.release(backend);
        around.release(backend);
    }
}

impl BoundaryModel for ParticleBoundary {
    fn name(&self) -> &'static str {
        "particles"
    }

    fn fluid_kernels(&self) -> Vec<&'static KernelMeta> {
        vec![&particle_boundary_terms]
    }

    fn setup_kernels(&self) -> Vec<&'static KernelMeta> {
        vec![&boundary_volume]
    }

    fn update(&mut self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<(), RuntimeError> {
        let missing = |f: &str| RuntimeError::NoSuchField {
            set: "boundary".into(),
            field: f.into(),
        };
        let around = around_cells(backend, &self.set, &self.cells, Some(fluid), &mut self.around)?;
        KernelLaunch::new(&particle_boundary_terms, fluid)
            .buffer("boundary_x", self.set.buffer("x").ok_or_else(|| missing("x"))?)
            .buffer("boundary_h", self.set.buffer("h").ok_or_else(|| missing("h"))?)
            .buffer("boundary_psi", self.set.buffer("psi").ok_or_else(|| missing("psi"))?)
            .buffer("cell_begin", self.cells.cell_begin.get())
            .buffer("around", around)
            .u32("cells", self.cells.cells() as u32)
            .run(backend)?;
        Ok(())
    }

    fn particles(&self) -> usize {
        self.set.len()
    }
}
