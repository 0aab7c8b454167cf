//! `stats.csv`: one row of numbers per step, append-only, flushed per row.

use super::{OutputError, corrupt, invalid, io_error, write_atomic};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The columns of a run's `stats.csv`, in order.
pub const STEP_COLUMNS: &[&str] = &[
    "step",
    "time",
    "dt",
    "particles",
    "fluid_mass",
    "pressure_iterations",
    "divergence_iterations",
    "solver_density_error_percent",
    "density_error_percent",
    "density_error_max_percent",
    "kinetic_energy",
    "escaped",
    "splits",
    "merges",
    "shares",
    "blending",
    "min_mass",
    "max_mass",
    "levels",
    "hash_collisions",
    "neighbor_overflow",
    "support_reductions",
    "support_iterations",
];

/// How a value is printed in the CSV: integers without a fraction (`12`, `-0`), everything
/// else in the shortest form that parses back to the same `f64` (`0.1`, `1e-7`, `NaN`,
/// `inf`).
pub fn format_value(v: f64) -> String {
    if v.is_finite() && v.fract() == 0.0 && v.abs() < 1e16 {
        format!("{v}")
    } else {
        format!("{v:?}")
    }
}

/// Appends rows of numbers to a CSV file with a fixed header. Each row is written with one
/// write and reaches the file before [`write_row`](Self::write_row) returns; a row of the
/// wrong length is refused before anything is written.
#[derive(Debug)]
pub struct StatsWriter {
    path: PathBuf,
    file: File,
    columns: Vec<String>,
    line: String,
}

impl StatsWriter {
    /// Creates (or replaces) the file with a header of `columns`.
    pub fn create(path: impl AsRef<Path>, columns: &[&str]) -> Result<StatsWriter, OutputError> {
        let path = path.as_ref();
        check_columns(path, columns.iter().copied())?;
        let mut header = columns.join(",");
        header.push('\n');
        write_atomic(path, header.as_bytes(), false)?;
        Self::open(path, columns.iter().map(|c| c.to_string()).collect())
    }

    /// Opens an existing file to add rows after its last one; the columns are read from its
    /// header, and every row must be complete and match them.
    pub fn append(path: impl AsRef<Path>) -> Result<StatsWriter, OutputError> {
        let path = path.as_ref();
        let parsed = parse_file(path)?;
        if parsed.partial_last_line {
            return Err(corrupt(
                path,
                format!(
                    "line {}: the last row is incomplete (the run stopped while writing it)",
                    parsed.last_line
                ),
            ));
        }
        let mut writer = Self::open(path, parsed.columns)?;
        if !parsed.ends_with_newline {
            // A header without its line end: end it before the first row.
            writer.file.write_all(b"\n").map_err(|e| io_error(path, e))?;
        }
        Ok(writer)
    }

    /// Like [`append`](Self::append), and the header must be exactly `columns`.
    pub fn append_checked(path: impl AsRef<Path>, columns: &[&str]) -> Result<StatsWriter, OutputError> {
        let path = path.as_ref();
        let writer = Self::append(path)?;
        expect_columns(path, &writer.columns, columns)?;
        Ok(writer)
    }

    /// Resumes a file after a restart from a checkpoint: the header must be `columns`; rows
    /// whose first column is greater than `last` (written after the checkpoint by the run
    /// that stopped) and an incomplete last row are dropped, by rewriting the file whole;
    /// new rows go after the kept ones. Without a file (a resume into a new folder) it starts
    /// one, as [`StatsWriter::create`].
    pub fn resume(path: impl AsRef<Path>, columns: &[&str], last: f64) -> Result<StatsWriter, OutputError> {
        let path = path.as_ref();
        if !path.exists() {
            return Self::create(path, columns);
        }
        let parsed = parse_file(path)?;
        expect_columns(path, &parsed.columns, columns)?;
        let keep = parsed.rows.iter().take_while(|row| row[0] <= last).count();
        if keep < parsed.rows.len() || !parsed.ends_with_newline {
            let mut text = parsed.columns.join(",");
            text.push('\n');
            for row in &parsed.rows[..keep] {
                push_row(&mut text, row);
            }
            write_atomic(path, text.as_bytes(), false)?;
        }
        Self::open(path, parsed.columns)
    }

    fn open(path: &Path, columns: Vec<String>) -> Result<StatsWriter, OutputError> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| io_error(path, e))?;
        Ok(StatsWriter {
            path: path.to_path_buf(),
            file,
            columns,
            line: String::new(),
        })
    }

    /// Writes one row; `values` has one value per column.
    pub fn write_row(&mut self, values: &[f64]) -> Result<(), OutputError> {
        if values.len() != self.columns.len() {
            return Err(invalid(
                &self.path,
                format!(
                    "a row of {} values was given for {} columns ({})",
                    values.len(),
                    self.columns.len(),
                    self.columns.join(",")
                ),
            ));
        }
        self.line.clear();
        push_row(&mut self.line, values);
        self.file
            .write_all(self.line.as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|e| io_error(&self.path, e))
    }

    pub fn columns(&self) -> &[String] {
        &self.columns
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

fn push_row(out: &mut String, values: &[f64]) {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        out.push_str(&format_value(*v));
    }
    out.push('\n');
}

fn check_columns<'a>(path: &Path, columns: impl Iterator<Item = &'a str>) -> Result<(), OutputError> {
    let mut seen: Vec<&str> = Vec::new();
    for c in columns {
        if c.is_empty() || c.trim() != c || c.chars().any(|ch| matches!(ch, ',' | '"' | '\n' | '\r')) {
            return Err(invalid(
                path,
                format!("column name {c:?} is empty, has surrounding spaces, a comma, a quote or a line end"),
            ));
        }
        if seen.contains(&c) {
            return Err(invalid(path, format!("column `{c}` appears twice")));
        }
        seen.push(c);
    }
    if seen.is_empty() {
        return Err(invalid(path, "no columns"));
    }
    Ok(())
}

fn expect_columns(path: &Path, found: &[String], expected: &[&str]) -> Result<(), OutputError> {
    if found.iter().map(String::as_str).ne(expected.iter().copied()) {
        return Err(OutputError::ColumnMismatch {
            path: path.to_path_buf(),
            expected: expected.iter().map(|c| c.to_string()).collect(),
            found: found.to_vec(),
        });
    }
    Ok(())
}

struct Parsed {
    columns: Vec<String>,
    rows: Vec<Vec<f64>>,
    /// The file does not end with a line end: its last line was cut off.
    partial_last_line: bool,
    ends_with_newline: bool,
    last_line: usize,
}

fn parse_file(path: &Path) -> Result<Parsed, OutputError> {
    let text = fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    let partial_last_line = !text.is_empty() && !text.ends_with('\n');
    let lines: Vec<&str> = text.lines().collect();
    let header = match lines.first() {
        Some(h) if !h.trim().is_empty() => *h,
        _ => return Err(corrupt(path, "line 1: no header")),
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    check_columns(path, columns.iter().copied()).map_err(|e| match e {
        OutputError::Invalid { path, message } => OutputError::Corrupt {
            path,
            message: format!("line 1: {message}"),
        },
        other => other,
    })?;
    let mut rows = Vec::new();
    let n_lines = lines.len();
    for (i, line) in lines.iter().enumerate().skip(1) {
        // A cut-off last line is reported by the callers that care, not parsed.
        if partial_last_line && i + 1 == n_lines {
            break;
        }
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != columns.len() {
            return Err(corrupt(
                path,
                format!("line {}: {} values for {} columns", i + 1, fields.len(), columns.len()),
            ));
        }
        let mut row = Vec::with_capacity(fields.len());
        for (field, column) in fields.iter().zip(&columns) {
            let value = field.trim().parse::<f64>().map_err(|_| {
                corrupt(
                    path,
                    format!("line {}: column `{column}`: `{}` is not a number", i + 1, field.trim()),
                )
            })?;
            row.push(value);
        }
        rows.push(row);
    }
    Ok(Parsed {
        columns: columns.into_iter().map(String::from).collect(),
        rows,
        partial_last_line: partial_last_line && n_lines > 1,
        ends_with_newline: !partial_last_line,
        last_line: n_lines,
    })
}

/// Reads a CSV file written by [`StatsWriter`]: its columns and its complete rows (an
/// incomplete last row, left by a run that stopped while writing it, is skipped).
pub fn read_stats(path: impl AsRef<Path>) -> Result<(Vec<String>, Vec<Vec<f64>>), OutputError> {
    let parsed = parse_file(path.as_ref())?;
    Ok((parsed.columns, parsed.rows))
}
