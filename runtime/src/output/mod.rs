//! The files a run leaves in its output folder:
//!
//! - [`StatsWriter`]: `stats.csv`, one row per step, append-only and flushed per row
//!   ([`STEP_COLUMNS`], [`read_stats`]);
//! - [`write_vtu`], [`write_pvd`], [`VtkSeries`]: VTK XML frames (`.vtu`) and their ParaView
//!   collection (`.pvd`);
//! - [`render_png`], [`render_picture`]: a PNG picture of the particles coloured by a value;
//! - [`Checkpoint`]: a bit-exact binary snapshot to resume a run from;
//! - [`clear_previous_run`], [`clear_frames_from`]: a new run into a used folder starts clean.
//!
//! Every whole file is written to a temporary name in its own folder and renamed into place,
//! so neither bad input nor a failure half-way ever leaves a damaged file under the final
//! name, and a file written before is either replaced whole or left as it was. Bad input is
//! an [`OutputError`] naming the file, never a panic.

mod checkpoint;
mod picture;
mod run_folder;
mod stats;
mod vtk;

pub use checkpoint::{CHECKPOINT_MAGIC, CHECKPOINT_VERSION, Checkpoint, CheckpointSet};
pub use picture::{Picture, render_picture, render_png, viridis};
pub use run_folder::{clear_frames_from, clear_previous_run};
pub use stats::{STEP_COLUMNS, StatsWriter, format_value, read_stats};
pub use vtk::{VtkArray, VtkSeries, read_pvd, write_pvd, write_vtu};

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// An output file could not be written or read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}", path = .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The caller's data cannot be written as asked (wrong lengths, bad names, ...).
    #[error("{path}: {message}", path = .path.display())]
    Invalid { path: PathBuf, message: String },
    /// The file's content is malformed.
    #[error("{path}: {message}", path = .path.display())]
    Corrupt { path: PathBuf, message: String },
    /// The file ends before its content does.
    #[error("{path}: truncated file: {message}", path = .path.display())]
    Truncated { path: PathBuf, message: String },
    /// The file does not start with the checkpoint magic bytes.
    #[error("{path}: not an adasph checkpoint (wrong magic bytes)", path = .path.display())]
    BadMagic { path: PathBuf },
    /// The checkpoint was written by another version of the format.
    #[error("{path}: checkpoint format version {found} is not supported (this build reads version {supported})", path = .path.display())]
    BadVersion { path: PathBuf, found: u32, supported: u32 },
    /// A CSV file's header is not the one expected.
    #[error("{path}: columns {found:?} do not match the expected {expected:?}", path = .path.display())]
    ColumnMismatch {
        path: PathBuf,
        expected: Vec<String>,
        found: Vec<String>,
    },
}

impl OutputError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            OutputError::Io { path, .. }
            | OutputError::Invalid { path, .. }
            | OutputError::Corrupt { path, .. }
            | OutputError::Truncated { path, .. }
            | OutputError::BadMagic { path }
            | OutputError::BadVersion { path, .. }
            | OutputError::ColumnMismatch { path, .. } => path,
        }
    }
}

pub(crate) fn io_error(path: &Path, source: std::io::Error) -> OutputError {
    OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn invalid(path: &Path, message: impl Into<String>) -> OutputError {
    OutputError::Invalid {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

pub(crate) fn corrupt(path: &Path, message: impl Into<String>) -> OutputError {
    OutputError::Corrupt {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// Writes `bytes` to a temporary file beside `path` and renames it onto `path`: readers see
/// either the old file or the whole new one. With `durable` the data is synced to disk before
/// the rename.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8], durable: bool) -> Result<(), OutputError> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| invalid(path, "the path does not name a file"))?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let tmp = dir.join(format!(
        ".{}.tmp-{}-{}",
        name.to_string_lossy(),
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let mut file = fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        if durable {
            file.sync_all()?;
        }
        drop(file);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(io_error(path, e));
    }
    Ok(())
}
