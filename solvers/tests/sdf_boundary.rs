//! The semi-analytic SDF boundary terms against brute-force integrals of the kernel over the
//! solid: rho_b = rho0 int_solid W(x - y, h) dy and g_b = rho0 int_solid grad_x W(x - y, h) dy,
//! summed by the midpoint rule on a fine grid with a sharp inside test. Checked at a flat
//! wall (where the tangent plane is exact), at the corners and edges of a tank, where a
//! second and third wall enter the support, and beside a curved obstacle.

use adasph_backends::test_backend;
use adasph_runtime::sdf::{SdfPrimitive, SdfScene};
use adasph_runtime::sph_kernel::w_of;
use adasph_runtime::{BackendSelector, ElemType, FieldPlan, HostData, ParticleSet, SVec, SphKernelKind};
use adasph_solvers::boundary::BoundaryModel;
use adasph_solvers::boundary::SdfBoundary;
use adasph_solvers::boundary::sdf::correction_stencil;

const H: f64 = 0.1;
const RHO0: f64 = 1000.0;
const KIND: SphKernelKind = SphKernelKind::CubicSpline;

/// The unit tank [-1, 1]^d (solid outside) and a ball obstacle of radius 0.25 at 0.5 e_0.
fn scene() -> SdfScene {
    SdfScene {
        primitives: vec![
            SdfPrimitive::Box {
                center: [0.0; 3],
                half_extents: [1.0; 3],
                inverted: true,
            },
            SdfPrimitive::Sphere {
                center: [0.5, 0.0, 0.0],
                radius: 0.25,
                inverted: false,
            },
        ],
    }
}

fn in_solid(y: &[f64]) -> bool {
    let outside_tank = y.iter().any(|c| c.abs() > 1.0);
    let r2: f64 = y
        .iter()
        .enumerate()
        .map(|(k, c)| (c - if k == 0 { 0.5 } else { 0.0 }).powi(2))
        .sum();
    outside_tank || r2 < 0.25 * 0.25
}

fn kernel_value(dim: usize, r: &[f64]) -> f64 {
    match dim {
        2 => w_of::<f64, 2>(KIND, SVec([r[0], r[1]]), H),
        _ => w_of::<f64, 3>(KIND, SVec([r[0], r[1], r[2]]), H),
    }
}

/// (int_solid W, int_solid grad_x W) by the midpoint rule on `cells`^dim cells over the support
/// box; the gradient by central differences of W (step 1e-6 h), which is smooth enough there.
fn brute_force(dim: usize, x: &[f64], cells: usize) -> (f64, Vec<f64>) {
    let side = 2.0 * H / cells as f64;
    let volume = side.powi(dim as i32);
    let mut density = 0.0;
    let mut gradient = vec![0.0; dim];
    let depth = if dim == 2 { 1 } else { cells };
    let step = 1e-6 * H;
    for c in 0..depth {
        for b in 0..cells {
            for a in 0..cells {
                let offset = [a, b, c].map(|k| -H + (k as f64 + 0.5) * side);
                let r: Vec<f64> = offset[..dim].to_vec();
                if r.iter().map(|v| v * v).sum::<f64>() >= H * H {
                    continue;
                }
                let y: Vec<f64> = (0..dim).map(|k| x[k] + r[k]).collect();
                if !in_solid(&y) {
                    continue;
                }
                // x - y = -r.
                let minus_r: Vec<f64> = r.iter().map(|v| -v).collect();
                density += volume * kernel_value(dim, &minus_r);
                for k in 0..dim {
                    let mut plus = minus_r.clone();
                    let mut minus = minus_r.clone();
                    plus[k] += step;
                    minus[k] -= step;
                    gradient[k] += volume * (kernel_value(dim, &plus) - kernel_value(dim, &minus)) / (2.0 * step);
                }
            }
        }
    }
    (RHO0 * density, gradient.iter().map(|g| RHO0 * g).collect())
}

/// The boundary terms the SDF model computes at `points` on backend `sel`.
fn model_terms(sel: BackendSelector, dim: u32, points: &[Vec<f64>]) -> Option<(Vec<f64>, Vec<f64>)> {
    let mut backend = test_backend(sel, dim)?;
    let b = backend.as_mut();
    b.set_sph_kernel(KIND);
    b.set_sdf(&scene()).unwrap();
    let mut model = SdfBoundary::new(b, KIND, dim, RHO0).unwrap();
    let mut plan = FieldPlan::new("fluid");
    for (name, ty) in [("x", ElemType::Vec), ("h", ElemType::Real)] {
        plan.initialise(name, ty).unwrap();
    }
    plan.add_module("boundary", &model.fluid_kernels()).unwrap();
    plan.validate().unwrap();
    let n = points.len();
    let fluid = ParticleSet::allocate_with_capacity(b, &plan, n, n).unwrap();
    let x: Vec<f64> = points.iter().flatten().copied().collect();
    fluid.upload(b, "x", &HostData::Vec(x)).unwrap();
    fluid.upload(b, "h", &HostData::Real(vec![H; n])).unwrap();
    model.update(b, &fluid, None).unwrap();
    let get = |b: &mut dyn adasph_runtime::Backend, name: &str| match fluid.download(b, name).unwrap() {
        HostData::Real(v) | HostData::Vec(v) => v,
        other => panic!("{name}: unexpected {other:?}"),
    };
    let density = get(b, "boundary_density");
    let gradient = get(b, "boundary_gradient");
    Some((density, gradient))
}

/// Points at distances `near` (in units of h) from one, two and (3-D) three walls of the tank,
/// and beside the obstacle.
fn probe_points(dim: usize) -> Vec<(String, Vec<f64>)> {
    let mut points = Vec::new();
    let wall = |q: f64| -1.0 + q * H;
    let pad = |p: [f64; 3]| p[..dim].to_vec();
    for q in [0.05, 0.3, 0.6, 0.9] {
        points.push((format!("flat wall q={q}"), pad([-0.3, wall(q), -0.2])));
    }
    for (qa, qb) in [
        (0.1, 0.1),
        (0.25, 0.25),
        (0.25, 0.6),
        (0.4, 0.4),
        (0.3, 0.6),
        (0.5, 0.5),
        (0.8, 0.2),
        (0.95, 0.4),
    ] {
        points.push((format!("corner q=({qa},{qb})"), pad([wall(qa), wall(qb), 0.1])));
    }
    if dim == 3 {
        for (qa, qb, qc) in [(0.1, 0.1, 0.1), (0.25, 0.25, 0.25), (0.4, 0.7, 0.3), (0.6, 0.6, 0.6)] {
            points.push((
                format!("3-wall corner q=({qa},{qb},{qc})"),
                vec![wall(qa), wall(qb), wall(qc)],
            ));
        }
    }
    for q in [0.1, 0.5] {
        points.push((format!("obstacle q={q}"), pad([0.25 - q * H, 0.0, 0.0])));
    }
    points
}

fn check(dim: u32) {
    let cells = if dim == 2 { 800 } else { 120 };
    let named = probe_points(dim as usize);
    let points: Vec<Vec<f64>> = named.iter().map(|(_, p)| p.clone()).collect();
    let references: Vec<(f64, Vec<f64>)> = points.iter().map(|p| brute_force(dim as usize, p, cells)).collect();
    // The largest gradient a wall can give: rho0 A(0) / h, for scaling the gradient error.
    let flat = brute_force(dim as usize, &{ [-0.3, -1.0, -0.2][..dim as usize].to_vec() }, cells);
    let gradient_scale = flat.1.iter().map(|g| g * g).sum::<f64>().sqrt();
    let mut ran = 0;
    for sel in BackendSelector::ALL {
        let Some((density, gradient)) = model_terms(sel, dim, &points) else {
            continue;
        };
        ran += 1;
        for (k, (name, _)) in named.iter().enumerate() {
            let (want_density, want_gradient) = &references[k];
            let got_gradient = &gradient[k * dim as usize..(k + 1) * dim as usize];
            let density_error = (density[k] - want_density).abs() / RHO0;
            let gradient_error = got_gradient
                .iter()
                .zip(want_gradient)
                .map(|(g, w)| (g - w).powi(2))
                .sum::<f64>()
                .sqrt()
                / gradient_scale;
            eprintln!(
                "{sel:?} {dim}-D {name}: rho_b {:.4} (brute force {:.4}), grad error {:.2e}",
                density[k] / RHO0,
                want_density / RHO0,
                gradient_error
            );
            assert!(
                density_error < 3e-3,
                "{sel:?} {dim}-D {name}: rho_b / rho0 = {}, brute force {}",
                density[k] / RHO0,
                want_density / RHO0
            );
            assert!(
                gradient_error < 2.5e-2,
                "{sel:?} {dim}-D {name}: gradient {got_gradient:?}, brute force {want_gradient:?}"
            );
        }
    }
    assert!(ran > 0, "no backend ran");
}

#[test]
fn sdf_terms_match_brute_force_integrals_at_walls_corners_and_obstacles_2d() {
    check(2);
}

#[test]
fn sdf_terms_match_brute_force_integrals_at_walls_corners_and_obstacles_3d() {
    check(3);
}

#[test]
fn correction_stencil_integrates_the_kernel() {
    for dim in [2u32, 3] {
        let stencil = correction_stencil(KIND, dim);
        // The cells cover the support: their kernel integrals sum to int W = 1, and their
        // gradient integrals to int grad W = 0.
        let total: f64 = stencil.weights.iter().sum();
        assert!((total - 1.0).abs() < 1e-4, "{dim}-D: sum of cell integrals {total}");
        for k in 0..dim as usize {
            let g: f64 = stencil.gradients.iter().skip(k).step_by(dim as usize).sum();
            assert!(g.abs() < 1e-9, "{dim}-D: gradient integrals sum to {g} along {k}");
        }
        // Half the cells (x < 0) hold the half-space integral lambda(0) = 1/2, and their
        // gradients -A(0) e_0 (W at x - y, y on the negative side).
        let left: f64 = stencil
            .weights
            .iter()
            .zip(stencil.centres.chunks(dim as usize))
            .filter(|(_, c)| c[0] < 0.0)
            .map(|(w, _)| w)
            .sum();
        assert!((left - 0.5).abs() < 2e-4, "{dim}-D: left half holds {left}");
    }
}
