//! `adasph validate`: validation cases run from the scene files in scenes/validation/ and
//! compared with reference data nobody here wrote (../shared/refs, read at run time).
//!
//! A [`Case`] names its scene, its refs folder, three resolutions (particles per reference
//! length, coarse to fine) and a function that runs one resolution and returns its
//! [`Measure`]s (error against a target) and the compared curves. The runner prints one line
//! per case, resolution and measure, the observed order of each measure over the
//! resolutions, writes the compared series as CSV and one PNG per case, and reports the
//! cases that miss a target. A new case is one file with a `pub const CASE` added to
//! [`CASES`].

mod channel_startup;
mod convergence;
pub(crate) mod dam_break_front;
mod hydrostatic;
mod lid_driven_cavity;
pub(crate) mod plot;
mod refs;
mod report;
mod snapshot;
mod taylor_green;
mod wall_pressure;

pub use convergence::observed_order;
pub use refs::{CaseRefs, REFS_ENV, RefTable, Refs};
pub use report::{CaseSummary, Summary};
pub use snapshot::Snapshot;

use adasph_runtime::BackendSelector;
use adasph_runtime::scene::{Scene, SceneError};
use adasph_solvers::simulation::SimulationError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum ValidateError {
    #[error(
        "reference data not found (tried {tried}); give --refs DIR or set {}",
        refs::REFS_ENV
    )]
    RefsMissing { tried: String },
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    #[error("{}:{line}: {message}", path.display())]
    RefFormat {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("unknown validation case `{name}`; cases: {known}")]
    UnknownCase { name: String, known: String },
    #[error(transparent)]
    Scene(Box<SceneError>),
    #[error("{case} at {resolution}: {source}")]
    Simulation {
        case: &'static str,
        resolution: String,
        source: Box<SimulationError>,
    },
    #[error("{case}: {message}")]
    Case { case: &'static str, message: String },
    #[error("plot {}: {message}", path.display())]
    Plot { path: PathBuf, message: String },
}

impl From<SceneError> for ValidateError {
    fn from(e: SceneError) -> Self {
        ValidateError::Scene(Box::new(e))
    }
}

/// How an error is shown and compared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// A fraction, shown in percent.
    Relative,
    /// A value in the reference's own (dimensionless) units.
    Absolute,
}

impl Unit {
    pub fn show(self, v: f64) -> String {
        match self {
            Unit::Relative => format!("{:.3} %", 100.0 * v),
            Unit::Absolute => format!("{v:.4}"),
        }
    }
}

/// One compared quantity of one run: `error` must be at most `target`.
#[derive(Clone, Debug, PartialEq)]
pub struct Measure {
    pub name: &'static str,
    pub error: f64,
    pub target: f64,
    pub unit: Unit,
}

impl Measure {
    pub fn passes(&self) -> bool {
        self.error.is_finite() && self.error <= self.target
    }
}

/// A named series of (x, y) points.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// One plot panel of a run: the reference curves and this run's simulated curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    pub title: &'static str,
    pub x_label: &'static str,
    pub y_label: &'static str,
    pub reference: Vec<Curve>,
    pub simulated: Curve,
}

/// What one resolution of a case gives.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseRun {
    pub measures: Vec<Measure>,
    pub panels: Vec<Panel>,
    pub particles: usize,
    pub steps: u64,
}

/// The input of one resolution of a case: its scene at that resolution.
pub struct CaseInput<'a> {
    pub case: &'static Case,
    pub scene: Scene,
    pub refs: &'a CaseRefs,
    pub backend: BackendSelector,
    /// The resolution's label, e.g. `H/dx=20`.
    pub resolution: String,
}

impl CaseInput<'_> {
    /// The simulation error of this case and resolution.
    pub fn sim_error(&self, source: SimulationError) -> ValidateError {
        ValidateError::Simulation {
            case: self.case.name,
            resolution: self.resolution.clone(),
            source: Box::new(source),
        }
    }
    pub fn case_error(&self, message: impl Into<String>) -> ValidateError {
        ValidateError::Case {
            case: self.case.name,
            message: message.into(),
        }
    }
}

/// A validation case.
pub struct Case {
    pub name: &'static str,
    /// The scene file in scenes/validation/.
    pub scene: &'static str,
    /// The folder in the refs.
    pub refs: &'static str,
    /// The reference length's symbol in `L/dx`, e.g. `H` or `a`.
    pub length_name: &'static str,
    /// The length that the resolutions divide, read from the scene.
    pub reference_length: fn(&Scene) -> f64,
    /// Particles per reference length, coarse to fine; `--quick` runs the first.
    pub resolutions: [u32; 3],
    pub run: fn(&CaseInput) -> Result<CaseRun, ValidateError>,
}

/// Every case, in the order they run.
pub const CASES: &[&Case] = &[
    &hydrostatic::CASE_2D,
    &hydrostatic::CASE_3D,
    &dam_break_front::CASE,
    &dam_break_front::ADAPTIVE_CASE,
    &dam_break_front::FRONT_CASE,
    &dam_break_front::ADAPTIVE_FRONT_CASE,
    &wall_pressure::CASE,
    &taylor_green::CASE,
    &channel_startup::POISEUILLE,
    &channel_startup::COUETTE,
    &lid_driven_cavity::CASE_RE100,
    &lid_driven_cavity::CASE_RE1000,
];

/// The case named `name`.
pub fn case(name: &str) -> Result<&'static Case, ValidateError> {
    CASES
        .iter()
        .copied()
        .find(|c| c.name == name)
        .ok_or_else(|| ValidateError::UnknownCase {
            name: name.to_string(),
            known: CASES.iter().map(|c| c.name).collect::<Vec<_>>().join(", "),
        })
}

/// The candidate repository roots: `CARGO_MANIFEST_DIR` at run time (cargo run / cargo
/// test), the facade's folder as built, then the current folder.
pub fn repo_roots() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Some(d) = std::env::var_os("CARGO_MANIFEST_DIR") {
        roots.push(PathBuf::from(d));
    }
    roots.push(PathBuf::from(env!("CARGO_MANIFEST_DIR")));
    if let Ok(d) = std::env::current_dir() {
        roots.push(d);
    }
    roots
}

/// The first scenes/validation/ folder among the repository roots.
pub(crate) fn scenes_dir() -> Result<PathBuf, ValidateError> {
    let roots = repo_roots();
    let candidates: Vec<PathBuf> = roots.iter().map(|r| r.join("scenes").join("validation")).collect();
    candidates
        .iter()
        .find(|c| c.is_dir())
        .cloned()
        .ok_or_else(|| ValidateError::Io {
            path: candidates[0].clone(),
            message: "no scenes/validation folder here (run from the repository)".into(),
        })
}

pub struct Options {
    /// One coarse resolution per case.
    pub quick: bool,
    pub out: PathBuf,
    pub refs: Option<PathBuf>,
    pub backend: BackendSelector,
    /// `key.path=value` overrides applied to every case's scene after its resolution.
    pub set: Vec<String>,
    /// Particles per reference length to run instead of each case's own; empty = the case's.
    pub resolutions: Vec<u32>,
    /// Case names; empty = all.
    pub cases: Vec<String>,
}

/// The scene of `case` at `n` particles per reference length: spacing L / n and the largest
/// step scaled with the spacing (a fixed dt_max that is stable at the coarsest spacing lets
/// DFSPH compress the finer ones' corners until they blow up).
pub fn scene_at(case: &Case, scenes: &Path, n: u32) -> Result<Scene, ValidateError> {
    scene_at_with(case, scenes, n, &[])
}

/// [`scene_at`] with further `key.path=value` overrides applied after the resolution's.
pub fn scene_at_with(case: &Case, scenes: &Path, n: u32, set: &[String]) -> Result<Scene, ValidateError> {
    let path = scenes.join(case.scene);
    let base = Scene::load(&path, &[])?;
    let spacing = (case.reference_length)(&base) / n as f64;
    let dt_max = base.time.dt_max * spacing / base.particle_spacing;
    let mut overrides = vec![
        format!("particle_spacing={spacing:e}"),
        format!("time.dt_max={dt_max:e}"),
    ];
    overrides.extend(set.iter().cloned());
    Ok(Scene::load(&path, &overrides)?)
}

/// Run the selected cases, writing the report lines to `log` as they come and the series
/// and plots into `options.out`.
pub fn run(options: &Options, log: &mut dyn Write) -> Result<Summary, ValidateError> {
    let refs = Refs::locate(options.refs.as_deref())?;
    let scenes = scenes_dir()?;
    let cases: Vec<&'static Case> = if options.cases.is_empty() {
        CASES.to_vec()
    } else {
        options.cases.iter().map(|n| case(n)).collect::<Result<_, _>>()?
    };
    std::fs::create_dir_all(&options.out).map_err(|e| ValidateError::Io {
        path: options.out.clone(),
        message: e.to_string(),
    })?;
    let io = |e: std::io::Error| ValidateError::Io {
        path: PathBuf::from("(output)"),
        message: e.to_string(),
    };
    writeln!(
        log,
        "adasph validate: {} case(s), {}, backend {}, refs {}, output {}",
        cases.len(),
        if options.quick {
            "quick (one resolution)"
        } else {
            "three resolutions"
        },
        options.backend,
        refs.root.display(),
        options.out.display()
    )
    .map_err(io)?;
    let mut summary = Summary::default();
    for case in cases {
        let case_refs = refs.case(case.refs)?;
        writeln!(
            log,
            "{}: {} ({})",
            case.name,
            case_refs.title(),
            case_refs.dir.display()
        )
        .map_err(io)?;
        let resolutions: &[u32] = if !options.resolutions.is_empty() {
            &options.resolutions
        } else if options.quick {
            &case.resolutions[..1]
        } else {
            &case.resolutions
        };
        let mut runs = Vec::new();
        for &n in resolutions {
            let label = format!("{}/dx={n}", case.length_name);
            let input = CaseInput {
                case,
                scene: scene_at_with(case, &scenes, n, &options.set)?,
                refs: &case_refs,
                backend: options.backend,
                resolution: label.clone(),
            };
            let start = Instant::now();
            let r = (case.run)(&input)?;
            let wall = start.elapsed().as_secs_f64();
            for m in &r.measures {
                writeln!(log, "{}", report::measure_line(case.name, &label, m, r.particles, wall)).map_err(io)?;
            }
            log.flush().map_err(io)?;
            runs.push((label, n, r));
        }
        let case_summary = report::finish_case(case, &runs, &options.out, log)?;
        summary.cases.push(case_summary);
    }
    report::write_summary(&summary, &options.out.join("summary.csv"))?;
    let failed: Vec<&str> = summary.cases.iter().filter(|c| !c.passes).map(|c| c.name).collect();
    writeln!(
        log,
        "adasph validate: {} of {} case(s) pass{}",
        summary.cases.len() - failed.len(),
        summary.cases.len(),
        if failed.is_empty() {
            String::new()
        } else {
            format!("; missed: {}", failed.join(", "))
        }
    )
    .map_err(io)?;
    Ok(summary)
}
