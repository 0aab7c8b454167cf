//! The lid-driven cavity against Ghia, Ghia & Shin 1982 (J. Comput. Phys. 48, 387-411,
//! Tables I and II; refs/lid_driven_cavity_ghia_1982): the unit square, the lid y = 1 moving
//! at U = 1 along x, the other walls at rest, all no-slip; Re = U L / nu = 100 and 1000.
//!
//! The fluid starts at rest and runs to `time.end` (about steady). The centreline velocities
//! are Shepard interpolations at Ghia's points, averaged over the snapshots of the last
//! `AVERAGE_FRACTION` of the run (SPH velocities carry particle noise). Compared: the RMS
//! over Ghia's interior points of u(x = 0.5, y) and v(x, y = 0.5), in units of U.

use super::{Case, CaseInput, CaseRun, Curve, Measure, Panel, Snapshot, Unit, ValidateError};
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::Simulation;

pub const CASE_RE100: Case = Case {
    name: "lid_driven_cavity_re100",
    scene: "lid_driven_cavity_re100.json",
    refs: "lid_driven_cavity_ghia_1982",
    length_name: "L",
    reference_length: side,
    resolutions: [20, 40, 60],
    run: run_re100,
};

pub const CASE_RE1000: Case = Case {
    name: "lid_driven_cavity_re1000",
    scene: "lid_driven_cavity_re1000.json",
    refs: "lid_driven_cavity_ghia_1982",
    length_name: "L",
    reference_length: side,
    resolutions: [20, 40, 60],
    run: run_re1000,
};

/// The snapshots of this last fraction of the run are averaged.
const AVERAGE_FRACTION: f64 = 0.1;
/// Snapshots in the averaging window.
const SNAPSHOTS: usize = 20;

fn side(scene: &Scene) -> f64 {
    scene.fluid[0].max[0] - scene.fluid[0].min[0]
}

fn run_re100(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    run(input, 100, 0.03)
}

fn run_re1000(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    run(input, 1000, 0.06)
}

fn rms(simulated: &[f64], reference: &[(f64, f64)]) -> f64 {
    let sum: f64 = simulated.iter().zip(reference).map(|(s, r)| (s - r.1).powi(2)).sum();
    (sum / reference.len() as f64).sqrt()
}

fn run(input: &CaseInput, reynolds: u32, target: f64) -> Result<CaseRun, ValidateError> {
    let scene = &input.scene;
    let (lo, length) = (scene.fluid[0].min, side(scene));
    let lid = scene.boundary.velocities.iter().map(|v| v[0]).fold(0.0f64, f64::max);
    let re = lid * length / scene.viscosity.coefficient;
    if (re - reynolds as f64).abs() > 1e-6 * reynolds as f64 {
        return Err(input.case_error(format!(
            "the reference is for Re = {reynolds}; the scene has U L / nu = {re}"
        )));
    }
    let interior = |p: &Vec<(f64, f64)>| -> Vec<(f64, f64)> {
        p.iter()
            .copied()
            .filter(|(s, _)| *s > 1e-9 && *s < 1.0 - 1e-9)
            .collect()
    };
    let u_column = format!("u_Re{reynolds}");
    let v_column = format!("v_Re{reynolds}");
    let u_ref = interior(
        &input
            .refs
            .table("u_along_vertical_centerline.csv")?
            .points("y", &u_column)?,
    );
    let v_ref = interior(
        &input
            .refs
            .table("v_along_horizontal_centerline.csv")?
            .points("x", &v_column)?,
    );

    let mut sim = Simulation::new(scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    let h = scene.support_radius();
    let end = scene.time.end;
    let start = end * (1.0 - AVERAGE_FRACTION);
    let mut u_sum = vec![0.0; u_ref.len()];
    let mut v_sum = vec![0.0; v_ref.len()];
    let mut taken = 0usize;
    let mut next = start;
    while taken < SNAPSHOTS {
        if sim.time() >= next - 1e-12 || sim.time() >= end {
            let snap = Snapshot::with_velocity(&mut sim).map_err(|e| input.sim_error(e))?;
            for (k, (y, _)) in u_ref.iter().enumerate() {
                let probe = [lo[0] + 0.5 * length, lo[1] + y * length, 0.0];
                u_sum[k] += snap.shepard_velocity(scene.kernel, h, probe)[0] / lid;
            }
            for (k, (x, _)) in v_ref.iter().enumerate() {
                let probe = [lo[0] + x * length, lo[1] + 0.5 * length, 0.0];
                v_sum[k] += snap.shepard_velocity(scene.kernel, h, probe)[1] / lid;
            }
            taken += 1;
            next += (end - start) / (SNAPSHOTS - 1) as f64;
            if taken == SNAPSHOTS {
                break;
            }
        }
        sim.step().map_err(|e| input.sim_error(e))?;
    }
    let u: Vec<f64> = u_sum.iter().map(|s| s / taken as f64).collect();
    let v: Vec<f64> = v_sum.iter().map(|s| s / taken as f64).collect();
    Ok(CaseRun {
        measures: vec![
            Measure {
                name: "u(x = 0.5, y) RMS / U",
                error: rms(&u, &u_ref),
                target,
                unit: Unit::Absolute,
            },
            Measure {
                name: "v(x, y = 0.5) RMS / U",
                error: rms(&v, &v_ref),
                target,
                unit: Unit::Absolute,
            },
        ],
        panels: vec![
            Panel {
                title: "u on the vertical centreline",
                x_label: "y / L",
                y_label: "u / U",
                reference: vec![Curve {
                    label: "Ghia et al. 1982, Table I".into(),
                    points: u_ref.clone(),
                }],
                simulated: Curve {
                    label: input.resolution.clone(),
                    points: u_ref.iter().map(|p| p.0).zip(u).collect(),
                },
            },
            Panel {
                title: "v on the horizontal centreline",
                x_label: "x / L",
                y_label: "v / U",
                reference: vec![Curve {
                    label: "Ghia et al. 1982, Table II".into(),
                    points: v_ref.clone(),
                }],
                simulated: Curve {
                    label: input.resolution.clone(),
                    points: v_ref.iter().map(|p| p.0).zip(v).collect(),
                },
            },
        ],
        particles: sim.particles(),
        steps: sim.steps(),
    })
}
