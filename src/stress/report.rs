//! The stress table: one finding per case, combination and setting; stress.csv and
//! stress.md.

use super::plot::{PlotSpec, plot_curves};
use super::{Combination, StressError, TrialOutcome};
use std::fmt::Write as _;
use std::path::Path;

#[derive(Clone, Debug)]
pub struct Finding {
    pub case: &'static str,
    pub solver: &'static str,
    pub boundary: &'static str,
    pub setting: String,
    pub stable: bool,
    pub steps: u64,
    pub time: f64,
    pub particles: usize,
    pub max_density_error_percent: f64,
    pub mean_density_error_percent: f64,
    pub escaped: u32,
    pub max_kinetic_energy: f64,
    pub mass_drift: f64,
    /// Case-specific figures (name, value).
    pub metrics: Vec<(&'static str, f64)>,
    /// Why it is unstable ("" when stable).
    pub note: String,
}

impl Finding {
    pub fn from_outcome(case: &'static str, c: Combination, setting: String, o: &TrialOutcome) -> Finding {
        Finding {
            case,
            solver: c.solver,
            boundary: c.boundary,
            setting,
            stable: o.stable(),
            steps: o.steps,
            time: o.time,
            particles: o.particles,
            max_density_error_percent: o.max_density_error_percent,
            mean_density_error_percent: o.mean_density_error_percent,
            escaped: o.max_escaped,
            max_kinetic_energy: o.max_kinetic,
            mass_drift: o.mass_drift(),
            metrics: Vec::new(),
            note: o.finding(),
        }
    }

    fn metrics_text(&self) -> String {
        self.metrics
            .iter()
            .map(|(k, v)| format!("{k}={v:.4e}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The line the command prints.
    pub fn line(&self) -> String {
        format!(
            "{:<20} {:<6} {:<10} {:<22} {:<8} steps {:>6}  t {:.4} s  density error mean {:.4} % max {:.3} %  escaped {}  mass drift {:.1e}  {}{}",
            self.case,
            self.solver,
            self.boundary,
            self.setting,
            if self.stable { "STABLE" } else { "UNSTABLE" },
            self.steps,
            self.time,
            self.mean_density_error_percent,
            self.max_density_error_percent,
            self.escaped,
            self.mass_drift,
            self.metrics_text(),
            if self.note.is_empty() {
                String::new()
            } else {
                format!("  [{}]", self.note)
            }
        )
    }
}

/// A series per combination, for the plots.
#[derive(Clone, Debug)]
pub struct Curve {
    pub combination: Combination,
    pub points: Vec<(f64, f64)>,
}

impl Curve {
    pub fn new(combination: Combination) -> Curve {
        Curve {
            combination,
            points: Vec::new(),
        }
    }
    pub fn label(&self) -> String {
        format!("{} / {}", self.combination.solver, self.combination.boundary)
    }
}

#[derive(Debug)]
pub struct StressReport {
    pub quick: bool,
    pub findings: Vec<Finding>,
    pub largest_stable_cfl: Vec<(Combination, Option<f64>)>,
    /// Largest density error against the CFL factor.
    pub cfl_curves: Vec<Curve>,
    /// Kinetic energy over time in the long run.
    pub long_run_curves: Vec<Curve>,
    /// Relative f32 / f64 kinetic energy difference over time.
    pub precision_curves: Vec<Curve>,
}

pub const CSV_HEADER: &str = "case,solver,boundary,setting,stable,steps,time,particles,mean_density_error_percent,max_density_error_percent,escaped,max_kinetic_energy,mass_drift,metrics,note";

fn csv_text(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "'"))
}

impl StressReport {
    pub fn new(quick: bool) -> StressReport {
        StressReport {
            quick,
            findings: Vec::new(),
            largest_stable_cfl: Vec::new(),
            cfl_curves: Vec::new(),
            long_run_curves: Vec::new(),
            precision_curves: Vec::new(),
        }
    }

    pub fn csv(&self) -> String {
        let mut out = format!("{CSV_HEADER}\n");
        for f in &self.findings {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                f.case,
                f.solver,
                f.boundary,
                csv_text(&f.setting),
                f.stable,
                f.steps,
                f.time,
                f.particles,
                f.mean_density_error_percent,
                f.max_density_error_percent,
                f.escaped,
                f.max_kinetic_energy,
                f.mass_drift,
                csv_text(&f.metrics_text()),
                csv_text(&f.note)
            );
        }
        out
    }

    pub fn markdown(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "| solver | walls | largest stable CFL factor |\n|---|---|---|");
        for (c, f) in &self.largest_stable_cfl {
            let f = f.map(|f| f.to_string()).unwrap_or_else(|| "none of the sweep".into());
            let _ = writeln!(out, "| {} | {} | {} |", c.solver, c.boundary, f);
        }
        let _ = writeln!(
            out,
            "\n| case | solver | walls | setting | outcome | steps | mean / max density error | escaped | mass drift | figures |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for f in &self.findings {
            let outcome = if f.stable {
                "stable".to_string()
            } else {
                format!("**unstable**: {}", f.note)
            };
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {:.4} / {:.3} % | {} | {:.1e} | {} |",
                f.case,
                f.solver,
                f.boundary,
                f.setting,
                outcome,
                f.steps,
                f.mean_density_error_percent,
                f.max_density_error_percent,
                f.escaped,
                f.mass_drift,
                f.metrics_text()
            );
        }
        out
    }

    pub fn write(&self, dir: &Path) -> Result<(), StressError> {
        let put = |name: &str, text: String| {
            let path = dir.join(name);
            let temporary = dir.join(format!(".{name}.partial"));
            std::fs::write(&temporary, text)
                .and_then(|_| std::fs::rename(&temporary, &path))
                .map_err(|source| StressError::Io { path, source })
        };
        put("stress.csv", self.csv())?;
        put("stress.md", self.markdown())?;
        for (name, spec, curves) in [
            (
                "cfl_sweep.png",
                PlotSpec {
                    title: "CFL sweep, 2-D dam break: largest density error",
                    x_label: "CFL factor",
                    y_label: "max density error (%)",
                    log_y: true,
                },
                &self.cfl_curves,
            ),
            (
                "long_run.png",
                PlotSpec {
                    title: "Long run, settled 2-D tank: kinetic energy",
                    x_label: "t (s)",
                    y_label: "kinetic energy (J)",
                    log_y: true,
                },
                &self.long_run_curves,
            ),
            (
                "precision.png",
                PlotSpec {
                    title: "f32 against f64: relative kinetic energy difference",
                    x_label: "t (s)",
                    y_label: "|E_f32 - E_f64| / E_f64",
                    log_y: true,
                },
                &self.precision_curves,
            ),
        ] {
            let path = dir.join(name);
            plot_curves(&path, &spec, curves).map_err(|message| StressError::Plot { path, message })?;
        }
        Ok(())
    }
}
