//! A settled water column against p = rho0 g (H - y) (refs/hydrostatic_column, analytic).
//!
//! The pressure is read like a gauge: Shepard-interpolated at probes 2 h from the walls and
//! the surface, averaged over the last part of the run (an iterative solver leaves ~10 %
//! step-to-step scatter within its tolerance). H is the column height the fluid's volume
//! gives (every particle carries dx^d). The error is the relative L2 norm of the averaged
//! probe pressures against the formula.

use super::{Case, CaseInput, CaseRun, Curve, Measure, Panel, Snapshot, Unit, ValidateError};
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::Simulation;

pub const CASE_2D: Case = Case {
    name: "hydrostatic_2d",
    scene: "hydrostatic_2d.json",
    refs: "hydrostatic_column",
    length_name: "H",
    reference_length: column_height,
    resolutions: [10, 20, 40],
    run: run_2d,
};

pub const CASE_3D: Case = Case {
    name: "hydrostatic_3d",
    scene: "hydrostatic_3d.json",
    refs: "hydrostatic_column",
    length_name: "H",
    reference_length: column_height,
    resolutions: [20, 30, 40],
    run: run_3d,
};

/// The target: relative L2 error of the probe pressures.
const TARGET: f64 = 0.01;

fn column_height(scene: &Scene) -> f64 {
    scene.fluid[0].max[1] - scene.fluid[0].min[1]
}

fn run_2d(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    run(input, 7, 0.3)
}

fn run_3d(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    run(input, 4, 0.1)
}

/// The reference's own check value must follow from the formula (rho0 g H at the bottom).
fn check_reference(input: &CaseInput) -> Result<(), ValidateError> {
    let t = input.refs.table("parameters.csv")?;
    let (rho0, g, h) = (
        t.lookup("name", "rho0", "value")?,
        t.lookup("name", "gravity_g", "value")?,
        t.lookup("name", "water_depth_H", "value")?,
    );
    let bottom = t.lookup("name", "bottom_pressure_exact", "value")?;
    if (rho0 * g * h - bottom).abs() > 1e-9 * bottom {
        return Err(input.case_error(format!(
            "the reference's bottom pressure {bottom} is not rho0 g H = {}",
            rho0 * g * h
        )));
    }
    Ok(())
}

/// `per_axis` probes along each axis; the average over the last `window` seconds.
fn run(input: &CaseInput, per_axis: usize, window: f64) -> Result<CaseRun, ValidateError> {
    check_reference(input)?;
    let scene = &input.scene;
    let d = scene.dimension as usize;
    let (rho0, g, dx) = (scene.rest_density, -scene.gravity[1], scene.particle_spacing);
    let (h, kind) = (scene.support_radius(), scene.kernel);
    let (lo, hi) = (scene.fluid[0].min, scene.fluid[0].max);
    let particles = scene.fluid_positions().len() / d;
    let base: f64 = (0..d).filter(|&c| c != 1).map(|c| hi[c] - lo[c]).product();
    let height = particles as f64 * dx.powi(d as i32) / base;
    let along = |c: usize, k: usize| lo[c] + 2.0 * h + (hi[c] - lo[c] - 4.0 * h) * k as f64 / (per_axis - 1) as f64;
    let mut probes = Vec::new();
    for a in 0..per_axis {
        for b in 0..per_axis {
            let y = lo[1] + 2.0 * h + (height - 4.0 * h) * b as f64 / (per_axis - 1) as f64;
            if d == 2 {
                probes.push([along(0, a), y, 0.0]);
            } else {
                for c in 0..per_axis {
                    probes.push([along(0, a), y, along(2, c)]);
                }
            }
        }
    }
    let end = scene.time.end;
    let mut sim = Simulation::new(scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    let mut sums = vec![0.0; probes.len()];
    let mut samples = 0usize;
    while sim.time() < end - 1e-12 {
        sim.step().map_err(|e| input.sim_error(e))?;
        if sim.time() >= end - window {
            let snap = Snapshot::with_pressure(&mut sim).map_err(|e| input.sim_error(e))?;
            for (sum, probe) in sums.iter_mut().zip(&probes) {
                *sum += snap.shepard_pressure(kind, h, *probe);
            }
            samples += 1;
        }
    }
    if samples == 0 {
        return Err(input.case_error("no step in the averaging window"));
    }
    let (mut err, mut norm) = (0.0, 0.0);
    // The profile plotted: depth below the surface over H, p over rho0 g H.
    let scale = rho0 * g * height;
    let mut simulated = Vec::new();
    for (probe, sum) in probes.iter().zip(&sums) {
        let depth = height - (probe[1] - lo[1]);
        let p = sum / samples as f64;
        let reference = rho0 * g * depth;
        err += (p - reference).powi(2);
        norm += reference * reference;
        simulated.push((depth / height, p / scale));
    }
    simulated.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(CaseRun {
        measures: vec![Measure {
            name: "pressure L2",
            error: (err / norm).sqrt(),
            target: TARGET,
            unit: Unit::Relative,
        }],
        panels: vec![Panel {
            title: "pressure profile",
            x_label: "depth (H - y) / H",
            y_label: "p / (rho0 g H)",
            reference: vec![Curve {
                label: "rho0 g (H - y)".into(),
                points: (0..=10).map(|k| (k as f64 / 10.0, k as f64 / 10.0)).collect(),
            }],
            simulated: Curve {
                label: input.resolution.clone(),
                points: simulated,
            },
        }],
        particles,
        steps: sim.steps(),
    })
}
