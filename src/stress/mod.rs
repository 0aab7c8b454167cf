//! `adasph stress`: numerical stability per solver and boundary kind (docs/stability.md).
//! Each case runs the scenes in scenes/stress/ under a stress and reports what it found; an
//! unstable run is a finding in the table, never an error of the command.

mod bad_states;
mod cfl_sweep;
mod impact;
mod long_run;
mod plot;
mod precision;
mod report;
mod trial;

pub use report::{CSV_HEADER, Finding, StressReport};
pub use trial::{Sample, Stop, Trial, TrialOutcome};

use adasph_runtime::scene::{Scene, SceneError};
use adasph_solvers::simulation::SimulationError;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum StressError {
    #[error(transparent)]
    Scene(Box<SceneError>),
    #[error("{case} ({solver}, {boundary}): {source}")]
    Simulation {
        case: &'static str,
        solver: &'static str,
        boundary: &'static str,
        source: Box<SimulationError>,
    },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("plot {path}: {message}")]
    Plot { path: PathBuf, message: String },
}

impl From<SceneError> for StressError {
    fn from(e: SceneError) -> Self {
        StressError::Scene(Box::new(e))
    }
}

pub struct StressOptions {
    /// One coarse, short variant of every case (about a minute on 2 cores).
    pub quick: bool,
    pub out: PathBuf,
    /// The folder of the stress scenes (scenes/stress).
    pub scenes: PathBuf,
}

/// A solver and a boundary kind, as scene overrides.
#[derive(Clone, Copy, Debug)]
pub struct Combination {
    pub solver: &'static str,
    pub boundary: &'static str,
}

pub const SOLVERS: [&str; 3] = ["wcsph", "iisph", "dfsph"];
pub const BOUNDARIES: [&str; 2] = ["particles", "sdf"];

impl Combination {
    pub fn all() -> Vec<Combination> {
        SOLVERS
            .iter()
            .flat_map(|&solver| BOUNDARIES.iter().map(move |&boundary| Combination { solver, boundary }))
            .collect()
    }
}

/// What every case gets: the options, the combination, a scene loader.
pub struct CaseContext<'a> {
    pub options: &'a StressOptions,
    pub combination: Combination,
}

impl CaseContext<'_> {
    /// The stress scene `file` for this combination, with `more` overrides. The quick run
    /// multiplies the spacing by `quick_coarsening`. With SDF walls the first block is
    /// sampled `inset`, as docs/solvers.md recommends (a block tiling its box from the walls
    /// starts compressed against them).
    pub fn scene(&self, file: &str, more: &[String], quick_coarsening: f64) -> Result<Scene, StressError> {
        let path = self.options.scenes.join(file);
        let text = std::fs::read_to_string(&path).map_err(|source| StressError::Io {
            path: path.clone(),
            source,
        })?;
        let name = path.display().to_string();
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut sets = vec![
            format!("solver.kind=\"{}\"", self.combination.solver),
            format!("boundary.method=\"{}\"", self.combination.boundary),
        ];
        if self.combination.boundary == "sdf" {
            sets.push("fluid[0].sampling=\"inset\"".into());
        }
        if self.options.quick && quick_coarsening != 1.0 {
            let spacing = Scene::from_json(&text, &name, dir, &[])?.particle_spacing;
            sets.push(format!("particle_spacing={}", quick_coarsening * spacing));
        }
        sets.extend(more.iter().cloned());
        Ok(Scene::from_json(&text, &name, dir, &sets)?)
    }

    pub fn failed(&self, case: &'static str) -> impl FnOnce(SimulationError) -> StressError + '_ {
        move |source| StressError::Simulation {
            case,
            solver: self.combination.solver,
            boundary: self.combination.boundary,
            source: Box::new(source),
        }
    }

    /// A finding of this combination.
    pub fn finding(&self, case: &'static str, setting: impl Into<String>, o: &TrialOutcome) -> Finding {
        Finding::from_outcome(case, self.combination, setting.into(), o)
    }
}

/// Run every case for every combination; print one line per finding to `log`; write
/// stress.csv and stress.md (and the plots) to `options.out`.
pub fn run(options: &StressOptions, log: &mut dyn Write) -> Result<StressReport, StressError> {
    std::fs::create_dir_all(&options.out).map_err(|source| StressError::Io {
        path: options.out.clone(),
        source,
    })?;
    let mut report = StressReport::new(options.quick);
    let _ = writeln!(
        log,
        "adasph stress{}: {} threads, scenes in {}",
        if options.quick { " --quick" } else { "" },
        rayon_threads(),
        options.scenes.display()
    );
    for combination in Combination::all() {
        let ctx = CaseContext { options, combination };
        let mut found = Vec::new();
        found.extend(cfl_sweep::run(&ctx, &mut report)?);
        found.extend(long_run::run(&ctx, &mut report)?);
        found.extend(impact::run(&ctx)?);
        found.extend(bad_states::run(&ctx)?);
        found.extend(precision::run(&ctx, &mut report)?);
        for f in found {
            let _ = writeln!(log, "{}", f.line());
            report.findings.push(f);
        }
    }
    report.write(&options.out)?;
    Ok(report)
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}
