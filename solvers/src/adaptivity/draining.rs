//! A particle draining into its neighbours (merge.rs) moves with them. Its own pressure is
//! switched off as its mass falls (crate::own_pressure), and the pressures of its
//! neighbours alone do not move it with the fluid: their sum, sum_j m_j p_j / rho_j^2 grad W_ij,
//! is not balanced by its own term, and in the irregular gap it drains in it reaches metres
//! per second (the adaptive box at rest of docs/adaptivity.md). After the pressure solve the
//! relative velocity of every pair with a light member is therefore relaxed, as far as the
//! lighter of the two is light, by a momentum-conserving pair exchange.
//!
//! Pairwise, so that light particles beside light ones stay stable: the earlier form moved
//! each light particle to its neighbours' mean velocity and took the momentum back from those
//! neighbours, so two light neighbours each jumped to the other's velocity and were kicked
//! back by the other's jump, their relative velocity growing by -(1 + m_i/m_j) - (1 + m_j/m_i)
//! per step. In the dam break onto a sphere at alpha = 1000 two drained particles (0.06 and
//! 0.17 finest masses) swapped directions every step, doubling their speed from 11 to 244 m/s
//! in five steps, and stopped the run at t = 0.567 s.

use crate::own_pressure::own_pressure_weight;
use adasph_runtime::kernel;

/// S_i = sum_{j != i} W_ij, the weight of i's neighbourhood, which bounds the exchange.
#[kernel]
pub fn drain_weight_sum(x: Field<Vec>, h: Field<Real>, period: Param<Vec>, drain_norm: Out<Real>) {
    let mut s = 0.0;
    for j in neighbors() {
        if j != i {
            s += w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
        }
    }
    drain_norm[i] = s;
}

/// dv_i = sum_{j != i} c_ij m_j / (m_i + m_j) (v_j - v_i), c_ij = L_ij W_ij / max(S_i, S_j),
/// L_ij = max(1 - omega_i, 1 - omega_j), omega = `own_pressure_weight` (1 for every particle
/// of normal mass, so a pair of them exchanges nothing). c_ij is symmetric, so the momentum
/// m_i dv_i one pair gives i is the one it takes from j. Every sum_j c_ij is at most 1: in
/// the mass-weighted norm the exchange damps every relative velocity and never reverses one
/// (a lone pair: u' = (1 - c_ij) u). A light particle among heavy ones takes the W-weighted
/// mean velocity of its neighbours (m_j / (m_i + m_j) near 1), and each of them gives up
/// m_i / (m_i + m_j) of its share.
#[kernel]
pub fn drain_velocity_change(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    drain_norm: Field<Real>,
    support_mass_density: Param<Real>,
    period: Param<Vec>,
    drain_dv: Out<Vec>,
) {
    let lightness_i = 1.0 - own_pressure_weight(m[i], h[i], support_mass_density);
    let mut dv = vec_zero();
    for j in neighbors() {
        if j != i {
            let lightness = max(lightness_i, 1.0 - own_pressure_weight(m[j], h[j], support_mass_density));
            if lightness > 0.0 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                let c = lightness * wij / max(max(drain_norm[i], drain_norm[j]), 1e-30);
                dv += (c * m[j] / max(m[i] + m[j], 1e-30)) * (v[j] - v[i]);
            }
        }
    }
    drain_dv[i] = dv;
}

/// v_i += dv_i.
#[kernel]
pub fn drain_apply(drain_dv: Field<Vec>, v: InOut<Vec>) {
    v[i] += drain_dv[i];
}

/// The number of particles light enough to be carried (`own_pressure_weight` below 1): with
/// none, the kernels above change nothing and are skipped.
#[kernel(reduce = sum)]
pub fn light_count(m: Field<Real>, h: Field<Real>, support_mass_density: Param<Real>) -> u32 {
    select(own_pressure_weight(m[i], h[i], support_mass_density) < 1.0, 1u32, 0u32)
}
