//! The density error of a split (WK21, Sec. 4): a parent at the origin of a uniform lattice
//! (spacing dx, support h = support_factor dx, rest density 1, every lattice particle of the
//! mass that gives it exactly the rest density) is replaced by its children, and the SPH
//! density rho_k = sum_j m_j W(x_k - x_j, (h_k + h_j)/2), self included, is summed by brute
//! force at every child and at every lattice particle that a child reaches. The error of
//! particle k is e_k = rho_k / rho0 - 1.
//!
//! Units: the parent's support is 1 (so offsets are positions), rho0 = 1.

use super::{PatternError, SplitPattern, check_dim, check_support_factor};
use crate::simulation::lattice_mass;
use adasph_runtime::SVec;
use adasph_runtime::SphKernelKind;
use adasph_runtime::sph_kernel::w_of;

/// A uniform lattice around a parent at the origin, large enough for children up to
/// `child_reach` support radii from the origin.
#[derive(Clone, Debug)]
pub struct SplitLattice {
    dim: u32,
    kernel: SphKernelKind,
    spacing: f64,
    mass: f64,
    child_reach: f64,
    /// Every lattice site within child_reach + 2 of the origin but the origin, nearest first:
    /// the particles within child_reach + 1 (all a child can reach) have their whole
    /// neighbourhood (radius 1) in the list.
    sites: Vec<[f64; 3]>,
}

/// The errors e_k = rho_k / rho0 - 1 after a split.
#[derive(Clone, Debug, PartialEq)]
pub struct DensityErrors {
    /// One per child, in the pattern's order.
    pub children: Vec<f64>,
    /// One per lattice particle that some child reaches, in the lattice's order.
    pub neighbours: Vec<f64>,
    /// Mean and max of |e| over the children and those neighbours.
    pub mean_abs: f64,
    pub max_abs: f64,
}

impl SplitLattice {
    pub fn new(dim: u32, kernel: SphKernelKind, support_factor: f64, child_reach: f64) -> Result<Self, PatternError> {
        check_dim(dim)?;
        check_support_factor(support_factor)?;
        if !(child_reach.is_finite() && (0.0..=4.0).contains(&child_reach)) {
            return Err(PatternError::InvalidPattern(format!(
                "children reach {child_reach} support radii; the lattice is built for 0 to 4"
            )));
        }
        let spacing = 1.0 / support_factor;
        let radius = child_reach + 2.0;
        let steps = (radius / spacing).ceil() as i64;
        let range = -steps..=steps;
        let z_range = if dim == 2 { 0..=0 } else { range.clone() };
        let mut sites = Vec::new();
        for a in range.clone() {
            for b in range.clone() {
                for c in z_range.clone() {
                    let x = [a as f64 * spacing, b as f64 * spacing, c as f64 * spacing];
                    let r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
                    if (a, b, c) != (0, 0, 0) && r2 <= radius * radius {
                        sites.push(x);
                    }
                }
            }
        }
        sites.sort_by(|p, q| norm2(p).total_cmp(&norm2(q)));
        Ok(SplitLattice {
            dim,
            kernel,
            spacing,
            mass: lattice_mass(kernel, dim, spacing, 1.0, 1.0),
            child_reach,
            sites,
        })
    }

    /// A lattice sized for `pattern`'s farthest child.
    pub fn for_pattern(
        dim: u32,
        kernel: SphKernelKind,
        support_factor: f64,
        pattern: &SplitPattern,
    ) -> Result<Self, PatternError> {
        let reach = pattern.offsets.iter().map(norm2).fold(0.0, f64::max).sqrt();
        Self::new(dim, kernel, support_factor, reach)
    }

    pub fn dim(&self) -> u32 {
        self.dim
    }
    pub fn kernel(&self) -> SphKernelKind {
        self.kernel
    }
    /// dx in units of the parent's support.
    pub fn spacing(&self) -> f64 {
        self.spacing
    }
    /// The mass of a lattice particle (and of the parent).
    pub fn mass(&self) -> f64 {
        self.mass
    }
    /// The lattice sites but the parent's, nearest first.
    pub fn sites(&self) -> &[[f64; 3]] {
        &self.sites
    }
    /// The sites a child within `child_reach` of the origin can reach (|x| < child_reach + 1).
    pub fn reachable_sites(&self, child_reach: f64) -> &[[f64; 3]] {
        let r = child_reach + 1.0;
        let count = self.sites.iter().take_while(|x| norm2(x) < r * r).count();
        &self.sites[..count]
    }

    /// The density errors after replacing the parent by `pattern`'s children.
    pub fn density_errors(&self, pattern: &SplitPattern) -> Result<DensityErrors, PatternError> {
        self.check(pattern)?;
        Ok(match self.dim {
            2 => self.errors_in::<2>(pattern),
            _ => self.errors_in::<3>(pattern),
        })
    }

    fn check(&self, p: &SplitPattern) -> Result<(), PatternError> {
        let bad = |what: String| Err(PatternError::InvalidPattern(format!("n = {}: {what}", p.n)));
        if p.n == 0 || p.offsets.len() != p.n || p.mass_fractions.len() != p.n {
            return bad(format!(
                "{} offsets and {} mass fractions",
                p.offsets.len(),
                p.mass_fractions.len()
            ));
        }
        for (o, f) in p.offsets.iter().zip(&p.mass_fractions) {
            if o.iter().any(|v| !v.is_finite()) || norm2(o).sqrt() > self.child_reach + 1e-12 {
                return bad(format!("offset {o:?} is not finite or beyond the lattice's reach"));
            }
            if !(f.is_finite() && *f > 0.0) {
                return bad(format!("mass fraction {f} is not positive"));
            }
        }
        Ok(())
    }

    fn errors_in<const D: usize>(&self, pattern: &SplitPattern) -> DensityErrors {
        let d = D as f64;
        let at = |x: &[f64; 3]| SVec::<f64, D>(std::array::from_fn(|k| x[k]));
        let children: Vec<(SVec<f64, D>, f64, f64)> = pattern
            .offsets
            .iter()
            .zip(&pattern.mass_fractions)
            .map(|(o, f)| (at(o), self.mass * f, f.powf(1.0 / d)))
            .collect();
        let lattice: Vec<SVec<f64, D>> = self.sites.iter().map(at).collect();
        let w = |r: SVec<f64, D>, h: f64| w_of::<f64, D>(self.kernel, r, h);
        // rho at a point of support hk, from every lattice particle and every child.
        let density = |x: SVec<f64, D>, hk: f64| {
            let from_lattice: f64 = lattice.iter().map(|&y| self.mass * w(x - y, 0.5 * (hk + 1.0))).sum();
            let from_children: f64 = children.iter().map(|&(y, m, h)| m * w(x - y, 0.5 * (hk + h))).sum();
            from_lattice + from_children
        };
        let child_errors: Vec<f64> = children.iter().map(|&(x, _, h)| density(x, h) - 1.0).collect();
        let neighbour_errors: Vec<f64> = lattice
            .iter()
            .filter(|&&x| children.iter().any(|&(y, _, h)| (x - y).length() < 0.5 * (1.0 + h)))
            .map(|&x| density(x, 1.0) - 1.0)
            .collect();
        let all = || child_errors.iter().chain(&neighbour_errors).map(|e| e.abs());
        let count = child_errors.len() + neighbour_errors.len();
        DensityErrors {
            mean_abs: all().sum::<f64>() / count as f64,
            max_abs: all().fold(0.0, f64::max),
            children: child_errors,
            neighbours: neighbour_errors,
        }
    }
}

/// The density errors of `pattern` in a lattice sized for it.
pub fn density_errors(
    dim: u32,
    kernel: SphKernelKind,
    support_factor: f64,
    pattern: &SplitPattern,
) -> Result<DensityErrors, PatternError> {
    SplitLattice::for_pattern(dim, kernel, support_factor, pattern)?.density_errors(pattern)
}

fn norm2(x: &[f64; 3]) -> f64 {
    x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
}
