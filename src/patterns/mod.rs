//! `adasph patterns`: optimised split patterns (Winchenbach & Kolb 2021, WK21) for every
//! dimension, SPH kernel and n = 2..=16 at support factor 2, written to the data file that
//! adasph_solvers::split_patterns compiles in, with a table against the regular patterns
//! (docs/split_patterns.md).
//! - objective.rs: the residuals (lattice density errors) and their Jacobian;
//! - optimiser.rs: Levenberg–Marquardt with faer;
//! - starts.rs: the deterministic starting patterns;
//! - report.rs: patterns.csv and patterns.md.

pub mod objective;
pub mod optimiser;
pub mod report;
pub mod starts;

use adasph_runtime::SphKernelKind;
use adasph_solvers::split_patterns::{
    MAX_CHILDREN, MIN_CHILDREN, PatternData, PatternError, PatternKind, SplitPattern, StoredPattern, density_errors,
    split_pattern,
};
use objective::{Objective, optimiser_lattice};
use rayon::prelude::*;
use report::PatternRow;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The support factor (h / spacing) of the scenes, the one the data file is made for.
pub const SUPPORT_FACTOR: f64 = 2.0;
/// The data file within the repository.
pub const REPOSITORY_DATA: &str = "solvers/data/split_patterns.json";

/// What to compute and where to write it.
#[derive(Clone, Debug)]
pub struct PatternsOptions {
    /// Folder for split_patterns.json, patterns.md and patterns.csv. None: the data file of
    /// the repository when run from its root (tables in out/patterns), else out/patterns.
    pub out: Option<PathBuf>,
    pub dims: Vec<u32>,
    pub kernels: Vec<SphKernelKind>,
    /// One n only (default: all).
    pub n: Option<usize>,
    pub support_factor: f64,
    pub settings: optimiser::Settings,
}

impl Default for PatternsOptions {
    fn default() -> Self {
        PatternsOptions {
            out: None,
            dims: vec![2, 3],
            kernels: vec![SphKernelKind::WendlandC4, SphKernelKind::CubicSpline],
            n: None,
            support_factor: SUPPORT_FACTOR,
            settings: optimiser::Settings::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum PatternsError {
    #[error(transparent)]
    Pattern(#[from] PatternError),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("{0}")]
    Options(String),
}

/// What a run computed and where it wrote it.
#[derive(Clone, Debug)]
pub struct PatternsReport {
    pub rows: Vec<PatternRow>,
    pub data_file: PathBuf,
    pub table_folder: PathBuf,
}

/// Optimise every requested pattern, merge them into the data file (patterns of other
/// (dim, kernel, n) already there are kept) and write the tables.
pub fn run(options: &PatternsOptions, log: &mut dyn Write) -> Result<PatternsReport, PatternsError> {
    let counts: Vec<usize> = match options.n {
        Some(n) if !(MIN_CHILDREN..=MAX_CHILDREN).contains(&n) => {
            return Err(PatternError::ChildCount(n).into());
        }
        Some(n) => vec![n],
        None => (MIN_CHILDREN..=MAX_CHILDREN).collect(),
    };
    if options.dims.is_empty() || options.kernels.is_empty() {
        return Err(PatternsError::Options("no dimension or no kernel to compute".into()));
    }
    let (data_file, table_folder) = destinations(options.out.as_deref());
    let mut data = match std::fs::read_to_string(&data_file) {
        Ok(text) => PatternData::parse(&text).map_err(|e| file_error(&data_file, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => PatternData::default(),
        Err(e) => return Err(file_error(&data_file, e)),
    };
    data.generator = GENERATOR.into();
    let mut rows = Vec::new();
    for &dim in &options.dims {
        for &kernel in &options.kernels {
            for &n in &counts {
                let (row, pattern) = optimise_one(dim, kernel, options.support_factor, n, options.settings)?;
                let _ = writeln!(
                    log,
                    "{dim}-D {:<12} n = {n:>2}: regular mean {:.3} % max {:.3} %, optimised mean {:.3} % max {:.3} % ({:.1} s)",
                    adasph_solvers::split_patterns::kernel_name(kernel),
                    100.0 * row.regular_mean,
                    100.0 * row.regular_max,
                    100.0 * row.optimised_mean,
                    100.0 * row.optimised_max,
                    row.seconds
                );
                data.insert(dim, kernel, options.support_factor, stored(&pattern, dim, &row));
                rows.push(row);
            }
        }
    }
    let json = serde_json::to_string_pretty(&data).map_err(|e| file_error(&data_file, e))?;
    write_file(&data_file, &(json + "\n"))?;
    write_file(&table_folder.join("patterns.csv"), &report::csv(&rows))?;
    write_file(
        &table_folder.join("patterns.md"),
        &report::markdown(&rows, options.support_factor),
    )?;
    Ok(PatternsReport {
        rows,
        data_file,
        table_folder,
    })
}

const GENERATOR: &str = "adasph patterns: offsets (units of the parent's support) and mass fractions minimising the \
     lattice density error of one split (WK21), Levenberg-Marquardt from several starts (docs/split_patterns.md)";

/// Optimise the split into `n` children from every start; keep the lowest cost.
pub fn optimise_one(
    dim: u32,
    kernel: SphKernelKind,
    support_factor: f64,
    n: usize,
    settings: optimiser::Settings,
) -> Result<(PatternRow, SplitPattern), PatternsError> {
    let clock = Instant::now();
    let regular = split_pattern(PatternKind::Regular, dim, kernel, support_factor, n)?;
    let lattice = optimiser_lattice(dim, kernel, support_factor)?;
    let objective = Objective::new(&lattice, n);
    let minima: Vec<optimiser::Minimum> = starts::starts(&regular, dim)
        .par_iter()
        .map(|start| optimiser::minimise(&objective, &objective.encode(start), settings))
        .collect();
    // The lowest cost whose children stay within the lattice built for them.
    let (best_start, best) = minima
        .iter()
        .enumerate()
        .filter(|(_, m)| within_reach(&objective.decode(&m.x)))
        .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost))
        .ok_or_else(|| PatternsError::Options(format!("{dim}-D n = {n}: every start left the lattice")))?;
    let pattern = objective.decode(&best.x);
    let before = density_errors(dim, kernel, support_factor, &regular)?;
    let after = density_errors(dim, kernel, support_factor, &pattern)?;
    let row = PatternRow {
        dim,
        kernel,
        n,
        regular_mean: before.mean_abs,
        regular_max: before.max_abs,
        optimised_mean: after.mean_abs,
        optimised_max: after.max_abs,
        best_start,
        iterations: best.iterations,
        seconds: clock.elapsed().as_secs_f64(),
    };
    Ok((row, pattern))
}

fn within_reach(p: &SplitPattern) -> bool {
    p.offsets
        .iter()
        .all(|o| (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt() <= objective::LATTICE_REACH)
}

fn stored(p: &SplitPattern, dim: u32, row: &PatternRow) -> StoredPattern {
    StoredPattern {
        n: p.n,
        offsets: p.offsets.iter().map(|o| o[..dim as usize].to_vec()).collect(),
        mass_fractions: p.mass_fractions.clone(),
        mean_abs_error: row.optimised_mean,
        max_abs_error: row.optimised_max,
    }
}

/// (data file, table folder).
fn destinations(out: Option<&Path>) -> (PathBuf, PathBuf) {
    match out {
        Some(dir) => (dir.join("split_patterns.json"), dir.to_path_buf()),
        None if Path::new(REPOSITORY_DATA).is_file() => (PathBuf::from(REPOSITORY_DATA), PathBuf::from("out/patterns")),
        None => (
            PathBuf::from("out/patterns/split_patterns.json"),
            PathBuf::from("out/patterns"),
        ),
    }
}

fn write_file(path: &Path, text: &str) -> Result<(), PatternsError> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| file_error(parent, e))?;
    }
    // A temporary name, then a rename: an interrupted run never leaves half a data file.
    let temporary = path.with_extension("tmp");
    std::fs::write(&temporary, text).map_err(|e| file_error(&temporary, e))?;
    std::fs::rename(&temporary, path).map_err(|e| file_error(path, e))
}

fn file_error(path: &Path, e: impl std::fmt::Display) -> PatternsError {
    PatternsError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}
