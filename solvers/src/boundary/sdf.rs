//! Semi-analytic boundaries from signed distance functions, after Winchenbach, Akhunov & Kolb
//! 2020: the solid is treated locally as the half space behind the tangent plane at the
//! particle's distance d = sdf(x_i), whose kernel integrals are exact functions of d / h:
//! rho_b,i = rho0 lambda(d / h_i) with lambda(q) = integral of W over the half space, and
//! g_b,i = rho0 grad lambda = -rho0 A(d) n, where A(d) is the integral of W over the plane at
//! distance d (d lambda / d d = -A) and n = grad sdf. Both are tabulated once per kernel
//! function and dimension by quadrature and interpolated in the kernel.

use super::BoundaryModel;
use crate::neighbors::CellStructure;
use adasph_runtime::sph_kernel::{grad_w_of, w_of};
use adasph_runtime::{
    Backend, HostData, KernelLaunch, KernelMeta, ParticleSet, RuntimeError, SVec, SphKernelKind, kernel,
};

/// Table entries over q = d / h in [-1, 1].
pub const TABLE_SIZE: usize = 257;

/// The boundary terms from the distance: rho_b = rho0 lambda(q), g_b = -rho0 A(q) / h n for
/// the tangent plane, plus a correction where the solid within the support departs from that
/// half space (a second wall at a corner, a curved or thin wall): the integral of W, and of
/// grad W, over the difference of the two solids. The support is cut into the cells of
/// `stencil` (unit centres of side `stencil_spacing`, scaled by h), each with its exact kernel
/// integrals for h = 1 (`stencil_weight`, `stencil_gradient`). A cell the surface cannot reach
/// (|s| at its centre beyond half its diagonal) counts whole or not at all; a cell it may cut
/// is split into 2^dim sub-cells (`sub_offsets`, with integrals `sub_weight`, `sub_gradient`),
/// each counted with the fraction chi(s) = clamp(1/2 - s / side, 0, 1) at its centre (exact
/// for a plane parallel to a face). The correction is continuous in x and zero at a flat
/// wall; `probes` (unit offsets) decide whether it is needed: where sdf agrees with the plane
/// at every probe, the half space is taken as exact.
#[kernel]
pub fn sdf_boundary_terms(
    x: Field<Vec>,
    h: Field<Real>,
    lambda_table: Array<Real>,
    area_table: Array<Real>,
    stencil: Array<Vec>,
    stencil_weight: Array<Real>,
    stencil_gradient: Array<Vec>,
    sub_offsets: Array<Vec>,
    sub_weight: Array<Real>,
    sub_gradient: Array<Vec>,
    stencil_cells: Param<u32>,
    stencil_spacing: Param<Real>,
    probes: Array<Vec>,
    probe_count: Param<u32>,
    rho0: Param<Real>,
    boundary_density: Out<Real>,
    boundary_gradient: Out<Vec>,
) {
    let d = sdf(x[i]);
    let q = d / h[i];
    if q < 1.0 {
        let last = to_real(256u32);
        let t = clamp(0.5 * (q + 1.0) * last, 0.0, last);
        let k = min(to_u32(floor(t)), 255u32);
        let f = t - to_real(k);
        let n = sdf_grad(x[i]);
        let mut lambda = lambda_table[k] + f * (lambda_table[k + 1] - lambda_table[k]);
        let area = area_table[k] + f * (area_table[k + 1] - area_table[k]);
        let mut gradient = (-area / h[i]) * n;
        let mut departs = false;
        for p in 0..probe_count {
            let r = h[i] * probes[p];
            if abs(sdf(x[i] + r) - (d + dot(n, r))) > 0.001 * h[i] {
                departs = true;
            }
        }
        if departs {
            let side = stencil_spacing * h[i];
            let reach = 0.5 * sqrt(to_real(DIM)) * side;
            let subs = select(DIM == 2, 4u32, 8u32);
            for c in 0..stencil_cells {
                let r = h[i] * stencil[c];
                let s = sdf(x[i] + r);
                let plane = d + dot(n, r);
                if abs(s) >= reach && abs(plane) >= reach {
                    // Whole cells: in one solid and not the other, or in both or neither.
                    let fraction = select(s < 0.0, 1.0, 0.0) - select(plane < 0.0, 1.0, 0.0);
                    if fraction != 0.0 {
                        lambda += fraction * stencil_weight[c];
                        gradient += (fraction / h[i]) * stencil_gradient[c];
                    }
                } else {
                    for u in 0..subs {
                        let ru = r + h[i] * sub_offsets[u];
                        let solid = clamp(0.5 - 2.0 * sdf(x[i] + ru) / side, 0.0, 1.0);
                        let half_space = clamp(0.5 - 2.0 * (d + dot(n, ru)) / side, 0.0, 1.0);
                        let fraction = solid - half_space;
                        if fraction != 0.0 {
                            lambda += fraction * sub_weight[c * subs + u];
                            gradient += (fraction / h[i]) * sub_gradient[c * subs + u];
                        }
                    }
                }
            }
        }
        boundary_density[i] = rho0 * lambda;
        boundary_gradient[i] = rho0 * gradient;
    }
}

/// Push particles that crossed into a solid back onto its surface and remove their velocity
/// into it (a safeguard; the pressure solvers keep particles out).
#[kernel]
pub fn sdf_keep_out(v: InOut<Vec>, x: InOut<Vec>) {
    let d = sdf(x[i]);
    if d < 0.0 {
        let n = sdf_grad(x[i]);
        x[i] -= d * n;
        let vn = dot(v[i], n);
        if vn < 0.0 {
            v[i] -= vn * n;
        }
    }
}

const _: () = assert!(
    TABLE_SIZE == 257,
    "sdf_boundary_terms spells the table size as literals"
);

fn kernel_at(kind: SphKernelKind, dim: u32, r: f64) -> f64 {
    match dim {
        2 => w_of::<f64, 2>(kind, SVec([r, 0.0]), 1.0),
        _ => w_of::<f64, 3>(kind, SVec([r, 0.0, 0.0]), 1.0),
    }
}

fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, intervals: usize) -> f64 {
    let n = intervals + intervals % 2;
    let step = (b - a) / n as f64;
    let mut s = f(a) + f(b);
    for k in 1..n {
        s += f(a + k as f64 * step) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * step / 3.0
}

/// A(s) h: the integral of W (h = 1) over the plane (line in 2-D) at distance |s|.
fn plane_integral(kind: SphKernelKind, dim: u32, s: f64) -> f64 {
    let s = s.abs();
    if s >= 1.0 {
        return 0.0;
    }
    if dim == 2 {
        let half = (1.0 - s * s).sqrt();
        2.0 * simpson(|t| kernel_at(kind, 2, (t * t + s * s).sqrt()), 0.0, half, 400)
    } else {
        2.0 * std::f64::consts::PI * simpson(|r| kernel_at(kind, 3, r) * r, s, 1.0, 400)
    }
}

/// (lambda(q), A(q) h) at the table's points q = -1 + 2 k / (TABLE_SIZE - 1).
pub fn boundary_tables(kind: SphKernelKind, dim: u32) -> (Vec<f64>, Vec<f64>) {
    let q = |k: usize| -1.0 + 2.0 * k as f64 / (TABLE_SIZE - 1) as f64;
    let area: Vec<f64> = (0..TABLE_SIZE).map(|k| plane_integral(kind, dim, q(k))).collect();
    let lambda: Vec<f64> = (0..TABLE_SIZE)
        .map(|k| simpson(|s| plane_integral(kind, dim, s), q(k), 1.0, 200))
        .collect();
    (lambda, area)
}

/// Cells per support diameter of the correction stencil.
fn stencil_cells(dim: u32) -> usize {
    if dim == 2 { 16 } else { 10 }
}

/// Midpoints per axis of a sub-cell for its kernel integrals.
const QUADRATURE_POINTS: usize = 6;

/// The correction stencil for h = 1: the centres of the cells of a regular grid of side
/// `spacing` = 2 / `stencil_cells` that overlap the unit ball (`dim` components each), the
/// offsets of a cell's 2^dim sub-cells, and the integrals of W(-u) and grad W(-u) (W at
/// x - y for y = x + u) over each cell and each sub-cell (cell-major).
pub struct CorrectionStencil {
    pub centres: Vec<f64>,
    pub weights: Vec<f64>,
    pub gradients: Vec<f64>,
    pub sub_offsets: Vec<f64>,
    pub sub_weights: Vec<f64>,
    pub sub_gradients: Vec<f64>,
    pub spacing: f64,
}

/// The integrals of W(-u) and grad W(-u) over the cube of side `side` at `centre`.
fn cube_integrals(kind: SphKernelKind, dim: u32, centre: [f64; 3], side: f64) -> (f64, [f64; 3]) {
    let step = side / QUADRATURE_POINTS as f64;
    let volume = step.powi(dim as i32);
    let offset = |k: usize| -0.5 * side + (k as f64 + 0.5) * step;
    let mut weight = 0.0;
    let mut gradient = [0.0; 3];
    let depth = if dim == 2 { 1 } else { QUADRATURE_POINTS };
    for c in 0..depth {
        for b in 0..QUADRATURE_POINTS {
            for a in 0..QUADRATURE_POINTS {
                let u = [centre[0] + offset(a), centre[1] + offset(b), centre[2] + offset(c)];
                if dim == 2 {
                    let r = SVec([-u[0], -u[1]]);
                    weight += volume * w_of::<f64, 2>(kind, r, 1.0);
                    let g = grad_w_of::<f64, 2>(kind, r, 1.0);
                    gradient[0] += volume * g.0[0];
                    gradient[1] += volume * g.0[1];
                } else {
                    let r = SVec([-u[0], -u[1], -u[2]]);
                    weight += volume * w_of::<f64, 3>(kind, r, 1.0);
                    let g = grad_w_of::<f64, 3>(kind, r, 1.0);
                    for (total, part) in gradient.iter_mut().zip(g.0) {
                        *total += volume * part;
                    }
                }
            }
        }
    }
    (weight, gradient)
}

pub fn correction_stencil(kind: SphKernelKind, dim: u32) -> CorrectionStencil {
    let cells = stencil_cells(dim);
    let spacing = 2.0 / cells as f64;
    let centre = |k: usize| -1.0 + (k as f64 + 0.5) * spacing;
    let d = dim as usize;
    let sub_offsets: Vec<[f64; 3]> = (0..1usize << d)
        .map(|corner| {
            let mut o = [0.0; 3];
            for (k, v) in o.iter_mut().enumerate().take(d) {
                *v = if corner >> k & 1 == 1 { 0.25 } else { -0.25 } * spacing;
            }
            o
        })
        .collect();
    let mut stencil = CorrectionStencil {
        centres: Vec::new(),
        weights: Vec::new(),
        gradients: Vec::new(),
        sub_offsets: sub_offsets.iter().flat_map(|o| o[..d].to_vec()).collect(),
        sub_weights: Vec::new(),
        sub_gradients: Vec::new(),
        spacing,
    };
    let depth = if dim == 2 { 1 } else { cells };
    for c in 0..depth {
        for b in 0..cells {
            for a in 0..cells {
                let p = [centre(a), centre(b), if dim == 2 { 0.0 } else { centre(c) }];
                // The cell's nearest point to the origin.
                let nearest: f64 = p[..d].iter().map(|v| (v.abs() - 0.5 * spacing).max(0.0).powi(2)).sum();
                if nearest >= 1.0 {
                    continue;
                }
                let mut weight = 0.0;
                let mut gradient = [0.0; 3];
                for o in &sub_offsets {
                    let sub_centre = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
                    let (w, g) = cube_integrals(kind, dim, sub_centre, 0.5 * spacing);
                    weight += w;
                    for (total, part) in gradient.iter_mut().zip(g) {
                        *total += part;
                    }
                    stencil.sub_weights.push(w);
                    stencil.sub_gradients.extend_from_slice(&g[..d]);
                }
                stencil.centres.extend_from_slice(&p[..d]);
                stencil.weights.push(weight);
                stencil.gradients.extend_from_slice(&gradient[..d]);
            }
        }
    }
    stencil
}

/// Where the correction looks for a departure from the tangent plane: the 2 dim axis points
/// and the 2^dim diagonal points of the unit sphere.
pub fn departure_probes(dim: u32) -> Vec<f64> {
    let dim = dim as usize;
    let mut probes = Vec::new();
    for axis in 0..dim {
        for sign in [-1.0, 1.0] {
            probes.extend((0..dim).map(|k| if k == axis { sign } else { 0.0 }));
        }
    }
    let diagonal = 1.0 / (dim as f64).sqrt();
    for corner in 0..(1usize << dim) {
        probes.extend((0..dim).map(|k| if corner >> k & 1 == 1 { diagonal } else { -diagonal }));
    }
    probes
}

/// SDF walls: the scene's primitives are set on the backend (`Backend::set_sdf`); this
/// holds the tables and the correction stencil.
pub struct SdfBoundary {
    lambda: adasph_runtime::BufferId,
    area: adasph_runtime::BufferId,
    stencil: adasph_runtime::BufferId,
    stencil_weight: adasph_runtime::BufferId,
    stencil_gradient: adasph_runtime::BufferId,
    sub_offsets: adasph_runtime::BufferId,
    sub_weight: adasph_runtime::BufferId,
    sub_gradient: adasph_runtime::BufferId,
    stencil_cells: u32,
    stencil_spacing: f64,
    probes: adasph_runtime::BufferId,
    probe_count: u32,
    rho0: f64,
}

impl SdfBoundary {
    pub fn new(backend: &mut dyn Backend, kind: SphKernelKind, dim: u32, rho0: f64) -> Result<Self, RuntimeError> {
        let (lambda, area) = boundary_tables(kind, dim);
        let stencil = correction_stencil(kind, dim);
        let stencil_cells = stencil.weights.len() as u32;
        let probes = departure_probes(dim);
        let probe_count = (probes.len() / dim as usize) as u32;
        let spacing = stencil.spacing;
        let mut table = |data: HostData| -> Result<adasph_runtime::BufferId, RuntimeError> {
            let id = backend.alloc(data.elem_type(), data.len(dim))?;
            backend.upload(id, &data)?;
            Ok(id)
        };
        Ok(SdfBoundary {
            lambda: table(HostData::Real(lambda))?,
            area: table(HostData::Real(area))?,
            stencil: table(HostData::Vec(stencil.centres))?,
            stencil_weight: table(HostData::Real(stencil.weights))?,
            stencil_gradient: table(HostData::Vec(stencil.gradients))?,
            sub_offsets: table(HostData::Vec(stencil.sub_offsets))?,
            sub_weight: table(HostData::Real(stencil.sub_weights))?,
            sub_gradient: table(HostData::Vec(stencil.sub_gradients))?,
            stencil_cells,
            stencil_spacing: spacing,
            probes: table(HostData::Vec(probes))?,
            probe_count,
            rho0,
        })
    }
}
impl BoundaryModel for SdfBoundary {
    fn name(&self) -> &'static str {
        "sdf"
    }

    fn fluid_kernels(&self) -> Vec<&'static KernelMeta> {
        vec![&sdf_boundary_terms, &sdf_keep_out]
    }

    fn update(
        &mut self,
        backend: &mut dyn Backend,
        fluid: &ParticleSet,
        _fluid_cells: Option<&CellStructure>,
    ) -> Result<(), RuntimeError> {
        KernelLaunch::new(&sdf_boundary_terms, fluid)
            .buffer("lambda_table", self.lambda)
            .buffer("area_table", self.area)
            .buffer("stencil", self.stencil)
            .buffer("stencil_weight", self.stencil_weight)
            .buffer("stencil_gradient", self.stencil_gradient)
            .buffer("sub_offsets", self.sub_offsets)
            .buffer("sub_weight", self.sub_weight)
            .buffer("sub_gradient", self.sub_gradient)
            .u32("stencil_cells", self.stencil_cells)
            .real("stencil_spacing", self.stencil_spacing)
            .buffer("probes", self.probes)
            .u32("probe_count", self.probe_count)
            .real("rho0", self.rho0)
            .run(backend)?;
        Ok(())
    }

    fn after_advance(&mut self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<(), RuntimeError> {
        KernelLaunch::new(&sdf_keep_out, fluid).run(backend)?;
        Ok(())
    }
}
