//! The optimised patterns compiled into the crate from solvers/data/split_patterns.json.

use super::{PatternError, SplitPattern, data_file::PatternData, kernel_name};
use adasph_runtime::SphKernelKind;

/// The file's text, as committed (regenerate with `adasph patterns`).
pub const STORED_DATA: &str = include_str!("../../data/split_patterns.json");

/// The optimised pattern for `n` children from the JSON text `json`.
pub fn optimised_pattern(
    json: &str,
    dim: u32,
    kernel: SphKernelKind,
    support_factor: f64,
    n: usize,
) -> Result<SplitPattern, PatternError> {
    let data = PatternData::parse(json)?;
    let set = data
        .set(dim, kernel, support_factor)
        .ok_or_else(|| PatternError::NoOptimisedData {
            dim,
            kernel: kernel_name(kernel),
            support_factor,
            available: data.describe(),
        })?;
    let stored = set
        .patterns
        .iter()
        .find(|p| p.n == n)
        .ok_or(PatternError::MissingPattern {
            dim,
            kernel: kernel_name(kernel),
            n,
        })?;
    stored.to_pattern(dim)
}
