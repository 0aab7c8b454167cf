//! The 2-D Taylor-Green vortex in the periodic unit box (refs/taylor_green_vortex_2d):
//! u = -U e^(bt) cos(2 pi x) sin(2 pi y), v = U e^(bt) sin(2 pi x) cos(2 pi y),
//! b = -8 pi^2 / Re, Re = U L / nu = 100 (L = U = rho = 1, as PySPH and jax-sph).
//!
//! The lattice starts with the analytic velocity at its particles. Compared at the tabulated
//! times t <= 1 (t > 0): the largest particle speed over its initial value against
//! exp(bt), and the kinetic energy over its initial value against exp(2bt), each by the
//! largest relative deviation.

use super::{Case, CaseInput, CaseRun, Curve, Measure, Panel, Unit, ValidateError};
use adasph_runtime::HostData;
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::Simulation;
use std::f64::consts::PI;

pub const CASE: Case = Case {
    name: "taylor_green",
    scene: "taylor_green.json",
    refs: "taylor_green_vortex_2d",
    length_name: "L",
    reference_length: box_length,
    resolutions: [20, 40, 60],
    run,
};

const REYNOLDS: f64 = 100.0;
const T_MAX: f64 = 1.0;
/// Issue target: decay error <= 3 %.
const TARGET: f64 = 0.03;

fn box_length(scene: &Scene) -> f64 {
    scene.domain.max[0] - scene.domain.min[0]
}

/// The analytic velocity at `p` for U = 1 and t = 0 (L = 1, origin at the box's corner).
pub fn initial_velocity(p: &[f64], lo: [f64; 3], length: f64) -> [f64; 2] {
    let (x, y) = (2.0 * PI * (p[0] - lo[0]) / length, 2.0 * PI * (p[1] - lo[1]) / length);
    [-x.cos() * y.sin(), x.sin() * y.cos()]
}

fn run(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    let scene = &input.scene;
    let length = box_length(scene);
    let nu = scene.viscosity.coefficient;
    if (length / nu - REYNOLDS).abs() > 1e-6 * REYNOLDS {
        return Err(input.case_error(format!(
            "the reference is for Re = {REYNOLDS}; the scene has U L / nu = {}",
            length / nu
        )));
    }
    let table = input.refs.table("decay_factor_computed.csv")?;
    let (res, ts, factors) = (table.column("Re")?, table.column("t")?, table.column("umax_over_U")?);
    let reference: Vec<(f64, f64)> = res
        .iter()
        .zip(ts.iter().zip(&factors))
        .filter(|(re, (t, _))| (**re - REYNOLDS).abs() < 1e-9 && **t <= T_MAX + 1e-12)
        .map(|(_, (t, f))| (*t, *f))
        .collect();
    if reference.len() < 2 {
        return Err(input.case_error("decay_factor_computed.csv has no Re = 100 rows"));
    }

    let mut sim = Simulation::new(scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    let x = sim.download("x").map_err(|e| input.sim_error(e))?;
    let x = x.as_real().unwrap_or_default();
    let v: Vec<f64> = x
        .chunks(2)
        .flat_map(|p| initial_velocity(p, scene.domain.min, length))
        .collect();
    let m = sim.download("m").map_err(|e| input.sim_error(e))?;
    let m = m.as_real().unwrap_or_default();
    let speed0 = v.chunks(2).map(|c| c[0].hypot(c[1])).fold(0.0f64, f64::max);
    let energy0: f64 = v
        .chunks(2)
        .zip(m)
        .map(|(c, m)| 0.5 * m * (c[0] * c[0] + c[1] * c[1]))
        .sum();
    sim.upload("v", &HostData::Vec(v)).map_err(|e| input.sim_error(e))?;

    // Per step: (t, speed / speed0, energy / energy0).
    let mut series = vec![(0.0, 1.0, 1.0)];
    while sim.time() < T_MAX {
        let s = sim.step().map_err(|e| input.sim_error(e))?;
        series.push((s.time, s.max_speed / speed0, s.kinetic_energy / energy0));
    }
    let at = |t: f64, pick: fn(&(f64, f64, f64)) -> f64| {
        let k = series.partition_point(|p| p.0 < t).clamp(1, series.len() - 1);
        let (a, b) = (&series[k - 1], &series[k]);
        pick(a) + (pick(b) - pick(a)) * (t - a.0) / (b.0 - a.0)
    };
    let compared: Vec<&(f64, f64)> = reference.iter().filter(|(t, _)| *t > 0.0).collect();
    let worst = |pick: fn(&(f64, f64, f64)) -> f64, power: i32| {
        compared
            .iter()
            .map(|(t, f)| (at(*t, pick) / f.powi(power) - 1.0).abs())
            .fold(0.0f64, f64::max)
    };
    let speed_error = worst(|p| p.1, 1);
    let energy_error = worst(|p| p.2, 2);
    let energy_reference: Vec<(f64, f64)> = reference.iter().map(|(t, f)| (*t, f * f)).collect();
    Ok(CaseRun {
        measures: vec![
            Measure {
                name: "max speed decay",
                error: speed_error,
                target: TARGET,
                unit: Unit::Relative,
            },
            Measure {
                name: "kinetic energy decay",
                error: energy_error,
                target: TARGET,
                unit: Unit::Relative,
            },
        ],
        panels: vec![
            Panel {
                title: "max speed",
                x_label: "t",
                y_label: "u_max / U",
                reference: vec![Curve {
                    label: "exp(-8 pi^2 t / Re)".into(),
                    points: reference.clone(),
                }],
                simulated: Curve {
                    label: input.resolution.clone(),
                    points: series.iter().map(|p| (p.0, p.1)).collect(),
                },
            },
            Panel {
                title: "kinetic energy",
                x_label: "t",
                y_label: "E / E(0)",
                reference: vec![Curve {
                    label: "exp(-16 pi^2 t / Re)".into(),
                    points: energy_reference,
                }],
                simulated: Curve {
                    label: input.resolution.clone(),
                    points: series.iter().map(|p| (p.0, p.2)).collect(),
                },
            },
        ],
        particles: sim.particles(),
        steps: sim.steps(),
    })
}
