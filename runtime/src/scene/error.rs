//! [`SceneError`]: one line naming the file, the key path and the offending value.

use serde_json::Value;

/// A scene that cannot be read or cannot describe a simulation.
///
/// `Display` is one line: `FILE: `KEY` = VALUE: MESSAGE`, where `KEY` is the key path in the
/// scene's JSON (`solver.kind`, `fluid[0].min`, `--set` for a malformed override) and `VALUE`
/// the offending value as JSON.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}: `{key}` = {value}: {message}")]
pub struct SceneError {
    pub file: String,
    pub key: String,
    pub value: String,
    pub message: String,
}

/// The longest value text kept in a message (longer ones are cut, with an ellipsis).
const MAX_VALUE_CHARS: usize = 120;

/// Text on one line, at most `max` characters.
pub(crate) fn one_line(text: &str, max: usize) -> String {
    let flat: String = text
        .chars()
        .map(|c| if c == '\n' || c == '\r' || c == '\t' { ' ' } else { c })
        .collect();
    if flat.chars().count() > max {
        let mut cut: String = flat.chars().take(max).collect();
        cut.push_str("...");
        cut
    } else {
        flat
    }
}

impl SceneError {
    pub(crate) fn new(
        file: impl Into<String>,
        key: impl Into<String>,
        value: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        SceneError {
            file: one_line(&file.into(), usize::MAX),
            key: one_line(&key.into(), MAX_VALUE_CHARS),
            value: one_line(&value.into(), MAX_VALUE_CHARS),
            message: one_line(&message.into(), 4 * MAX_VALUE_CHARS),
        }
    }
}

/// A JSON value as compact text, for the `value` of an error.
pub(crate) fn json_text(v: &Value) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "?".to_string())
}

/// A number as an error value: `0.05`, `1000`, `1e-7`, `1e300`, `NaN`, `inf`.
pub(crate) fn num(x: f64) -> String {
    if x == 0.0 {
        "0".to_string()
    } else if x.is_finite() && x != 0.0 && (x.abs() >= 1e15 || x.abs() < 1e-5) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// The first `dim` components of a vector, as `[a, b, c]`.
pub(crate) fn vec_text(v: &[f64; 3], dim: u32) -> String {
    let d = if dim == 2 { 2 } else { 3 };
    let parts: Vec<String> = v[..d].iter().map(|x| num(*x)).collect();
    format!("[{}]", parts.join(", "))
}
