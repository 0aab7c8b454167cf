//! The optimiser's least-squares objective (WK21, Sec. 4): the residuals e_k = rho_k/rho0 - 1
//! of the lattice density measure (adasph_solvers::split_patterns::density_error) at every
//! child and every lattice particle a child can reach, plus two barriers, and their analytic
//! Jacobian. The barriers keep children within `CHILD_LIMIT` support radii of the parent and
//! their masses within a factor `MASS_RATIO` of m_p / n: without the second, the optimiser
//! parks nearly massless children where the lattice alone gives them rest density (a child's
//! own term m_c W(0, h_c) does not shrink with its mass, h_c ~ m_c^(1/d)), which removes them
//! from the error without them doing anything.
//!
//! Parameters, for n children in d dimensions: the offsets o_c (d each, units of the parent's
//! support h = 1), then n logits z_c with f = softmax(z), so every fraction is positive and
//! they sum to 1 without a constraint. m_c = m f_c, h_c = f_c^(1/d).

use adasph_runtime::SVec;
use adasph_runtime::sph_kernel::{dw_dh_of, grad_w_of, w_of};
use adasph_solvers::split_patterns::{PatternError, SplitLattice, SplitPattern};

/// How far from the parent a child may go (support radii): one lattice spacing at support
/// factor 2. Children fill the hole the parent leaves; none was seen to want to go farther.
pub const CHILD_LIMIT: f64 = 0.5;
/// The lattice is built for children up to here, so that a child slightly past the soft
/// barrier is still measured exactly.
pub const LATTICE_REACH: f64 = 0.65;
/// The barrier's residual per support radius beyond `CHILD_LIMIT`.
const BARRIER_WEIGHT: f64 = 100.0;
/// Children's masses stay within m_p / n times [1 / MASS_RATIO, MASS_RATIO].
pub const MASS_RATIO: f64 = 2.0;
/// The mass barrier's residual per unit of |ln(n f_c)| beyond ln MASS_RATIO.
const MASS_WEIGHT: f64 = 10.0;

/// The objective for one (dim, kernel, support factor, n).
pub struct Objective {
    pub n: usize,
    pub dim: usize,
    kernel: adasph_runtime::SphKernelKind,
    mass: f64,
    sites: Vec<[f64; 3]>,
}

impl Objective {
    pub fn new(lattice: &SplitLattice, n: usize) -> Objective {
        Objective {
            n,
            dim: lattice.dim() as usize,
            kernel: lattice.kernel(),
            mass: lattice.mass(),
            sites: lattice.reachable_sites(LATTICE_REACH).to_vec(),
        }
    }

    pub fn parameters(&self) -> usize {
        self.n * (self.dim + 1)
    }

    pub fn residuals(&self) -> usize {
        3 * self.n + self.sites.len()
    }

    /// The parameters of a pattern (logits ln f_c).
    pub fn encode(&self, pattern: &SplitPattern) -> Vec<f64> {
        let mut x: Vec<f64> = pattern.offsets.iter().flat_map(|o| o[..self.dim].to_vec()).collect();
        x.extend(pattern.mass_fractions.iter().map(|f| f.ln()));
        x
    }

    /// The pattern of parameters `x`; the fractions are renormalised so that they sum to 1
    /// to rounding.
    pub fn decode(&self, x: &[f64]) -> SplitPattern {
        let d = self.dim;
        let offsets = (0..self.n)
            .map(|c| {
                let mut o = [0.0; 3];
                o[..d].copy_from_slice(&x[c * d..(c + 1) * d]);
                o
            })
            .collect();
        SplitPattern {
            n: self.n,
            offsets,
            mass_fractions: softmax(&x[self.n * d..]),
        }
    }

    /// The residuals at `x` and, if `jacobian` is given, their Jacobian (row-major,
    /// residuals() x parameters()).
    pub fn evaluate(&self, x: &[f64], jacobian: Option<&mut Vec<f64>>) -> Vec<f64> {
        match self.dim {
            2 => self.evaluate_in::<2>(x, jacobian),
            _ => self.evaluate_in::<3>(x, jacobian),
        }
    }

    /// 1/2 the sum of squared residuals.
    pub fn cost(&self, x: &[f64]) -> f64 {
        0.5 * self.evaluate(x, None).iter().map(|r| r * r).sum::<f64>()
    }

    fn evaluate_in<const D: usize>(&self, x: &[f64], mut jacobian: Option<&mut Vec<f64>>) -> Vec<f64> {
        let (n, m, d) = (self.n, self.mass, D as f64);
        let kind = self.kernel;
        let f = softmax(&x[n * D..]);
        let pos: Vec<SVec<f64, D>> = (0..n).map(|c| SVec(std::array::from_fn(|k| x[c * D + k]))).collect();
        let hc: Vec<f64> = f.iter().map(|fc| fc.powf(1.0 / d)).collect();
        let sites: Vec<SVec<f64, D>> = self.sites.iter().map(|s| SVec(std::array::from_fn(|k| s[k]))).collect();
        let rows = self.residuals();
        let cols = self.parameters();
        let mut r = vec![0.0; rows];
        // Derivatives with respect to the offsets (d per child) and to the fractions f_c
        // (chained to the logits at the end).
        let mut jac_o = vec![0.0; if jacobian.is_some() { rows * n * D } else { 0 }];
        let mut jac_f = vec![0.0; if jacobian.is_some() { rows * n } else { 0 }];
        let want = jacobian.is_some();
        // d/dh_c of a pair support (h_c + h_j)/2 is 1/2; dh_c/df_c = h_c / (d f_c).
        let dh_df = |c: usize| hc[c] / (d * f[c]);

        // Children: e_c = sum_j m W(x_c - x_j, (h_c + 1)/2) + sum_a m f_a W(x_c - x_a, (h_c + h_a)/2) - 1.
        for c in 0..n {
            let mut rho = 0.0;
            let mut grad_c = SVec::<f64, D>::zero();
            let mut dfc = 0.0;
            for &y in &sites {
                let dx = pos[c] - y;
                let hij = 0.5 * (hc[c] + 1.0);
                rho += m * w_of(kind, dx, hij);
                if want {
                    grad_c += grad_w_of(kind, dx, hij) * m;
                    dfc += m * dw_dh_of(kind, dx, hij) * 0.5 * dh_df(c);
                }
            }
            for a in 0..n {
                let dx = pos[c] - pos[a];
                let hij = 0.5 * (hc[c] + hc[a]);
                let wca = w_of(kind, dx, hij);
                rho += m * f[a] * wca;
                if want {
                    let dwdh = dw_dh_of(kind, dx, hij);
                    if a == c {
                        // Self term m f_c W(0, h_c): both halves of the support are h_c's.
                        dfc += m * (wca + f[c] * dwdh * dh_df(c));
                    } else {
                        let g = grad_w_of(kind, dx, hij) * (m * f[a]);
                        grad_c += g;
                        for k in 0..D {
                            jac_o[c * n * D + a * D + k] -= g[k];
                        }
                        dfc += m * f[a] * dwdh * 0.5 * dh_df(c);
                        jac_f[c * n + a] += m * (wca + f[a] * dwdh * 0.5 * dh_df(a));
                    }
                }
            }
            r[c] = rho - 1.0;
            if want {
                for k in 0..D {
                    jac_o[c * n * D + c * D + k] += grad_c[k];
                }
                jac_f[c * n + c] += dfc;
            }
        }
        // Lattice particles: e_k = -m W(x_k, 1) + sum_c m f_c W(x_k - x_c, (1 + h_c)/2).
        for (s, &y) in sites.iter().enumerate() {
            let row = n + s;
            let mut e = -m * w_of(kind, y, 1.0);
            for c in 0..n {
                let dx = y - pos[c];
                let hij = 0.5 * (1.0 + hc[c]);
                let wkc = w_of(kind, dx, hij);
                e += m * f[c] * wkc;
                if want {
                    let g = grad_w_of(kind, dx, hij) * (m * f[c]);
                    for k in 0..D {
                        jac_o[row * n * D + c * D + k] -= g[k];
                    }
                    jac_f[row * n + c] += m * (wkc + f[c] * dw_dh_of(kind, dx, hij) * 0.5 * dh_df(c));
                }
            }
            r[row] = e;
        }
        // The barrier: BARRIER_WEIGHT (|o_c| - CHILD_LIMIT) beyond the limit.
        for c in 0..n {
            let row = n + sites.len() + c;
            let dist = pos[c].length();
            if dist > CHILD_LIMIT {
                r[row] = BARRIER_WEIGHT * (dist - CHILD_LIMIT);
                if want {
                    for k in 0..D {
                        jac_o[row * n * D + c * D + k] = BARRIER_WEIGHT * pos[c][k] / dist;
                    }
                }
            }
        }
        if let Some(jac) = jacobian.as_deref_mut() {
            jac.clear();
            jac.resize(rows * cols, 0.0);
            for row in 0..rows {
                let out = &mut jac[row * cols..(row + 1) * cols];
                out[..n * D].copy_from_slice(&jac_o[row * n * D..(row + 1) * n * D]);
                // df_c/dz_b = f_c (delta_cb - f_b).
                let df = &jac_f[row * n..(row + 1) * n];
                let weighted: f64 = df.iter().zip(&f).map(|(a, b)| a * b).sum();
                for b in 0..n {
                    out[n * D + b] = f[b] * (df[b] - weighted);
                }
            }
        }
        // The mass barrier, on the logits directly: d ln f_c / dz_b = delta_cb - f_b.
        let limit = MASS_RATIO.ln();
        for c in 0..n {
            let row = 2 * n + sites.len() + c;
            let log_ratio = (n as f64 * f[c]).ln();
            let excess = log_ratio.abs() - limit;
            if excess > 0.0 {
                let sign = log_ratio.signum();
                r[row] = MASS_WEIGHT * excess;
                if let Some(jac) = jacobian.as_deref_mut() {
                    for b in 0..n {
                        let delta = if b == c { 1.0 } else { 0.0 };
                        jac[row * cols + n * D + b] = MASS_WEIGHT * sign * (delta - f[b]);
                    }
                }
            }
        }
        r
    }
}

/// exp(z_c) / sum exp(z), shifted by max z for range, renormalised so the sum is 1 to rounding.
pub fn softmax(z: &[f64]) -> Vec<f64> {
    let top = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - top).exp()).collect();
    let sum: f64 = e.iter().sum();
    let mut f: Vec<f64> = e.iter().map(|v| v / sum).collect();
    // Put the last rounding error into the largest fraction.
    let rest: f64 = f.iter().sum::<f64>() - 1.0;
    if let Some(k) = (0..f.len()).max_by(|&a, &b| f[a].total_cmp(&f[b])) {
        f[k] -= rest;
    }
    f
}

/// The lattice the optimiser measures in.
pub fn optimiser_lattice(
    dim: u32,
    kernel: adasph_runtime::SphKernelKind,
    support_factor: f64,
) -> Result<SplitLattice, PatternError> {
    SplitLattice::new(dim, kernel, support_factor, LATTICE_REACH)
}
