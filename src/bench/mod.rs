//! `adasph bench`: run time against error (docs/benchmarks.md). Every solver (WCSPH, IISPH,
//! DFSPH), density tolerance (IISPH and DFSPH; WCSPH has none), resolution and backend runs
//! the 2-D dam break of Martin & Moyce (the validation scene, scaled by
//! [`crate::validate::scene_at`], scored by its surge-front error) and the 3-D dam break
//! (scenes/dam_break_3d.json at several particle radii). Each configuration runs
//! `repeats` times, in rounds (every configuration once, then again), so that load that
//! drifts over the bench spreads over all of them; the table gives the median wall time and
//! the spread. A configuration that diverges or fails is a row with its error.
//!
//! - `machine.rs`: the machine (CPU model, cores, rayon threads, GPU adapter);
//! - `measure.rs`: one timed run of a configuration;
//! - `report.rs`: a row per configuration, bench.csv and bench.md;
//! - `pareto.rs`: the Pareto front of error against wall time and pareto.png.

mod machine;
mod measure;
mod pareto;
mod report;

pub use machine::{Machine, load_average};
pub use measure::RunOutcome;
pub use pareto::{ParetoPanel, pareto_front, plot_pareto};
pub use report::{BenchReport, CSV_HEADER, Row};

use crate::validate::ValidateError;
use adasph_runtime::BackendSelector;
use adasph_runtime::scene::SceneError;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Scene(Box<SceneError>),
    #[error(transparent)]
    Validate(Box<ValidateError>),
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("plot {}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
    #[error("no GPU adapter with ADASPH_REQUIRE_GPU=1: {0}")]
    GpuRequired(String),
}

impl From<SceneError> for BenchError {
    fn from(e: SceneError) -> Self {
        BenchError::Scene(Box::new(e))
    }
}

impl From<ValidateError> for BenchError {
    fn from(e: ValidateError) -> Self {
        BenchError::Validate(Box::new(e))
    }
}

pub struct BenchOptions {
    /// Tiny scenes, short end times (about 1-2 minutes on 2 cores).
    pub quick: bool,
    pub out: PathBuf,
}

pub const SOLVERS: [&str; 3] = ["wcsph", "iisph", "dfsph"];
/// `solver.density_tolerance_percent` of IISPH and DFSPH.
pub const TOLERANCES: [f64; 4] = [0.01, 0.05, 0.1, 0.5];
/// Timed runs per configuration.
pub const REPEATS: usize = 3;

/// The benchmark scenes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchScene {
    /// scenes/validation/dam_break_martin_moyce.json, run to the last reference time.
    DamBreak2d,
    /// scenes/dam_break_3d.json.
    DamBreak3d,
}

impl BenchScene {
    pub fn name(self) -> &'static str {
        match self {
            BenchScene::DamBreak2d => "dam_break_2d",
            BenchScene::DamBreak3d => "dam_break_3d",
        }
    }
}

/// A resolution: particles per column width a (2-D, [`validate::scene_at`]) or a particle
/// radius (3-D).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Resolution {
    PerWidth(u32),
    Radius(f64),
}

impl Resolution {
    pub fn label(self) -> String {
        match self {
            Resolution::PerWidth(n) => format!("a/dx={n}"),
            Resolution::Radius(r) => format!("r={r}"),
        }
    }
}

/// One configuration of the bench.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    pub scene: BenchScene,
    pub solver: &'static str,
    /// The density tolerance in percent; `None` for WCSPH.
    pub tolerance: Option<f64>,
    pub resolution: Resolution,
    pub backend: BackendSelector,
    /// The simulated time (3-D); `None` = the case's own end (2-D: the last reference time).
    pub end: Option<f64>,
}

impl Config {
    /// `solver tolerance` as the tables show it.
    pub fn solver_label(&self) -> String {
        match self.tolerance {
            Some(t) => format!("{} {t} %", self.solver),
            None => format!("{} (no tolerance)", self.solver),
        }
    }
}

/// The scenes at their resolutions: (scene, resolution, end time, also on the gpu).
///
/// The 2-D dam break runs to the last time of the Martin & Moyce tables (0.565 s) at 10, 15
/// and 20 particles per column width a (the validation's 40 and 60 cost too much: one WCSPH
/// run at 40 took 217 s on 2 cores). The 3-D dam break runs 0.5 s of the benchmark's 1 s
/// at particle radii 0.05, 0.035, 0.025 and the benchmark's 0.017857, so that the whole bench
/// stays within about 40 minutes on 2 cores. The gpu backend (lavapipe, where there is no GPU,
/// 3-20 times slower than cpu per step) runs the coarsest resolution of each scene. `--quick`:
/// the 2-D dam break at 10 per a on the cpu, the 3-D one at radii 0.1 and 0.07 for 0.2 s on
/// both.
fn plan(quick: bool) -> Vec<(BenchScene, Resolution, Option<f64>, bool)> {
    use BenchScene::{DamBreak2d, DamBreak3d};
    use Resolution::{PerWidth, Radius};
    if quick {
        vec![
            (DamBreak2d, PerWidth(10), None, false),
            (DamBreak3d, Radius(0.1), Some(0.2), true),
            (DamBreak3d, Radius(0.07), Some(0.2), true),
        ]
    } else {
        vec![
            (DamBreak2d, PerWidth(10), None, true),
            (DamBreak2d, PerWidth(15), None, false),
            (DamBreak2d, PerWidth(20), None, false),
            (DamBreak3d, Radius(0.05), Some(0.5), true),
            (DamBreak3d, Radius(0.035), Some(0.5), false),
            (DamBreak3d, Radius(0.025), Some(0.5), false),
            (DamBreak3d, Radius(0.017857), Some(0.5), false),
        ]
    }
}

/// Every configuration of the bench, in the order it runs: scene, resolution, solver and
/// tolerance, backend (`gpu` only when `gpu` is true, and only where [`plan`] says).
pub fn matrix(quick: bool, gpu: bool) -> Vec<Config> {
    let settings: Vec<(&'static str, Option<f64>)> = SOLVERS
        .iter()
        .flat_map(|&s| {
            if s == "wcsph" {
                vec![(s, None)]
            } else {
                TOLERANCES.iter().map(|&t| (s, Some(t))).collect()
            }
        })
        .collect();
    let mut out = Vec::new();
    for (scene, resolution, end, on_gpu) in plan(quick) {
        let mut backends = vec![BackendSelector::Cpu];
        if gpu && on_gpu {
            backends.push(BackendSelector::Gpu);
        }
        for &(solver, tolerance) in &settings {
            for &backend in &backends {
                out.push(Config {
                    scene,
                    solver,
                    tolerance,
                    resolution,
                    backend,
                    end,
                });
            }
        }
    }
    out
}

/// Run the bench: the machine at the top of `log`, one line per run, the table at the end;
/// bench.csv, bench.md and pareto.png in `options.out`.
pub fn run(options: &BenchOptions, log: &mut dyn Write) -> Result<BenchReport, BenchError> {
    std::fs::create_dir_all(&options.out).map_err(|source| BenchError::Io {
        path: options.out.clone(),
        source,
    })?;
    let machine = Machine::detect()?;
    let inputs = measure::Inputs::locate()?;
    let configs = matrix(options.quick, machine.gpu.is_some());
    let _ = writeln!(
        log,
        "adasph bench{}: {} configurations x {REPEATS} runs, output {}",
        if options.quick { " --quick" } else { "" },
        configs.len(),
        options.out.display()
    );
    for line in machine.lines() {
        let _ = writeln!(log, "{line}");
    }
    if let Some(why) = &inputs.refs_missing {
        let _ = writeln!(log, "front error not measured: {why}");
    }
    let _ = log.flush();
    let mut runs: Vec<Vec<RunOutcome>> = vec![Vec::new(); configs.len()];
    for round in 1..=REPEATS {
        for (config, done) in configs.iter().zip(runs.iter_mut()) {
            // A configuration that failed is not timed again.
            if done.first().is_some_and(|o| o.error.is_some()) {
                continue;
            }
            let o = measure::run_once(config, &inputs);
            let _ = writeln!(log, "run {round}/{REPEATS} {}", o.line(config, &machine));
            let _ = log.flush();
            done.push(o);
        }
    }
    let rows: Vec<Row> = configs
        .iter()
        .zip(&runs)
        .map(|(c, r)| Row::from_runs(*c, r, &machine))
        .collect();
    let report = BenchReport {
        quick: options.quick,
        machine,
        rows,
        load_end: load_average(),
    };
    report.write(&options.out)?;
    let png = options.out.join("pareto.png");
    plot_pareto(&report.panels(), &png).map_err(|message| BenchError::Plot { path: png, message })?;
    let _ = writeln!(log, "\n{}", report.markdown());
    Ok(report)
}
