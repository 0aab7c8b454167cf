//! The report: one line per case, resolution and measure; the observed order per measure;
//! the compared series as CSV and the plot of each case.

use super::{Case, CaseRun, Measure, ValidateError, observed_order, plot};
use std::io::Write;
use std::path::Path;

/// One line of the report per measure and resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasureRow {
    pub resolution: String,
    pub measure: Measure,
}

/// A case's result over its resolutions.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseSummary {
    pub name: &'static str,
    pub rows: Vec<MeasureRow>,
    /// Per measure, the observed order (None for one resolution).
    pub orders: Vec<(&'static str, Option<f64>)>,
    /// Every measure meets its target at the finest resolution run and, over several
    /// resolutions, is smaller there than at the coarsest.
    pub passes: bool,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    pub cases: Vec<CaseSummary>,
}

impl Summary {
    pub fn passes(&self) -> bool {
        self.cases.iter().all(|c| c.passes)
    }
}

pub fn measure_line(case: &str, resolution: &str, m: &Measure, particles: usize, wall: f64) -> String {
    format!(
        "{case:<28} {resolution:<9} {:<20} error {:>10}  target <= {:<9} {}  [{particles} particles, {wall:.1} s]",
        m.name,
        m.unit.show(m.error),
        m.unit.show(m.target),
        if m.passes() { "PASS" } else { "FAIL" },
    )
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ValidateError + '_ {
    move |e| ValidateError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The order lines, `<case>.csv` and `<case>.png` of a finished case.
pub fn finish_case(
    case: &'static Case,
    runs: &[(String, u32, CaseRun)],
    out: &Path,
    log: &mut dyn Write,
) -> Result<CaseSummary, ValidateError> {
    let mut summary = CaseSummary {
        name: case.name,
        rows: Vec::new(),
        orders: Vec::new(),
        passes: !runs.is_empty(),
    };
    for (label, _, r) in runs {
        for m in &r.measures {
            summary.rows.push(MeasureRow {
                resolution: label.clone(),
                measure: m.clone(),
            });
        }
    }
    let Some((_, _, finest)) = runs.last() else {
        return Ok(summary);
    };
    for (k, m) in finest.measures.iter().enumerate() {
        let errors: Vec<(f64, f64)> = runs.iter().map(|(_, n, r)| (*n as f64, r.measures[k].error)).collect();
        let order = observed_order(&errors);
        let falls = errors.len() < 2 || errors[errors.len() - 1].1 < errors[0].1;
        let pass = m.passes() && falls;
        summary.passes &= pass;
        summary.orders.push((m.name, order));
        if errors.len() > 1 {
            let seq: Vec<String> = errors.iter().map(|e| m.unit.show(e.1)).collect();
            writeln!(
                log,
                "{:<28} {:<9} {:<20} order {:>6}  errors {} ({})  {}",
                case.name,
                "order",
                m.name,
                order.map_or("n/a".into(), |p| format!("{p:.2}")),
                seq.join(" -> "),
                if falls {
                    "falls with resolution"
                } else {
                    "does not fall with resolution"
                },
                if pass { "PASS" } else { "FAIL" }
            )
            .map_err(io(out))?;
        }
    }
    write_series(case, runs, &out.join(format!("{}.csv", case.name)))?;
    plot::plot_case(case.name, runs, &out.join(format!("{}.png", case.name)))?;
    Ok(summary)
}

/// Every compared curve: reference curves once, then each resolution's simulated curve.
fn write_series(case: &Case, runs: &[(String, u32, CaseRun)], path: &Path) -> Result<(), ValidateError> {
    let mut text = format!(
        "# adasph validate: {} (reference: the refs folder {})\n# series = reference:<file or label> or simulated\npanel,series,resolution,x,y\n",
        case.name, case.refs
    );
    if let Some((_, _, first)) = runs.first() {
        for p in &first.panels {
            for c in &p.reference {
                for (x, y) in &c.points {
                    text.push_str(&format!("{},reference:{},,{x},{y}\n", p.title, c.label));
                }
            }
        }
    }
    for (label, _, r) in runs {
        for p in &r.panels {
            for (x, y) in &p.simulated.points {
                text.push_str(&format!("{},simulated,{label},{x},{y}\n", p.title));
            }
        }
    }
    std::fs::write(path, text).map_err(io(path))
}

/// `summary.csv`: every measure of every case and resolution.
pub fn write_summary(summary: &Summary, path: &Path) -> Result<(), ValidateError> {
    let mut text = String::from("case,resolution,measure,error,target,pass\n");
    for c in &summary.cases {
        for r in &c.rows {
            text.push_str(&format!(
                "{},{},{},{},{},{}\n",
                c.name,
                r.resolution,
                r.measure.name,
                r.measure.error,
                r.measure.target,
                r.measure.passes()
            ));
        }
    }
    std::fs::write(path, text).map_err(io(path))
}
