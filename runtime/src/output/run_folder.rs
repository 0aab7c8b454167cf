//! The files one run owns in its output folder, so that a new run into a folder used before
//! starts clean: otherwise a shorter run, or one stopped early, would sit beside the frames,
//! pictures and checkpoint of the earlier one, and a reader could not tell which is which.

use super::OutputError;
use std::fs;
use std::path::Path;

/// The whole files a run writes besides its frames (`stats.csv` is rewritten anyway).
const RUN_FILES: [&str; 3] = ["stats.csv", "checkpoint.bin", "final.png"];

/// The number NNNNN of a frame `PREFIX_NNNNN.vtu` or its picture `PREFIX_NNNNN.png` (five
/// or more digits); `None` for any other name.
fn frame_number(name: &str, prefix: &str) -> Option<usize> {
    let rest = name.strip_prefix(prefix)?.strip_prefix('_')?;
    let digits = rest.strip_suffix(".vtu").or_else(|| rest.strip_suffix(".png"))?;
    if digits.len() < 5 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

/// Removes what an earlier run left in `dir`: its frames `PREFIX_NNNNN.vtu` and
/// `PREFIX_NNNNN.png`, their collection `PREFIX.pvd`, `stats.csv`, `checkpoint.bin` and
/// `final.png`. Nothing else in the folder is touched. Returns how many files were removed;
/// a missing folder has none.
pub fn clear_previous_run(dir: impl AsRef<Path>, prefix: &str) -> Result<usize, OutputError> {
    remove_files(dir.as_ref(), |name| {
        RUN_FILES.contains(&name) || frame_number(name, prefix).is_some() || name.strip_prefix(prefix) == Some(".pvd")
    })
}

/// Removes the frames of `dir` numbered `kept` or above (`PREFIX_NNNNN.vtu` and the pictures
/// `PREFIX_NNNNN.png`): on a resume, the ones an earlier run wrote after the checkpoint, which
/// the resumed series no longer lists. Returns how many files were removed.
pub fn clear_frames_from(dir: impl AsRef<Path>, prefix: &str, kept: usize) -> Result<usize, OutputError> {
    remove_files(dir.as_ref(), |name| {
        frame_number(name, prefix).is_some_and(|k| k >= kept)
    })
}

/// Removes the plain files of `dir` whose names `owned` accepts.
fn remove_files(dir: &Path, owned: impl Fn(&str) -> bool) -> Result<usize, OutputError> {
    let io = |path: &Path, source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(e) => return Err(io(dir, e)),
    };
    let mut removed = 0;
    for entry in entries {
        let entry = entry.map_err(|e| io(dir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        if owned(name) && entry.file_type().map_err(|e| io(&entry.path(), e))?.is_file() {
            fs::remove_file(entry.path()).map_err(|e| io(&entry.path(), e))?;
            removed += 1;
        }
    }
    Ok(removed)
}
