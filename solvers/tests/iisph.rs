//! IISPH (Ihmsen et al. 2014) against independent references: a settled 2-D water column
//! against the hydrostatic rho0 g (H - y) (../shared/refs/hydrostatic_column), the 2-D dam
//! break reaching its tolerance with the fluid mass exactly constant, and a resumed run equal
//! to an uninterrupted one bit for bit.

use adasph_runtime::output::Checkpoint;
use adasph_runtime::scene::Scene;
use adasph_runtime::sph_kernel::grad_w_of;
use adasph_runtime::{BackendSelector, SVec};
use adasph_solvers::simulation::{Simulation, StepStats};

fn scene(file: &str, overrides: &[&str]) -> Scene {
    let path = format!("{}/../scenes/{file}", env!("CARGO_MANIFEST_DIR"));
    let sets: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(std::path::Path::new(&path), &sets).unwrap()
}

/// What a run did, step by step.
struct Run {
    steps: Vec<StepStats>,
}

impl Run {
    fn mean(&self, f: impl Fn(&StepStats) -> f64) -> f64 {
        self.steps.iter().map(f).sum::<f64>() / self.steps.len().max(1) as f64
    }
    /// Steps whose solve stopped at `max_iterations` without reaching the tolerance.
    fn unconverged(&self, tolerance: f64) -> usize {
        self.steps
            .iter()
            .filter(|s| s.solver_density_error_percent > tolerance)
            .count()
    }
}

fn run(sim: &mut Simulation, end: f64) -> Run {
    let mass0 = sim.fluid_mass().unwrap();
    let mut steps = Vec::new();
    while sim.time() < end {
        let s = sim.step().unwrap();
        assert_eq!(s.fluid_mass, mass0, "mass changed at step {}", s.step);
        assert_eq!(s.escaped, 0, "a particle escaped at step {}", s.step);
        steps.push(s);
    }
    Run { steps }
}

/// The column after `end` seconds: the least-squares dp / d(depth) over rho0 g, the relative
/// L2 error of the particle pressures against rho0 g (H - y), below the surface and away from
/// the walls, and the kinetic energy.
struct Column {
    gradient_ratio: f64,
    pressure_l2: f64,
    kinetic: f64,
    run: Run,
    tolerance: f64,
}

fn column(overrides: &[&str], end: f64) -> Column {
    let mut all = vec![
        "solver.kind=\"iisph\"",
        "support_factor=3",
        "fluid[0].min=[0.0025,0.0025]",
        "fluid[0].max=[0.1975,0.1025]",
    ];
    all.extend_from_slice(overrides);
    let scene = scene("hydrostatic_2d.json", &all);
    let (rho0, g, dx) = (scene.rest_density, -scene.gravity[1], scene.particle_spacing);
    let tolerance = scene.solver.density_tolerance_percent;
    let h = scene.support_radius();
    let (x0, width) = (scene.fluid[0].min[0], scene.fluid[0].max[0] - scene.fluid[0].min[0]);
    let particles = scene.fluid_positions().len() / 2;
    // The column height from the volume: every particle carries dx^2 of it. The block starts
    // half a spacing off each side wall; settled, the fluid spans the tank, width + dx.
    let height = particles as f64 * dx * dx / (width + dx);
    let mut sim = Simulation::new(scene, BackendSelector::CpuF64).unwrap();
    let run = run(&mut sim, end);
    let x = sim.download("x").unwrap().as_real().unwrap().to_vec();
    let p = sim.download("p").unwrap().as_real().unwrap().to_vec();
    let (mut num, mut den, mut slope_num, mut slope_den, mut count) = (0.0, 0.0, 0.0, 0.0, 0);
    for (k, c) in x.chunks(2).enumerate() {
        let depth = height - c[1];
        let interior = c[0] > x0 + 2.0 * h && c[0] < x0 + width - 2.0 * h;
        if interior && depth > 2.0 * h && c[1] > 2.0 * h {
            let reference = rho0 * g * depth;
            num += (p[k] - reference).powi(2);
            den += reference * reference;
            slope_num += p[k] * depth;
            slope_den += depth * depth;
            count += 1;
        }
    }
    assert!(count > 50, "{count} particles compared");
    Column {
        gradient_ratio: slope_num / slope_den / (rho0 * g),
        pressure_l2: (num / den).sqrt(),
        kinetic: run.steps.last().map_or(f64::NAN, |s| s.kinetic_energy),
        run,
        tolerance,
    }
}

fn report(label: &str, c: &Column) {
    eprintln!(
        "IISPH, {label}: {} steps, pressure gradient {:.4} rho0 g, particle pressure L2 error {:.2} %, \
         kinetic energy {:.3e} J, mean {:.2} iterations, mean solver error {:.4} %, {} steps over the tolerance",
        c.run.steps.len(),
        c.gradient_ratio,
        100.0 * c.pressure_l2,
        c.kinetic,
        c.run.mean(|s| s.pressure_iterations as f64),
        c.run.mean(|s| s.solver_density_error_percent),
        c.run.unconverged(c.tolerance),
    );
}

#[test]
fn iisph_column_with_sdf_walls_is_hydrostatic() {
    let c = column(&["boundary.method=\"sdf\""], 0.5);
    report("SDF walls", &c);
    assert!(
        (c.gradient_ratio - 1.0).abs() < 0.03,
        "dp/dy = {} rho0 g",
        c.gradient_ratio
    );
    // As DFSPH's, the particle pressures scatter around the hydrostatic field (about 20 %).
    assert!(c.pressure_l2 < 0.3, "pressure L2 error {}", c.pressure_l2);
    // 19.4 kg at rest: moving at 1 cm/s would hold 1e-3 J.
    assert!(c.kinetic < 0.01, "kinetic energy {}", c.kinetic);
    assert_eq!(c.run.unconverged(c.tolerance), 0, "every solve reaches its tolerance");
}

/// Martin & Moyce (1952), n^2 = 2, a = 2.25 in (../shared/refs/dam_break_2d_martin_moyce_1952,
/// Table 2 via Ocellaris): the surge front Z = x / a at T = t sqrt(2 g / a).
const MARTIN_MOYCE_FRONT: [(f64, f64); 8] = [
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.83, 2.11),
    (1.98, 2.33),
    (2.2, 2.56),
    (2.51, 3.0),
    (2.83, 3.44),
];

#[test]
fn iisph_dam_break_reaches_its_tolerance() {
    // The scene's column (a = 0.05715 m, height 2a) at half its resolution, 171 particles
    // one spacing away from the SDF walls (centred samples at half a spacing start 6 %
    // compressed against the wall).
    let scene = scene(
        "dam_break_2d.json",
        &[
            "solver.kind=\"iisph\"",
            "particle_spacing=0.005715",
            "boundary.method=\"sdf\"",
            "fluid[0].sampling=\"inset\"",
        ],
    );
    let (a, g) = (scene.fluid[0].max[0], -scene.gravity[1]);
    let (tolerance, max) = (scene.solver.density_tolerance_percent, scene.solver.max_iterations);
    let mut sim = Simulation::new(scene, BackendSelector::Cpu).unwrap();
    // Above the floor y = 0.
    let potential = {
        let (m, x) = (sim.download("m").unwrap(), sim.download("x").unwrap());
        let (m, x) = (m.as_real().unwrap(), x.as_real().unwrap());
        m.iter().zip(x.chunks(2)).map(|(m, c)| m * g * c[1]).sum::<f64>()
    };
    let mut fronts = Vec::new();
    let mass0 = sim.fluid_mass().unwrap();
    let mut steps = Vec::new();
    for &(t_ref, z_ref) in &MARTIN_MOYCE_FRONT {
        let end = t_ref / (2.0 * g / a).sqrt();
        while sim.time() < end {
            let s = sim.step().unwrap();
            assert_eq!(s.fluid_mass, mass0, "mass changed at step {}", s.step);
            assert_eq!(s.escaped, 0, "a particle escaped at step {}", s.step);
            steps.push(s);
        }
        let x = sim.download("x").unwrap().as_real().unwrap().to_vec();
        let front = x.chunks(2).map(|c| c[0]).fold(f64::MIN, f64::max);
        fronts.push((t_ref, z_ref, front / a));
    }
    let r = Run { steps };
    let iterations = r.mean(|s| s.pressure_iterations as f64);
    let error = r.mean(|s| s.solver_density_error_percent);
    let kinetic = r.steps.iter().map(|s| s.kinetic_energy).fold(0.0, f64::max);
    eprintln!(
        "IISPH dam break: {} particles, {} steps, mean {iterations:.2} iterations (max {}), mean solver error \
         {error:.4} %, {} steps over the tolerance, largest kinetic energy {kinetic:.3} J of {potential:.3} J potential; \
         front (T, Z Martin & Moyce, Z here): {fronts:.2?}",
        sim.particles(),
        r.steps.len(),
        r.steps.iter().map(|s| s.pressure_iterations).max().unwrap_or(0),
        r.unconverged(tolerance),
    );
    assert!(error <= tolerance, "mean solver error {error} % over {tolerance} %");
    assert!(iterations < max as f64);
    // The water cannot gain energy: the kinetic energy stays under the potential energy the
    // column had above the floor.
    assert!(kinetic < potential, "kinetic energy {kinetic} J");
    for (t, z_ref, z) in fronts {
        assert!(
            (z - z_ref).abs() < 0.08 * z_ref,
            "front at T = {t}: Z = {z}, Martin & Moyce {z_ref}"
        );
    }
}

/// The linear system against the continuity equation it discretises, evaluated here on the
/// host: after a solve converged far below the tolerance, the final velocities predict
/// rho*_i = rho_i + dt [sum_j m_j (v_i - v_j) . grad W_ij + v_i . g_b,i] = rho0 wherever p_i > 0,
/// and no more than rho0 where the pressure is clamped to 0.
#[test]
fn iisph_pressure_makes_the_predicted_density_the_rest_density() {
    let scene = scene(
        "hydrostatic_2d.json",
        &[
            "solver.kind=\"iisph\"",
            "boundary.method=\"sdf\"",
            "support_factor=3",
            "fluid[0].min=[0.0025,0.0025]",
            "fluid[0].max=[0.1975,0.1025]",
            "solver.density_tolerance_percent=1e-6",
            "solver.max_iterations=5000",
        ],
    );
    let (kind, rho0) = (scene.kernel, scene.rest_density);
    let mut sim = Simulation::new(scene, BackendSelector::CpuF64).unwrap();
    let mut last = None;
    for _ in 0..10 {
        last = Some(sim.step().unwrap());
    }
    let s = last.unwrap();
    assert!(s.solver_density_error_percent <= 1e-6, "{s:?}");
    let real = |sim: &mut Simulation, f: &str| sim.download(f).unwrap().as_real().unwrap().to_vec();
    let (x, v, m, h) = (
        real(&mut sim, "x"),
        real(&mut sim, "v"),
        real(&mut sim, "m"),
        real(&mut sim, "h"),
    );
    let (rho, p, gb) = (
        real(&mut sim, "rho"),
        real(&mut sim, "p"),
        real(&mut sim, "boundary_gradient"),
    );
    // The positions the step started from (x += dt v was its last update).
    let xs: Vec<SVec<f64, 2>> = x
        .chunks(2)
        .zip(v.chunks(2))
        .map(|(x, v)| SVec([x[0] - s.dt * v[0], x[1] - s.dt * v[1]]))
        .collect();
    let vel = |k: usize| SVec([v[2 * k], v[2 * k + 1]]);
    let dot = |a: SVec<f64, 2>, b: SVec<f64, 2>| a.0[0] * b.0[0] + a.0[1] * b.0[1];
    let (mut worst_pressed, mut worst_free, mut pressed) = (0.0f64, f64::MIN, 0);
    for i in 0..xs.len() {
        let mut rate = dot(vel(i), SVec([gb[2 * i], gb[2 * i + 1]]));
        for j in 0..xs.len() {
            let r = SVec([xs[i].0[0] - xs[j].0[0], xs[i].0[1] - xs[j].0[1]]);
            let gw = grad_w_of::<f64, 2>(kind, r, 0.5 * (h[i] + h[j]));
            let vij = SVec([vel(i).0[0] - vel(j).0[0], vel(i).0[1] - vel(j).0[1]]);
            rate += m[j] * dot(vij, gw);
        }
        let predicted = (rho[i] + s.dt * rate) / rho0 - 1.0;
        if p[i] > 0.0 {
            worst_pressed = worst_pressed.max(predicted.abs());
            pressed += 1;
        } else {
            worst_free = worst_free.max(predicted);
        }
    }
    eprintln!(
        "IISPH predicted density after {} iterations: {pressed} particles with p > 0, |rho* / rho0 - 1| <= \
         {worst_pressed:.2e}; the others rho* / rho0 - 1 <= {worst_free:.2e}",
        s.pressure_iterations
    );
    assert!(pressed > xs.len() / 4, "{pressed} particles pressed");
    assert!(
        worst_pressed < 1e-5,
        "a pressed particle predicts rho* / rho0 - 1 = {worst_pressed}"
    );
    assert!(
        worst_free < 1e-5,
        "a free particle predicts rho* / rho0 - 1 = {worst_free}"
    );
}

fn fields(sim: &mut Simulation) -> Vec<Vec<f64>> {
    ["x", "v", "rho", "p"]
        .iter()
        .map(|f| sim.download(f).unwrap().as_real().unwrap().to_vec())
        .collect()
}

#[test]
fn iisph_resumed_run_equals_an_uninterrupted_one_bit_for_bit() {
    for warm in ["true", "false"] {
        let warm_start = format!("solver.warm_start={warm}");
        let overrides = [
            "solver.kind=\"iisph\"",
            "boundary.method=\"sdf\"",
            "fluid[0].min=[0.0025,0.0025]",
            warm_start.as_str(),
        ];
        let new = || Simulation::new(scene("hydrostatic_2d.json", &overrides), BackendSelector::Cpu).unwrap();
        let mut straight = new();
        for _ in 0..40 {
            straight.step().unwrap();
        }
        let mut first = new();
        for _ in 0..20 {
            first.step().unwrap();
        }
        // Through the file format, as `adasph run --resume` does.
        let bytes = first.checkpoint().unwrap().to_bytes();
        let checkpoint = Checkpoint::from_bytes(&bytes, std::path::Path::new("memory")).unwrap();
        let mut resumed = new();
        resumed.restore(&checkpoint).unwrap();
        let mut last = None;
        for _ in 0..20 {
            last = Some(resumed.step().unwrap());
        }
        let straight_last = straight.step().unwrap();
        let resumed_last = resumed.step().unwrap();
        assert!(last.is_some_and(|s| s.pressure_iterations > 0));
        assert_eq!(
            resumed_last, straight_last,
            "warm start {warm}: the step statistics differ"
        );
        assert_eq!(resumed.time().to_bits(), straight.time().to_bits());
        assert_eq!(
            fields(&mut resumed),
            fields(&mut straight),
            "warm start {warm}: the fields differ"
        );
    }
}
