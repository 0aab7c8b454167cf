//! The 2-D dam break of Buchner 2002 (PhD thesis, TU Delft) as set up by Colagrossi &
//! Landrini 2003 (J. Comput. Phys. 191, 448-475): a column H high and 2 H long in a tank
//! 5.366 H long; the pressure on the wall facing the column at 0.2 H above the floor
//! (refs/dam_break_2d_buchner_2002_pressure, p* = p / (rho g H) over t* = t sqrt(g / H)).
//!
//! The gauge is the Shepard interpolation of the fluid pressures at the wall point, sampled
//! every step and averaged over a centred window of `SMOOTH_T`. Compared: the first peak, the
//! largest p* within `PEAK_WINDOW` after the impact's onset (the first p* >= `ONSET`), found
//! the same way in the simulated signal and in each of the two digitisations; the error is the
//! larger of the two.

use super::{Case, CaseInput, CaseRun, Curve, Measure, Panel, Snapshot, Unit, ValidateError};
use adasph_runtime::scene::{Scene, Shape};
use adasph_solvers::simulation::Simulation;

pub const CASE: Case = Case {
    name: "dam_break_buchner_pressure",
    scene: "dam_break_buchner.json",
    refs: "dam_break_2d_buchner_2002_pressure",
    length_name: "H",
    reference_length: column_height,
    resolutions: [20, 40, 60],
    run,
};

/// The tank length over H (Colagrossi & Landrini 2003) and the probe height over H (PySPH).
const TANK_LENGTH: f64 = 5.366;
const PROBE_HEIGHT: f64 = 0.2;
/// The compared signal ends here (the plateau after the first peak is plotted up to it).
const FIRST_PEAK_END: f64 = 4.0;
/// The impact's onset: the first p* at or above this (above the PySPH digitisation's scatter
/// of +-0.16 before the impact).
const ONSET: f64 = 0.2;
/// The first peak lies within this after the onset (0.25-0.3 in both digitisations).
const PEAK_WINDOW: f64 = 0.5;
/// DFSPH's pressure is the impulse a step needed: near the wall it comes in single-step spikes
/// with zeros between, so the gauge averages over a window well shorter than the measured rise
/// (0.2 in t*).
const SMOOTH_T: f64 = 0.1;
const TIME_TARGET: f64 = 0.2;
const MAGNITUDE_TARGET: f64 = 0.2;

const DIGITISATIONS: [(&str, &str); 2] = [
    (
        "pressure_probe_digitized_pysph.csv",
        "Buchner 2002 (PySPH digitisation)",
    ),
    (
        "pressure_probe_digitized_jaxsph.csv",
        "Buchner 2002 (jax-sph digitisation)",
    ),
];

fn column_height(scene: &Scene) -> f64 {
    scene.fluid[0].max[1] - scene.fluid[0].min[1]
}

/// The time and value of the largest value within `PEAK_WINDOW` after the first value >=
/// `ONSET`; NaN if there is no onset.
fn first_peak(series: &[(f64, f64)]) -> (f64, f64) {
    let Some(onset) = series.iter().find(|p| p.1 >= ONSET).map(|p| p.0) else {
        return (f64::NAN, f64::NAN);
    };
    series
        .iter()
        .filter(|p| p.0 >= onset && p.0 <= onset + PEAK_WINDOW)
        .fold((f64::NAN, f64::NEG_INFINITY), |m, p| if p.1 > m.1 { *p } else { m })
}

/// The centred moving average over `width` of a series sampled at uneven times.
fn smooth(series: &[(f64, f64)], width: f64) -> Vec<(f64, f64)> {
    let (mut lo, mut hi, mut sum) = (0usize, 0usize, 0.0);
    series
        .iter()
        .map(|&(t, _)| {
            while hi < series.len() && series[hi].0 <= t + 0.5 * width {
                sum += series[hi].1;
                hi += 1;
            }
            while series[lo].0 < t - 0.5 * width {
                sum -= series[lo].1;
                lo += 1;
            }
            (t, sum / (hi - lo) as f64)
        })
        .collect()
}

fn run(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    let scene = &input.scene;
    let block = &scene.fluid[0];
    let height = column_height(scene);
    let tank = scene.boundary.shapes.iter().find_map(|s| match s {
        Shape::Box {
            min,
            max,
            inverted: true,
        } => Some((*min, *max)),
        _ => None,
    });
    let Some((tank_min, tank_max)) = tank else {
        return Err(input.case_error("the scene has no tank (an inverted box)"));
    };
    if ((tank_max[0] - tank_min[0]) / height - TANK_LENGTH).abs() > 1e-3
        || ((block.max[0] - block.min[0]) / height - 2.0).abs() > 1e-6
    {
        return Err(input.case_error(format!(
            "the reference's set-up is a column 2 H long in a tank {TANK_LENGTH} H long"
        )));
    }
    let probe = [tank_max[0], tank_min[1] + PROBE_HEIGHT * height, 0.0];
    let (rho0, g) = (scene.rest_density, -scene.gravity[1]);
    let t_scale = (g / height).sqrt();
    let t_end = (FIRST_PEAK_END + SMOOTH_T) / t_scale;
    if scene.time.end < t_end {
        return Err(input.case_error(format!(
            "time.end = {} s ends before t* = {FIRST_PEAK_END}",
            scene.time.end
        )));
    }
    let mut references = Vec::new();
    for (file, label) in DIGITISATIONS {
        let points = input.refs.table(file)?.points("t_sqrt_g_over_H", "p_over_rho_g_H")?;
        references.push(Curve {
            label: label.into(),
            points,
        });
    }

    let mut sim = Simulation::new(scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    let mut raw = Vec::new();
    while sim.time() < t_end {
        sim.step().map_err(|e| input.sim_error(e))?;
        let snap = Snapshot::with_pressure(&mut sim).map_err(|e| input.sim_error(e))?;
        let p = snap.shepard_pressure(scene.kernel, scene.support_radius(), probe);
        raw.push((sim.time() * t_scale, p / (rho0 * g * height)));
    }
    let signal = smooth(&raw, SMOOTH_T);
    let (t_sim, p_sim) = first_peak(&signal);
    let (mut time_error, mut magnitude_error) = (0.0f64, 0.0f64);
    for r in &references {
        let (t_ref, p_ref) = first_peak(&r.points);
        time_error = time_error.max((t_sim - t_ref).abs());
        magnitude_error = magnitude_error.max((p_sim / p_ref - 1.0).abs());
    }
    let particles = sim.particles();
    Ok(CaseRun {
        measures: vec![
            Measure {
                name: "first peak time",
                error: time_error,
                target: TIME_TARGET,
                unit: Unit::Absolute,
            },
            Measure {
                name: "first peak p*",
                error: magnitude_error,
                target: MAGNITUDE_TARGET,
                unit: Unit::Relative,
            },
        ],
        panels: vec![Panel {
            title: "wall pressure at 0.2 H",
            x_label: "t* = t sqrt(g / H)",
            y_label: "p / (rho g H)",
            reference: references
                .into_iter()
                .map(|mut c| {
                    c.points.retain(|p| p.0 <= FIRST_PEAK_END);
                    c
                })
                .collect(),
            simulated: Curve {
                label: input.resolution.clone(),
                points: signal,
            },
        }],
        particles,
        steps: sim.steps(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moving_average_and_peak() {
        let s: Vec<(f64, f64)> = (0..11)
            .map(|k| (k as f64 * 0.1, if k == 5 { 3.0 } else { 0.0 }))
            .collect();
        let m = smooth(&s, 0.25);
        assert!((m[5].1 - 1.0).abs() < 1e-12, "{:?}", m[5]);
        assert_eq!(first_peak(&s), (0.5, 3.0));
        // A later, higher value is not the first peak.
        let mut late = s.clone();
        late.push((1.2, 5.0));
        assert_eq!(first_peak(&late), (0.5, 3.0));
        assert!(first_peak(&[(0.0, 0.0)]).0.is_nan());
    }
}
