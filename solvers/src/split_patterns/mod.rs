//! Split patterns: where the children of a split particle go and what mass each takes.

use adasph_runtime::SphKernelKind;

pub const MIN_CHILDREN: usize = 2;
pub const MAX_CHILDREN: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PatternKind {
    Regular,
    Optimised,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatternError {
    #[error("no optimised split patterns are stored for {dim}-D, {kernel:?}, support factor {support_factor}")]
    NoData {
        dim: u32,
        kernel: SphKernelKind,
        support_factor: f64,
    },
}

/// n = 2..=16 packed: the children of n start at n(n-1)/2 - 1.
#[derive(Clone, Debug, PartialEq)]
pub struct PatternTable {
    pub offsets: Vec<f64>,
    pub mass_fractions: Vec<f64>,
}

pub fn pattern_table(
    kind: PatternKind,
    dim: u32,
    kernel: SphKernelKind,
    support_factor: f64,
) -> Result<PatternTable, PatternError> {
    if kind == PatternKind::Optimised {
        return Err(PatternError::NoData {
            dim,
            kernel,
            support_factor,
        });
    }
    let spacing = 1.0 / support_factor;
    let radius = 0.35 * spacing;
    let mut offsets = Vec::new();
    let mut mass_fractions = Vec::new();
    for n in MIN_CHILDREN..=MAX_CHILDREN {
        for c in 0..n {
            let t = (c as f64 + 0.5) / n as f64;
            if dim == 2 {
                let a = std::f64::consts::TAU * c as f64 / n as f64;
                offsets.extend_from_slice(&[radius * a.cos(), radius * a.sin()]);
            } else {
                let z = 1.0 - 2.0 * t;
                let r = (1.0 - z * z).sqrt();
                let a = std::f64::consts::PI * (3.0 - 5f64.sqrt()) * c as f64;
                offsets.extend_from_slice(&[radius * r * a.cos(), radius * r * a.sin(), radius * z]);
            }
            mass_fractions.push(1.0 / n as f64);
        }
    }
    Ok(PatternTable {
        offsets,
        mass_fractions,
    })
}
