//! Reference data read at run time from the shared refs folder (../shared/refs beside the
//! repository): one folder per case with a PROVENANCE.md and CSV files that start with `#`
//! comment lines, then one header line, then rows of numbers.

use super::ValidateError;
use std::path::{Path, PathBuf};

/// The environment variable that names the refs folder (overridden by `--refs`).
pub const REFS_ENV: &str = "ADASPH_REFS";

/// The refs folder, checked to exist.
#[derive(Clone, Debug)]
pub struct Refs {
    pub root: PathBuf,
}

impl Refs {
    /// `explicit` (`--refs`), else `$ADASPH_REFS`, else `<repo root>/../shared/refs` with the
    /// repository root taken from `CARGO_MANIFEST_DIR` (at run time, then as built) or the
    /// current folder.
    pub fn locate(explicit: Option<&Path>) -> Result<Refs, ValidateError> {
        let candidates: Vec<PathBuf> = match (explicit, std::env::var_os(REFS_ENV)) {
            (Some(p), _) => vec![p.to_path_buf()],
            (None, Some(p)) => vec![PathBuf::from(p)],
            (None, None) => super::repo_roots()
                .into_iter()
                .map(|r| r.join("..").join("shared").join("refs"))
                .collect(),
        };
        candidates
            .iter()
            .find(|c| c.is_dir())
            .map(|root| Refs {
                root: root.canonicalize().unwrap_or_else(|_| root.clone()),
            })
            .ok_or_else(|| ValidateError::RefsMissing {
                tried: candidates
                    .iter()
                    .map(|c| c.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// One case's folder with its provenance read.
    pub fn case(&self, folder: &str) -> Result<CaseRefs, ValidateError> {
        let dir = self.root.join(folder);
        let provenance_path = dir.join("PROVENANCE.md");
        let provenance = std::fs::read_to_string(&provenance_path).map_err(|e| ValidateError::Io {
            path: provenance_path.clone(),
            message: e.to_string(),
        })?;
        Ok(CaseRefs { dir, provenance })
    }
}

/// A case's reference folder.
#[derive(Clone, Debug)]
pub struct CaseRefs {
    pub dir: PathBuf,
    /// The text of PROVENANCE.md.
    pub provenance: String,
}

impl CaseRefs {
    /// The first heading of PROVENANCE.md (what the reference is).
    pub fn title(&self) -> &str {
        self.provenance
            .lines()
            .find_map(|l| l.strip_prefix('#').map(|t| t.trim_start_matches('#').trim()))
            .unwrap_or("")
    }

    pub fn table(&self, file: &str) -> Result<RefTable, ValidateError> {
        RefTable::load(&self.dir.join(file))
    }
}

/// A reference CSV: its comment lines, column names and rows of cells (numbers are parsed
/// when a column is asked for, so a table of named parameters with notes loads too).
#[derive(Clone, Debug, PartialEq)]
pub struct RefTable {
    pub path: PathBuf,
    pub comments: Vec<String>,
    pub columns: Vec<String>,
    /// The cells and the line number of each row.
    pub rows: Vec<(usize, Vec<String>)>,
}

/// The cells of one CSV line; double quotes protect commas.
fn cells(line: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut quoted = false;
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(String::new()),
            c => out.last_mut().map_or((), |s| s.push(c)),
        }
    }
    out.into_iter().map(|c| c.trim().to_string()).collect()
}

impl RefTable {
    pub fn load(path: &Path) -> Result<RefTable, ValidateError> {
        let text = std::fs::read_to_string(path).map_err(|e| ValidateError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        RefTable::parse(&text, path)
    }

    /// `#` lines, then the header, then rows with one cell per column (blank lines skipped).
    pub fn parse(text: &str, path: &Path) -> Result<RefTable, ValidateError> {
        let bad = |line: usize, message: String| ValidateError::RefFormat {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut comments = Vec::new();
        let mut columns: Option<Vec<String>> = None;
        let mut rows = Vec::new();
        for (k, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            let Some(cols) = &columns else {
                match line.strip_prefix('#') {
                    Some(c) => comments.push(c.trim().to_string()),
                    None => columns = Some(cells(line)),
                }
                continue;
            };
            let row = cells(line);
            if row.len() != cols.len() {
                return Err(bad(
                    k + 1,
                    format!("{} values for the {} columns {}", row.len(), cols.len(), cols.join(",")),
                ));
            }
            rows.push((k + 1, row));
        }
        let columns = columns.ok_or_else(|| bad(0, "no header line".into()))?;
        if rows.is_empty() {
            return Err(bad(0, "no data rows".into()));
        }
        Ok(RefTable {
            path: path.to_path_buf(),
            comments,
            columns,
            rows,
        })
    }

    fn index(&self, name: &str) -> Result<usize, ValidateError> {
        self.columns
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| ValidateError::RefFormat {
                path: self.path.clone(),
                line: 0,
                message: format!("no column `{name}` (columns: {})", self.columns.join(", ")),
            })
    }

    fn number(&self, line: usize, cell: &str) -> Result<f64, ValidateError> {
        cell.parse::<f64>().map_err(|e| ValidateError::RefFormat {
            path: self.path.clone(),
            line,
            message: format!("`{cell}` is not a number: {e}"),
        })
    }

    /// The numbers of the column `name`.
    pub fn column(&self, name: &str) -> Result<Vec<f64>, ValidateError> {
        let k = self.index(name)?;
        self.rows.iter().map(|(line, r)| self.number(*line, &r[k])).collect()
    }

    /// The number in column `value` of the row whose column `key` is `name` (a parameter table).
    pub fn lookup(&self, key: &str, name: &str, value: &str) -> Result<f64, ValidateError> {
        let (k, v) = (self.index(key)?, self.index(value)?);
        let (line, row) = self
            .rows
            .iter()
            .find(|(_, r)| r[k] == name)
            .ok_or_else(|| ValidateError::RefFormat {
                path: self.path.clone(),
                line: 0,
                message: format!("no row with {key} = `{name}`"),
            })?;
        self.number(*line, &row[v])
    }

    /// Two columns as (x, y) points, sorted by x (digitised files keep the source's order).
    pub fn points(&self, x: &str, y: &str) -> Result<Vec<(f64, f64)>, ValidateError> {
        let mut p: Vec<(f64, f64)> = self.column(x)?.into_iter().zip(self.column(y)?).collect();
        p.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_comments_header_and_rows() {
        let t = RefTable::parse("# a\n# b\nT,Z\n0.41,1.11\n\n0.84,1.22\n", Path::new("x.csv")).unwrap();
        assert_eq!(t.comments, vec!["a", "b"]);
        assert_eq!(t.columns, vec!["T", "Z"]);
        assert_eq!(t.column("Z").unwrap(), vec![1.11, 1.22]);
    }

    #[test]
    fn rejects_bad_rows() {
        let t = RefTable::parse("T,Z\n1,x\n", Path::new("x.csv")).unwrap();
        let e = t.column("Z").unwrap_err();
        assert!(e.to_string().contains("x.csv:2"), "{e}");
        let e = RefTable::parse("T,Z\n1\n", Path::new("x.csv")).unwrap_err();
        assert!(e.to_string().contains("1 values for the 2 columns"), "{e}");
        assert!(RefTable::parse("# only\n", Path::new("x.csv")).is_err());
    }

    #[test]
    fn quoted_cells_and_lookup() {
        let t = RefTable::parse(
            "name,value,note\nc0,\"10, or so\",x\ng,1.0,\"gy = -1\"\n",
            Path::new("p.csv"),
        )
        .unwrap();
        assert_eq!(t.rows[0].1[1], "10, or so");
        assert_eq!(t.lookup("name", "g", "value").unwrap(), 1.0);
        assert!(t.lookup("name", "c0", "value").is_err());
    }
}
