//! Split patterns for spatially adaptive SPH (Winchenbach & Kolb 2021, "Optimized refinement
//! for spatially adaptive SPH", WK21): where the n children of a split particle go and which
//! share of its mass each takes.
//!
//! A parent p (mass m_p, support h_p, at x_p) split into n children gives child c the position
//! x_p + h_p o_c, the mass m_p f_c, the support h_p f_c^(1/d) (support follows mass) and the
//! parent's velocity. Two kinds of pattern:
//! - [`PatternKind::Regular`]: equal masses on a fixed arrangement (`regular.rs`);
//! - [`PatternKind::Optimised`]: offsets and masses that minimise the density error of the
//!   split in a uniform lattice (`density_error.rs`), computed by `adasph patterns` and stored
//!   in solvers/data/split_patterns.json (`stored.rs`, `data_file.rs`).

pub mod data_file;
pub mod density_error;
pub mod regular;
pub mod stored;

use adasph_runtime::SphKernelKind;

pub use data_file::{PatternData, PatternSet, StoredPattern, kernel_from_name, kernel_name};
pub use density_error::{DensityErrors, SplitLattice, density_errors};

/// The fewest children a split makes.
pub const MIN_CHILDREN: usize = 2;
/// The most children a split makes.
pub const MAX_CHILDREN: usize = 16;
/// The children of every n in [`MIN_CHILDREN`, `MAX_CHILDREN`] together (the length of a
/// [`PatternTable`]).
pub const TABLE_CHILDREN: usize = first_child(MAX_CHILDREN + 1);

/// Which family of patterns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PatternKind {
    /// Equal masses on a fixed arrangement, defined in code.
    Regular,
    /// Offsets and masses optimised for the lattice density error (stored data).
    Optimised,
}

/// The pattern of one split into `n` children.
#[derive(Clone, Debug, PartialEq)]
pub struct SplitPattern {
    pub n: usize,
    /// Child offsets from the parent in units of the parent's support radius (third
    /// component 0 in 2-D).
    pub offsets: Vec<[f64; 3]>,
    /// The children's shares of the parent's mass (positive, summing to 1).
    pub mass_fractions: Vec<f64>,
}

/// Every pattern n = 2..=16 of one (kind, dim, kernel, support factor), packed for a kernel to
/// index: the children of n start at child [`first_child`]`(n)` = n(n-1)/2 - 1.
#[derive(Clone, Debug, PartialEq)]
pub struct PatternTable {
    /// `dim` values per child.
    pub offsets: Vec<f64>,
    /// One value per child.
    pub mass_fractions: Vec<f64>,
}

/// Why a pattern could not be given.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum PatternError {
    #[error("split patterns exist for 2-D and 3-D, not {0}-D")]
    Dimension(u32),
    #[error("a split makes {MIN_CHILDREN} to {MAX_CHILDREN} children, not {0}")]
    ChildCount(usize),
    #[error("support factor {0} is not a finite number of at least 1 (h / spacing)")]
    SupportFactor(f64),
    #[error(
        "no optimised split patterns for {dim}-D, kernel {kernel}, support factor {support_factor} \
         (stored: {available}); run `adasph patterns` to compute them"
    )]
    NoOptimisedData {
        dim: u32,
        kernel: &'static str,
        support_factor: f64,
        available: String,
    },
    #[error("optimised split patterns for {dim}-D, kernel {kernel}: no pattern for n = {n}")]
    MissingPattern { dim: u32, kernel: &'static str, n: usize },
    #[error("split pattern data: {0}")]
    Data(String),
    #[error("split pattern {0}")]
    InvalidPattern(String),
}

/// The first child index of the pattern for `n` children in a [`PatternTable`]:
/// 2 + 3 + ... + (n - 1) = n(n-1)/2 - 1.
pub const fn first_child(n: usize) -> usize {
    n * (n - 1) / 2 - 1
}

impl PatternTable {
    /// The pattern for `n` children, unpacked.
    pub fn pattern(&self, dim: u32, n: usize) -> Result<SplitPattern, PatternError> {
        check_child_count(n)?;
        let d = check_dim(dim)? as usize;
        let start = first_child(n);
        if self.mass_fractions.len() < start + n || self.offsets.len() < (start + n) * d {
            return Err(PatternError::Data(format!("the table holds no children for n = {n}")));
        }
        let offsets = (start..start + n)
            .map(|c| {
                let mut o = [0.0; 3];
                o[..d].copy_from_slice(&self.offsets[c * d..(c + 1) * d]);
                o
            })
            .collect();
        Ok(SplitPattern {
            n,
            offsets,
            mass_fractions: self.mass_fractions[start..start + n].to_vec(),
        })
    }

    fn pack(dim: u32, patterns: &[SplitPattern]) -> PatternTable {
        let d = dim as usize;
        let mut table = PatternTable {
            offsets: Vec::with_capacity(TABLE_CHILDREN * d),
            mass_fractions: Vec::with_capacity(TABLE_CHILDREN),
        };
        for p in patterns {
            for (o, f) in p.offsets.iter().zip(&p.mass_fractions) {
                table.offsets.extend_from_slice(&o[..d]);
                table.mass_fractions.push(*f);
            }
        }
        table
    }
}

/// Every pattern n = 2..=16 of `kind`, packed (see [`PatternTable`]).
pub fn pattern_table(
    kind: PatternKind,
    dim: u32,
    kernel: SphKernelKind,
    support_factor: f64,
) -> Result<PatternTable, PatternError> {
    let patterns = (MIN_CHILDREN..=MAX_CHILDREN)
        .map(|n| split_pattern(kind, dim, kernel, support_factor, n))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(PatternTable::pack(dim, &patterns))
}

/// The pattern of `kind` for `n` children.
pub fn split_pattern(
    kind: PatternKind,
    dim: u32,
    kernel: SphKernelKind,
    support_factor: f64,
    n: usize,
) -> Result<SplitPattern, PatternError> {
    check_dim(dim)?;
    check_child_count(n)?;
    check_support_factor(support_factor)?;
    match kind {
        PatternKind::Regular => Ok(regular::regular_pattern(dim, support_factor, n)),
        PatternKind::Optimised => stored::optimised_pattern(stored::STORED_DATA, dim, kernel, support_factor, n),
    }
}

pub(crate) fn check_dim(dim: u32) -> Result<u32, PatternError> {
    if dim == 2 || dim == 3 {
        Ok(dim)
    } else {
        Err(PatternError::Dimension(dim))
    }
}

pub(crate) fn check_child_count(n: usize) -> Result<usize, PatternError> {
    if (MIN_CHILDREN..=MAX_CHILDREN).contains(&n) {
        Ok(n)
    } else {
        Err(PatternError::ChildCount(n))
    }
}

pub(crate) fn check_support_factor(support_factor: f64) -> Result<f64, PatternError> {
    if support_factor.is_finite() && support_factor >= 1.0 {
        Ok(support_factor)
    } else {
        Err(PatternError::SupportFactor(support_factor))
    }
}
