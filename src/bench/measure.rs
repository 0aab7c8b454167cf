//! One timed run of a configuration: the scene built at its resolution, the simulation set
//! up (timed) and stepped to its end (each step timed); the statistics of every step are
//! summed. The 2-D dam break is run by the validation case itself
//! ([`dam_break_front::run_stepping`]), which samples the surge front between the steps, so
//! the sampling is not in the wall time. A divergence, a failure or a panic is the run's
//! error, not the bench's.

use super::{BenchError, BenchScene, Config, Machine, Resolution};
use crate::validate::{self, CaseInput, CaseRefs, Refs, dam_break_front};
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::{Simulation, SimulationError, StepStats};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the runs read: the scenes and the Martin & Moyce reference tables.
pub struct Inputs {
    pub case: &'static validate::Case,
    /// scenes/validation.
    pub validation_scenes: PathBuf,
    /// scenes/dam_break_3d.json.
    pub scene_3d: PathBuf,
    pub refs: Option<CaseRefs>,
    /// Why the front error is not measured (no refs folder).
    pub refs_missing: Option<String>,
}

impl Inputs {
    pub fn locate() -> Result<Inputs, BenchError> {
        let case = validate::case("dam_break_martin_moyce")?;
        let validation_scenes = validate::scenes_dir()?;
        let scene_3d = validation_scenes
            .parent()
            .map_or_else(|| PathBuf::from("scenes"), |p| p.to_path_buf())
            .join("dam_break_3d.json");
        let (refs, refs_missing) = match Refs::locate(None).and_then(|r| r.case(case.refs)) {
            Ok(r) => (Some(r), None),
            Err(e) => (None, Some(e.to_string())),
        };
        Ok(Inputs {
            case,
            validation_scenes,
            scene_3d,
            refs,
            refs_missing,
        })
    }
}

/// One run's figures.
#[derive(Clone, Debug, Default)]
pub struct RunOutcome {
    /// Set-up plus steps (s).
    pub wall_s: f64,
    /// `Simulation::new` (s): sampling, boundary, pipelines.
    pub setup_s: f64,
    /// The steps alone (s).
    pub step_s: f64,
    pub steps: u64,
    pub particles: usize,
    /// The simulated time reached (s).
    pub simulated_s: f64,
    pub particle_spacing: f64,
    pub pressure_iterations_mean: f64,
    pub divergence_iterations_mean: f64,
    /// The mean over the steps of `density_error_percent`.
    pub density_error_mean_percent: f64,
    /// Martin & Moyce's surge front, mean |Z - Z_ref| (2-D with refs only).
    pub front_error: Option<f64>,
    /// The divergence or failure that ended the run.
    pub error: Option<String>,
}

impl RunOutcome {
    /// The line the bench prints per run.
    pub fn line(&self, c: &Config, machine: &Machine) -> String {
        format!(
            "{:<12} {:<9} {:<20} {:<16} {:>6} particles {:>6} steps  wall {:>8.3} s (set-up {:.3} s)  iterations {:.2} + {:.2}  density error {:.4} %  front error {}{}",
            c.scene.name(),
            c.resolution.label(),
            c.solver_label(),
            machine.backend_label(c.backend),
            self.particles,
            self.steps,
            self.wall_s,
            self.setup_s,
            self.pressure_iterations_mean,
            self.divergence_iterations_mean,
            self.density_error_mean_percent,
            self.front_error.map_or("-".into(), |e| format!("{e:.4}")),
            self.error.as_ref().map_or(String::new(), |e| format!("  [{e}]")),
        )
    }
}

/// The steps' statistics, summed.
#[derive(Default)]
struct Tally {
    steps: u64,
    step_time: Duration,
    pressure_iterations: u64,
    divergence_iterations: u64,
    density_error_sum: f64,
}

impl Tally {
    fn step(&mut self, sim: &mut Simulation) -> Result<StepStats, SimulationError> {
        let start = Instant::now();
        let s = sim.step();
        self.step_time += start.elapsed();
        let s = s?;
        self.steps += 1;
        self.pressure_iterations += u64::from(s.pressure_iterations);
        self.divergence_iterations += u64::from(s.divergence_iterations);
        self.density_error_sum += s.density_error_percent;
        Ok(s)
    }

    fn mean(&self, sum: f64) -> f64 {
        if self.steps == 0 { 0.0 } else { sum / self.steps as f64 }
    }
}

/// The configuration's scene: the resolution, the solver and its tolerance as overrides.
pub fn scene(c: &Config, inputs: &Inputs) -> Result<Scene, BenchError> {
    let mut sets = vec![format!("solver.kind=\"{}\"", c.solver)];
    if let Some(t) = c.tolerance {
        sets.push(format!("solver.density_tolerance_percent={t}"));
    }
    if let Some(end) = c.end {
        sets.push(format!("time.end={end}"));
    }
    match (c.scene, c.resolution) {
        (BenchScene::DamBreak2d, Resolution::PerWidth(n)) => {
            // The validation's resolution scaling, then the solver on top.
            let at = validate::scene_at(inputs.case, &inputs.validation_scenes, n)?;
            sets.push(format!("particle_spacing={:e}", at.particle_spacing));
            sets.push(format!("time.dt_max={:e}", at.time.dt_max));
            Ok(Scene::load(&inputs.validation_scenes.join(inputs.case.scene), &sets)?)
        }
        (_, Resolution::Radius(r)) => {
            sets.push(format!("particle_radius={r}"));
            Ok(Scene::load(&inputs.scene_3d, &sets)?)
        }
        (BenchScene::DamBreak3d, Resolution::PerWidth(_)) => {
            unreachable!("the 3-D scene's resolutions are particle radii")
        }
    }
}

/// One run of `c`; never fails: a failure is the outcome's `error`.
pub fn run_once(c: &Config, inputs: &Inputs) -> RunOutcome {
    let mut out = RunOutcome::default();
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_into(c, inputs, &mut out)));
    match result {
        Ok(Ok(())) => {}
        Ok(Err(e)) => out.error = Some(e),
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            out.error = Some(format!("panicked: {what}"));
        }
    }
    out.wall_s = out.setup_s + out.step_s;
    out
}

fn run_into(c: &Config, inputs: &Inputs, out: &mut RunOutcome) -> Result<(), String> {
    let scene = scene(c, inputs).map_err(|e| e.to_string())?;
    out.particle_spacing = scene.particle_spacing;
    let start = Instant::now();
    let built = Simulation::new(scene.clone(), c.backend);
    out.setup_s = start.elapsed().as_secs_f64();
    let mut sim = built.map_err(|e| e.to_string())?;
    out.particles = sim.particles();
    let mut tally = Tally::default();
    let result: Result<(), String> = match (&inputs.refs, c.scene) {
        (Some(refs), BenchScene::DamBreak2d) => {
            let input = CaseInput {
                case: inputs.case,
                scene,
                refs,
                backend: c.backend,
                resolution: c.resolution.label(),
            };
            dam_break_front::run_stepping(&input, &mut sim, dam_break_front::Window::FrontAndHeight, &mut |sim| {
                tally.step(sim).map(drop)
            })
            .map(|run| {
                out.front_error = run
                    .measures
                    .iter()
                    .find(|m| m.name.starts_with("front"))
                    .map(|m| m.error);
            })
            .map_err(|e| e.to_string())
        }
        _ => {
            let end = scene.time.end;
            let mut r = Ok(());
            while sim.time() < end - 1e-12 {
                if let Err(e) = tally.step(&mut sim) {
                    r = Err(e.to_string());
                    break;
                }
            }
            r
        }
    };
    out.step_s = tally.step_time.as_secs_f64();
    out.steps = tally.steps;
    out.simulated_s = sim.time();
    out.pressure_iterations_mean = tally.mean(tally.pressure_iterations as f64);
    out.divergence_iterations_mean = tally.mean(tally.divergence_iterations as f64);
    out.density_error_mean_percent = tally.mean(tally.density_error_sum);
    result
}
