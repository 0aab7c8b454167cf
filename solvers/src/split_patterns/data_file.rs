//! The format of solvers/data/split_patterns.json, the optimised patterns that
//! `adasph patterns` writes: sets of patterns, one set per (dim, kernel, support factor).

use super::{PatternError, SplitPattern};
use adasph_runtime::SphKernelKind;
use serde::{Deserialize, Serialize};

/// The whole file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatternData {
    /// How the file was made (the command and the objective), for a reader.
    pub generator: String,
    pub sets: Vec<PatternSet>,
}

/// The patterns of one dimension, kernel and support factor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatternSet {
    pub dim: u32,
    /// `wendland_c4` or `cubic_spline` (the scene file's names).
    pub kernel: String,
    pub support_factor: f64,
    pub patterns: Vec<StoredPattern>,
}

/// One pattern: `dim` offset components per child (units of the parent's support radius),
/// one mass fraction per child, and the errors of the lattice measure when it was written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredPattern {
    pub n: usize,
    pub offsets: Vec<Vec<f64>>,
    pub mass_fractions: Vec<f64>,
    pub mean_abs_error: f64,
    pub max_abs_error: f64,
}

impl PatternData {
    pub fn parse(json: &str) -> Result<PatternData, PatternError> {
        serde_json::from_str(json).map_err(|e| PatternError::Data(e.to_string()))
    }

    /// The set for (dim, kernel, support factor), if stored.
    pub fn set(&self, dim: u32, kernel: SphKernelKind, support_factor: f64) -> Option<&PatternSet> {
        self.sets.iter().find(|s| s.matches(dim, kernel, support_factor))
    }

    /// Put `pattern` into its set (made if missing), replacing a stored pattern of the same n.
    pub fn insert(&mut self, dim: u32, kernel: SphKernelKind, support_factor: f64, pattern: StoredPattern) {
        let index = match self.sets.iter().position(|s| s.matches(dim, kernel, support_factor)) {
            Some(k) => k,
            None => {
                self.sets.push(PatternSet {
                    dim,
                    kernel: kernel_name(kernel).to_string(),
                    support_factor,
                    patterns: Vec::new(),
                });
                self.sets.len() - 1
            }
        };
        let set = &mut self.sets[index];
        set.patterns.retain(|p| p.n != pattern.n);
        set.patterns.push(pattern);
        set.patterns.sort_by_key(|p| p.n);
    }

    /// The stored sets, for an error message: "2-D wendland_c4 support 2, ...".
    pub fn describe(&self) -> String {
        if self.sets.is_empty() {
            return "none".into();
        }
        let names: Vec<String> = self
            .sets
            .iter()
            .map(|s| format!("{}-D {} support {}", s.dim, s.kernel, s.support_factor))
            .collect();
        names.join(", ")
    }
}

impl PatternSet {
    fn matches(&self, dim: u32, kernel: SphKernelKind, support_factor: f64) -> bool {
        // The factor is written by the generator from the same literal; the tolerance only
        // forgives a decimal round trip.
        self.dim == dim && self.kernel == kernel_name(kernel) && (self.support_factor - support_factor).abs() <= 1e-12
    }
}

impl StoredPattern {
    /// The stored pattern as a [`SplitPattern`], checked: n children, `dim` finite offset
    /// components each, positive fractions summing to 1 within 1e-12.
    pub fn to_pattern(&self, dim: u32) -> Result<SplitPattern, PatternError> {
        let d = dim as usize;
        let bad = |what: String| PatternError::Data(format!("{dim}-D pattern n = {}: {what}", self.n));
        if self.offsets.len() != self.n || self.mass_fractions.len() != self.n {
            return Err(bad(format!(
                "{} offsets and {} mass fractions for {} children",
                self.offsets.len(),
                self.mass_fractions.len(),
                self.n
            )));
        }
        let mut offsets = Vec::with_capacity(self.n);
        for (c, o) in self.offsets.iter().enumerate() {
            if o.len() != d || o.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("offset {c} is {o:?}, not {d} finite numbers")));
            }
            let mut full = [0.0; 3];
            full[..d].copy_from_slice(o);
            offsets.push(full);
        }
        if let Some(f) = self.mass_fractions.iter().find(|f| !(f.is_finite() && **f > 0.0)) {
            return Err(bad(format!("mass fraction {f} is not positive")));
        }
        let sum: f64 = self.mass_fractions.iter().sum();
        if (sum - 1.0).abs() > 1e-12 {
            return Err(bad(format!("mass fractions sum to {sum}, not 1")));
        }
        Ok(SplitPattern {
            n: self.n,
            offsets,
            mass_fractions: self.mass_fractions.clone(),
        })
    }
}

/// The scene file's name of a kernel.
pub fn kernel_name(kernel: SphKernelKind) -> &'static str {
    match kernel {
        SphKernelKind::WendlandC4 => "wendland_c4",
        SphKernelKind::CubicSpline => "cubic_spline",
    }
}

/// The kernel of a scene file's name.
pub fn kernel_from_name(name: &str) -> Option<SphKernelKind> {
    match name {
        "wendland_c4" => Some(SphKernelKind::WendlandC4),
        "cubic_spline" => Some(SphKernelKind::CubicSpline),
        _ => None,
    }
}
