//! Semi-analytic boundaries from signed distance functions, after Winchenbach, Akhunov & Kolb
//! 2020: the solid is treated locally as the half space behind the tangent plane at the
//! particle's distance d = sdf(x_i), whose kernel integrals are exact functions of d / h:
//! rho_b,i = rho0 lambda(d / h_i) with lambda(q) = integral of W over the half space, and
//! g_b,i = rho0 grad lambda = -rho0 A(d) n, where A(d) is the integral of W over the plane at
//! distance d (d lambda / d d = -A) and n = grad sdf. Both are tabulated once per kernel
//! function and dimension by quadrature and interpolated in the kernel.

use super::BoundaryModel;
use adasph_runtime::sph_kernel::w_of;
use adasph_runtime::{
    Backend, ElemType, HostData, KernelLaunch, KernelMeta, ParticleSet, RuntimeError, SVec, SphKernelKind, kernel,
};

/// Table entries over q = d / h in [-1, 1].
pub const TABLE_SIZE: usize = 257;

/// The boundary terms from the distance: rho_b = rho0 lambda(q), g_b = -rho0 A(q) / h n.
#[kernel]
pub fn sdf_boundary_terms(
    x: Field<Vec>,
    h: Field<Real>,
    lambda_table: Array<Real>,
    area_table: Array<Real>,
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
        let lambda = lambda_table[k] + f * (lambda_table[k + 1] - lambda_table[k]);
        let area = area_table[k] + f * (area_table[k + 1] - area_table[k]);
        boundary_density[i] = rho0 * lambda;
        boundary_gradient[i] = (-rho0 * area / h[i]) * sdf_grad(x[i]);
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

/// SDF walls: the scene's primitives are set on the backend (`Backend::set_sdf`); this
/// holds the tables.
pub struct SdfBoundary {
    lambda: adasph_runtime::BufferId,
    area: adasph_runtime::BufferId,
    rho0: f64,
}

impl SdfBoundary {
    pub fn new(backend: &mut dyn Backend, kind: SphKernelKind, dim: u32, rho0: f64) -> Result<Self, RuntimeError> {
        let (lambda, area) = boundary_tables(kind, dim);
        let lambda_id = backend.alloc(ElemType::Real, TABLE_SIZE)?;
        let area_id = backend.alloc(ElemType::Real, TABLE_SIZE)?;
        backend.upload(lambda_id, &HostData::Real(lambda))?;
        backend.upload(area_id, &HostData::Real(area))?;
        Ok(SdfBoundary {
            lambda: lambda_id,
            area: area_id,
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

    fn update(&mut self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<(), RuntimeError> {
        KernelLaunch::new(&sdf_boundary_terms, fluid)
            .buffer("lambda_table", self.lambda)
            .buffer("area_table", self.area)
            .real("rho0", self.rho0)
            .run(backend)?;
        Ok(())
    }

    fn after_advance(&mut self, backend: &mut dyn Backend, fluid: &ParticleSet) -> Result<(), RuntimeError> {
        KernelLaunch::new(&sdf_keep_out, fluid).run(backend)?;
        Ok(())
    }
}
