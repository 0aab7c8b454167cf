//! Start-up of the flow between two parallel plates, periodic along the channel, after
//! Morris, Fox & Zhu 1997 (J. Comput. Phys. 136, 214-226), with the non-dimensional set-up
//! of jax-sph (refs/poiseuille_startup_morris1997, refs/couette_startup_morris1997): gap
//! d = 1, rho = 1, nu = 100.
//! - Poiseuille: both plates at rest, a body force F = 1000 along x; steady peak 1.25.
//! - Couette: no force, the plate y = d moves at V0 = 1.25 along x.
//!
//! The fluid starts at rest. At each tabulated time the simulated profile is the mean u of
//! each lattice row (rows of one spacing; particles keep their rows in this flow),
//! interpolated linearly between the row centres, with the wall's own velocity at y = 0 and
//! y = d; the run's state is interpolated between the steps before and after the time.
//! Compared: the L2 norm over the tabulated interior points (0 < y < d) of u_sim - u_ref,
//! over the peak speed, at each time.

use super::{Case, CaseInput, CaseRun, Curve, Measure, Panel, Snapshot, Unit, ValidateError};
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::Simulation;

pub const POISEUILLE: Case = Case {
    name: "poiseuille_startup",
    scene: "poiseuille.json",
    refs: "poiseuille_startup_morris1997",
    length_name: "d",
    reference_length: gap,
    resolutions: [20, 30, 40],
    run: run_poiseuille,
};

pub const COUETTE: Case = Case {
    name: "couette_startup",
    scene: "couette.json",
    refs: "couette_startup_morris1997",
    length_name: "d",
    reference_length: gap,
    resolutions: [20, 30, 40],
    run: run_couette,
};

/// The tabulated times compared (the refs also hold t = 1, the steady state, beyond the run).
const TIMES: [(f64, &str, &str); 4] = [
    (0.0002, "u(y) L2, t = 0.0002", "t = 0.0002"),
    (0.001, "u(y) L2, t = 0.001", "t = 0.001"),
    (0.002, "u(y) L2, t = 0.002", "t = 0.002"),
    (0.01, "u(y) L2, t = 0.01", "t = 0.01"),
];
/// L2 error over the peak speed (issue target: 2 %).
const TARGET: f64 = 0.02;
/// The peak speed of both references: the steady centreline speed F d^2 / (8 nu) and the
/// Couette plate speed.
const PEAK: f64 = 1.25;

fn gap(scene: &Scene) -> f64 {
    scene.fluid[0].max[1] - scene.fluid[0].min[1]
}

fn run_poiseuille(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    run(input, 0.0)
}

fn run_couette(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    let top = input.scene.boundary.velocities.get(1).map_or(0.0, |v| v[0]);
    if (top - PEAK).abs() > 1e-12 {
        return Err(input.case_error(format!(
            "the reference's plate speed is {PEAK}; the scene's top plate (boundary.shapes[1]) moves at {top}"
        )));
    }
    run(input, top)
}

/// Linear interpolation in points sorted by x, clamped to the ends.
fn interpolate(points: &[(f64, f64)], x: f64) -> f64 {
    let k = points.partition_point(|p| p.0 < x);
    if k == 0 {
        return points[0].1;
    }
    if k == points.len() {
        return points[k - 1].1;
    }
    let (a, b) = (points[k - 1], points[k]);
    a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0)
}

/// The row-mean profile with the walls' velocities at y = 0 and y = d.
fn profile(sim: &mut Simulation, input: &CaseInput, top_speed: f64) -> Result<Vec<(f64, f64)>, ValidateError> {
    let scene = &input.scene;
    let (y0, d, dx) = (scene.fluid[0].min[1], gap(scene), scene.particle_spacing);
    let snap = Snapshot::with_velocity(sim).map_err(|e| input.sim_error(e))?;
    let rows = (d / dx).round() as usize;
    let mut p = vec![(y0, 0.0)];
    p.extend(snap.row_means(1, 0, y0, dx, rows));
    p.push((y0 + d, top_speed));
    Ok(p)
}

fn run(input: &CaseInput, top_speed: f64) -> Result<CaseRun, ValidateError> {
    let scene = &input.scene;
    let reference = input.refs.table("profiles_computed.csv")?;
    let (ts, ys, us) = (reference.column("t")?, reference.column("y")?, reference.column("u")?);
    let t_last = TIMES[TIMES.len() - 1].0;
    if scene.time.end < t_last - 1e-12 {
        return Err(input.case_error(format!(
            "time.end = {} ends before the last compared time {t_last}",
            scene.time.end
        )));
    }
    let mut sim = Simulation::new(scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    let mut before = (sim.time(), profile(&mut sim, input, top_speed)?);
    let mut measures = Vec::new();
    let mut panels = Vec::new();
    for &(t, name, title) in &TIMES {
        while sim.time() < t {
            before = (sim.time(), profile(&mut sim, input, top_speed)?);
            sim.step().map_err(|e| input.sim_error(e))?;
        }
        let after = (sim.time(), profile(&mut sim, input, top_speed)?);
        // The state at t, linear between the steps around it.
        let f = if after.0 > before.0 {
            (t - before.0) / (after.0 - before.0)
        } else {
            1.0
        };
        let at_t: Vec<(f64, f64)> = after
            .1
            .iter()
            .zip(&before.1)
            .map(|(a, b)| (a.0, b.1 + f * (a.1 - b.1)))
            .collect();
        let reference: Vec<(f64, f64)> = ts
            .iter()
            .zip(ys.iter().zip(&us))
            .filter(|(rt, _)| (**rt - t).abs() < 1e-12)
            .map(|(_, (y, u))| (*y, *u))
            .collect();
        let interior: Vec<&(f64, f64)> = reference.iter().filter(|(y, _)| *y > 1e-9 && *y < 1.0 - 1e-9).collect();
        if interior.is_empty() {
            return Err(input.case_error(format!("profiles_computed.csv has no profile at t = {t}")));
        }
        let squares: f64 = interior
            .iter()
            .map(|(y, u)| (interpolate(&at_t, scene.fluid[0].min[1] + y * gap(scene)) - u).powi(2))
            .sum();
        measures.push(Measure {
            name,
            error: (squares / interior.len() as f64).sqrt() / PEAK,
            target: TARGET,
            unit: Unit::Relative,
        });
        // Plotted as u over y.
        panels.push(Panel {
            title,
            x_label: "y / d",
            y_label: "u",
            reference: vec![Curve {
                label: format!("{} (series)", input.case.refs),
                points: reference,
            }],
            simulated: Curve {
                label: input.resolution.clone(),
                points: at_t,
            },
        });
    }
    Ok(CaseRun {
        measures,
        panels,
        particles: sim.particles(),
        steps: sim.steps(),
    })
}
