//! The 2-D dam break of Martin & Moyce 1952 (Phil. Trans. R. Soc. A 244, 312-324), n^2 = 2:
//! a column of width a and height n^2 a collapses onto a dry floor
//! (refs/dam_break_2d_martin_moyce_1952).
//!
//! Compared: the surge front Z = x / a over T = n t sqrt(g / a) (their Table 2, T <= 3) and
//! the residual height at the back wall H = eta / (n^2 a) over tau = t sqrt(g / a) (no n;
//! Table 6), each by the mean absolute error at the tabulated times.
//!
//! Robust front: a particle counts only if at least `MIN_NEIGHBOURS` other fluid particles lie
//! within 2 dx, so a droplet of one or two particles thrown ahead does not move the front,
//! while the tongue along the floor (two or more layers) does. Front and height are the
//! outermost counted centre plus dx / 2 (a particle stands for a cell of the lattice: at
//! t = 0 this gives Z = 1 and H = 1 exactly).

use super::{Case, CaseInput, CaseRun, Curve, Measure, Panel, Snapshot, Unit, ValidateError};
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::{Simulation, SimulationError};

pub const CASE: Case = Case {
    name: "dam_break_martin_moyce",
    scene: "dam_break_martin_moyce.json",
    refs: "dam_break_2d_martin_moyce_1952",
    length_name: "a",
    reference_length: column_width,
    resolutions: [20, 40, 60],
    run,
};

/// The same column with spatial adaptivity (alpha = 16, SDF walls, a graded start;
/// docs/adaptivity.md): the resolution is that of its finest particles, and the particle
/// count reported is the largest the run held.
pub const ADAPTIVE_CASE: Case = Case {
    name: "dam_break_martin_moyce_adaptive",
    scene: "dam_break_martin_moyce_adaptive.json",
    ..CASE
};

/// The column over the front's window alone (Table 2, T <= 3: t <= 0.16 s at a = 2.25 in),
/// for the comparisons that score the front only (the adaptivity issue's acceptance); the run
/// ends at the last compared front time, before the layer thins.
pub const FRONT_CASE: Case = Case {
    name: "dam_break_martin_moyce_front",
    run: run_front,
    ..CASE
};

/// [`ADAPTIVE_CASE`] over the front's window alone ([`FRONT_CASE`]).
pub const ADAPTIVE_FRONT_CASE: Case = Case {
    name: "dam_break_martin_moyce_adaptive_front",
    run: run_front,
    ..ADAPTIVE_CASE
};

/// What a run compares, and so how long it runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Window {
    /// The front (to T = 3) and the residual height (to tau = 7.4, t = 0.565 s).
    FrontAndHeight,
    /// The front alone, to its last compared time.
    Front,
}

const MIN_NEIGHBOURS: u32 = 3;
/// Table 2 is compared up to T = 3 (later the front thins to a few particles).
const FRONT_T_MAX: f64 = 3.0;
const FRONT_TARGET: f64 = 0.1;
const HEIGHT_TARGET: f64 = 0.03;
/// The front and the height are sampled this often (s); compared values interpolate linearly.
const SAMPLE_DT: f64 = 0.002;

fn column_width(scene: &Scene) -> f64 {
    scene.fluid[0].max[0] - scene.fluid[0].min[0]
}

/// Linear interpolation in a series sorted by time.
fn at(series: &[(f64, f64)], t: f64) -> f64 {
    let k = series.partition_point(|p| p.0 < t);
    if k == 0 {
        return series.first().map_or(f64::NAN, |p| p.1);
    }
    if k == series.len() {
        return f64::NAN;
    }
    let (a, b) = (series[k - 1], series[k]);
    a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0)
}

fn mean_abs_error(series: &[(f64, f64)], reference: &[(f64, f64)]) -> f64 {
    reference.iter().map(|&(t, v)| (at(series, t) - v).abs()).sum::<f64>() / reference.len() as f64
}

fn run(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    let mut sim = Simulation::new(input.scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    run_stepping(input, &mut sim, Window::FrontAndHeight, &mut |sim| sim.step().map(drop))
}

fn run_front(input: &CaseInput) -> Result<CaseRun, ValidateError> {
    let mut sim = Simulation::new(input.scene.clone(), input.backend).map_err(|e| input.sim_error(e))?;
    run_stepping(input, &mut sim, Window::Front, &mut |sim| sim.step().map(drop))
}

/// The case on `sim` (built from `input.scene`), advanced by `step` (`adasph bench` times
/// the steps and keeps their statistics; the sampling of the front is not in a step).
pub(crate) fn run_stepping(
    input: &CaseInput,
    sim: &mut Simulation,
    window: Window,
    step: &mut dyn FnMut(&mut Simulation) -> Result<(), SimulationError>,
) -> Result<CaseRun, ValidateError> {
    let scene = &input.scene;
    let block = &scene.fluid[0];
    let a = column_width(scene);
    let n2 = (block.max[1] - block.min[1]) / a;
    let (x0, y0, dx) = (block.min[0], block.min[1], scene.particle_spacing);
    let g = -scene.gravity[1];
    let front_table = input.refs.table("surge_front_n2_a2.25in_table.csv")?;
    let front_ref: Vec<(f64, f64)> = front_table
        .points("T", "Z")?
        .into_iter()
        .filter(|p| p.0 <= FRONT_T_MAX)
        .collect();
    let height_ref = input
        .refs
        .table("residual_column_height_n2_a2.25in_table.csv")?
        .points("tau", "H")?;
    let figure = input
        .refs
        .table("surge_front_n2_a2.25in_fig3_digitized_pysph.csv")?
        .points("T", "Z")?;
    if (n2 - 2.0).abs() > 1e-6 {
        return Err(input.case_error(format!("the tables are for n^2 = 2; the scene's column has n^2 = {n2}")));
    }
    let t_scale = (g / a).sqrt();
    let front_scale = (n2 * g / a).sqrt();
    let front_end = front_ref.last().map_or(0.0, |p| p.0) / front_scale;
    let needed = match window {
        Window::FrontAndHeight => front_end.max(height_ref.last().map_or(0.0, |p| p.0) / t_scale),
        Window::Front => front_end,
    };
    if scene.time.end < needed {
        return Err(input.case_error(format!(
            "time.end = {} s ends before the last reference time {needed:.3} s",
            scene.time.end
        )));
    }

    let mut front = Vec::new();
    let mut height = Vec::new();
    let mut next = 0.0;
    let mut particles = 0;
    loop {
        particles = particles.max(sim.particles());
        let last = sim.time() >= needed;
        if last || sim.time() >= next - 1e-12 {
            let snap = Snapshot::positions(sim).map_err(|e| input.sim_error(e))?;
            let counts = snap.neighbour_counts(2.0 * dx);
            let (mut x_max, mut y_max) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
            for (k, &c) in counts.iter().enumerate() {
                let x = snap.position(k);
                if c >= MIN_NEIGHBOURS {
                    x_max = x_max.max(x[0]);
                    if x[0] - x0 < 2.0 * dx {
                        y_max = y_max.max(x[1]);
                    }
                }
            }
            let t = sim.time();
            front.push((t * front_scale, (x_max + 0.5 * dx - x0) / a));
            height.push((t * t_scale, (y_max + 0.5 * dx - y0) / (n2 * a)));
            next += SAMPLE_DT;
        }
        if last {
            break;
        }
        step(sim).map_err(|e| input.sim_error(e))?;
    }
    let front_plot: Vec<(f64, f64)> = front.iter().copied().filter(|p| p.0 <= FRONT_T_MAX + 0.5).collect();
    let mut measures = vec![Measure {
        name: "front Z mean abs",
        error: mean_abs_error(&front, &front_ref),
        target: FRONT_TARGET,
        unit: Unit::Absolute,
    }];
    let mut panels = vec![Panel {
        title: "surge front",
        x_label: "T = t sqrt(2 g / a)",
        y_label: "Z = x / a",
        reference: vec![
            Curve {
                label: "Martin & Moyce Table 2".into(),
                points: front_ref,
            },
            Curve {
                label: "M&M Fig. 3 (digitised)".into(),
                points: figure.into_iter().filter(|p| p.0 <= FRONT_T_MAX + 0.5).collect(),
            },
        ],
        simulated: Curve {
            label: input.resolution.clone(),
            points: front_plot,
        },
    }];
    if window == Window::FrontAndHeight {
        measures.push(Measure {
            name: "height H mean abs",
            error: mean_abs_error(&height, &height_ref),
            target: HEIGHT_TARGET,
            unit: Unit::Absolute,
        });
        panels.push(Panel {
            title: "residual height",
            x_label: "tau = t sqrt(g / a)",
            y_label: "H = eta / (2 a)",
            reference: vec![Curve {
                label: "Martin & Moyce Table 6".into(),
                points: height_ref,
            }],
            simulated: Curve {
                label: input.resolution.clone(),
                points: height,
            },
        });
    }
    Ok(CaseRun {
        measures,
        panels,
        particles,
        steps: sim.steps(),
    })
}
