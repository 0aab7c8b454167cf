//! The bench table: one row per configuration (scene, solver, tolerance, resolution,
//! backend) with the median and the spread of its runs' wall times; bench.csv and bench.md.

use super::{BenchError, BenchScene, Config, Machine, RunOutcome};
use std::fmt::Write as _;
use std::path::Path;

/// One configuration's result. The figures other than the times are the first run's (the
/// runs are deterministic on the CPU; `note` says where they were not).
#[derive(Clone, Debug)]
pub struct Row {
    pub config: Config,
    /// The backend as the tables name it (`gpu (lavapipe)` for an emulated adapter).
    pub backend_label: String,
    pub emulated: bool,
    /// Timed runs (a failed configuration is not run again).
    pub runs: usize,
    pub wall_median_s: f64,
    pub wall_min_s: f64,
    pub wall_max_s: f64,
    pub setup_median_s: f64,
    /// particles x steps / the median time of the steps alone.
    pub particle_steps_per_s: f64,
    pub particles: usize,
    pub particle_spacing: f64,
    pub steps: u64,
    pub simulated_s: f64,
    pub pressure_iterations_mean: f64,
    pub divergence_iterations_mean: f64,
    pub density_error_mean_percent: f64,
    pub front_error: Option<f64>,
    pub error: Option<String>,
    pub note: String,
}

/// The median of a non-empty set (the mean of the middle two for an even count).
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

impl Row {
    pub fn from_runs(config: Config, runs: &[RunOutcome], machine: &Machine) -> Row {
        let first = runs.first().cloned().unwrap_or_default();
        let walls: Vec<f64> = runs.iter().map(|r| r.wall_s).collect();
        let setups: Vec<f64> = runs.iter().map(|r| r.setup_s).collect();
        let step_times: Vec<f64> = runs.iter().map(|r| r.step_s).collect();
        let step_median = median(&step_times);
        let mut note = String::new();
        let differ = runs
            .iter()
            .any(|r| r.steps != first.steps || r.density_error_mean_percent != first.density_error_mean_percent);
        if differ {
            let steps: Vec<String> = runs.iter().map(|r| r.steps.to_string()).collect();
            note = format!("runs differ (steps {})", steps.join(", "));
        }
        Row {
            config,
            backend_label: machine.backend_label(config.backend),
            emulated: config.backend == adasph_runtime::BackendSelector::Gpu && machine.gpu_is_emulated(),
            runs: runs.len(),
            wall_median_s: median(&walls),
            wall_min_s: walls.iter().copied().fold(f64::INFINITY, f64::min),
            wall_max_s: walls.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            setup_median_s: median(&setups),
            particle_steps_per_s: if step_median > 0.0 {
                first.particles as f64 * first.steps as f64 / step_median
            } else {
                0.0
            },
            particles: first.particles,
            particle_spacing: first.particle_spacing,
            steps: first.steps,
            simulated_s: first.simulated_s,
            pressure_iterations_mean: first.pressure_iterations_mean,
            divergence_iterations_mean: first.divergence_iterations_mean,
            density_error_mean_percent: first.density_error_mean_percent,
            front_error: first.front_error,
            error: first.error,
            note,
        }
    }

    /// The scene, solver, tolerance, resolution and backend: what identifies a row.
    pub fn key(&self) -> (String, String, String, String, String) {
        let c = &self.config;
        (
            c.scene.name().to_string(),
            c.solver.to_string(),
            c.tolerance.map_or(String::new(), |t| t.to_string()),
            c.resolution.label(),
            c.backend.name().to_string(),
        )
    }

    /// The error, then the note.
    pub fn message(&self) -> String {
        match &self.error {
            Some(e) if !self.note.is_empty() => format!("{e}; {}", self.note),
            Some(e) => e.clone(),
            None => self.note.clone(),
        }
    }

    pub fn ok(&self) -> bool {
        self.error.is_none()
    }
}

/// Empty cells are "not applicable": the tolerance of WCSPH, the front error of the 3-D scene.
pub const CSV_HEADER: &str = "scene,solver,tolerance_percent,resolution,backend,emulated,particle_spacing,particles,steps,simulated_s,runs,wall_median_s,wall_min_s,wall_max_s,setup_median_s,particle_steps_per_s,pressure_iterations_mean,divergence_iterations_mean,density_error_mean_percent,front_error,error";

fn csv_text(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "'"))
}

#[derive(Debug)]
pub struct BenchReport {
    pub quick: bool,
    pub machine: Machine,
    pub rows: Vec<Row>,
    /// The load averages when the last run ended.
    pub load_end: String,
}

impl BenchReport {
    pub fn csv(&self) -> String {
        let mut out = format!("{CSV_HEADER}\n");
        for r in &self.rows {
            let (scene, solver, tolerance, resolution, backend) = r.key();
            let _ = writeln!(
                out,
                "{scene},{solver},{tolerance},{resolution},{backend},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.emulated,
                r.particle_spacing,
                r.particles,
                r.steps,
                r.simulated_s,
                r.runs,
                r.wall_median_s,
                r.wall_min_s,
                r.wall_max_s,
                r.setup_median_s,
                r.particle_steps_per_s,
                r.pressure_iterations_mean,
                r.divergence_iterations_mean,
                r.density_error_mean_percent,
                r.front_error.map_or(String::new(), |e| e.to_string()),
                csv_text(&r.message())
            );
        }
        out
    }

    /// The machine, then one table row per configuration.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        for line in self.machine.lines() {
            let _ = writeln!(out, "- {line}");
        }
        let _ = writeln!(out, "- load average at the end: {}", self.load_end);
        let simulated: Vec<String> = [BenchScene::DamBreak2d, BenchScene::DamBreak3d]
            .iter()
            .filter_map(|&scene| {
                let t = self
                    .rows
                    .iter()
                    .filter(|r| r.config.scene == scene && r.ok())
                    .map(|r| r.simulated_s)
                    .fold(f64::NAN, f64::max);
                t.is_finite().then(|| format!("{} {t:.3} s", scene.name()))
            })
            .collect();
        let _ = writeln!(out, "- simulated time: {}", simulated.join(", "));
        let _ = writeln!(
            out,
            "- {} runs per configuration (the failed ones once); wall = set-up + steps, median (min-max); the front sampling is not timed; figures other than the times are the first run's",
            super::REPEATS
        );
        let _ = writeln!(
            out,
            "- WCSPH has no tolerance: one row per resolution and backend; iterations are pressure + divergence (DFSPH) per step\n"
        );
        let _ = writeln!(
            out,
            "| scene | resolution | particles | solver | tolerance | backend | steps | wall median (min-max) | set-up | particle-steps/s | iterations | mean density error | front error | note |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for r in &self.rows {
            let c = &r.config;
            let tolerance = c.tolerance.map_or("none (WCSPH)".to_string(), |t| format!("{t} %"));
            let front = match (c.scene, r.front_error) {
                (BenchScene::DamBreak3d, _) => "-".to_string(),
                (_, Some(e)) => format!("{e:.4}"),
                (_, None) => "n/a".to_string(),
            };
            // A `|` would end the cell.
            let note = if r.ok() {
                r.message()
            } else {
                format!("**failed**: {}", r.message())
            }
            .replace('|', "/");
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {:.3} s ({:.3}-{:.3}) | {:.3} s | {:.3e} | {:.2} + {:.2} | {:.4} % | {} | {} |",
                c.scene.name(),
                c.resolution.label(),
                r.particles,
                c.solver,
                tolerance,
                r.backend_label,
                r.steps,
                r.wall_median_s,
                r.wall_min_s,
                r.wall_max_s,
                r.setup_median_s,
                r.particle_steps_per_s,
                r.pressure_iterations_mean,
                r.divergence_iterations_mean,
                r.density_error_mean_percent,
                front,
                note
            );
        }
        out
    }

    pub fn write(&self, dir: &Path) -> Result<(), BenchError> {
        let put = |name: &str, text: String| {
            let path = dir.join(name);
            let temporary = dir.join(format!(".{name}.partial"));
            std::fs::write(&temporary, text)
                .and_then(|_| std::fs::rename(&temporary, &path))
                .map_err(|source| BenchError::Io { path, source })
        };
        put("bench.csv", self.csv())?;
        put("bench.md", self.markdown())?;
        Ok(())
    }
}
