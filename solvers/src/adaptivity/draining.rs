//! A particle draining into its neighbours (merge.rs) moves with them. Its own pressure is
//! switched off as its mass falls (crate::own_pressure), and the pressures of its
//! neighbours alone do not move it with the fluid: their sum, sum_j m_j p_j / rho_j^2 grad W_ij,
//! is not balanced by its own term, and in the irregular gap it drains in it reaches metres
//! per second (the adaptive box at rest of docs/adaptivity.md). After the pressure solve its
//! velocity is therefore blended toward the mean of its neighbours', as far as it is light,
//! and the momentum this takes or gives comes from those neighbours.

use crate::own_pressure::own_pressure_weight;
use adasph_runtime::kernel;

/// The velocity change dv_i = (1 - omega_i) (vbar_i - v_i) toward vbar_i = sum_j m_j W_ij v_j
/// / S_i, S_i = sum_j m_j W_ij (j != i), omega_i = `own_pressure_weight`: zero for every
/// particle of normal mass.
#[kernel]
pub fn drain_velocity_change(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    support_mass_density: Param<Real>,
    period: Param<Vec>,
    drain_dv: Out<Vec>,
    drain_norm: Out<Real>,
) {
    let mut s = 0.0;
    let mut momentum = vec_zero();
    for j in neighbors() {
        if j != i {
            let mw = m[j] * w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
            s += mw;
            momentum += mw * v[j];
        }
    }
    let lightness = 1.0 - own_pressure_weight(m[i], h[i], support_mass_density);
    let mut dv = vec_zero();
    if lightness > 0.0 && s > 0.0 {
        dv = lightness * (momentum / s - v[i]);
    }
    drain_dv[i] = dv;
    drain_norm[i] = s;
}

/// v_i += dv_i - sum_j m_j dv_j W_ij / S_j: the momentum m_j dv_j of every light neighbour j
/// is taken from its neighbours in proportion to m_i W_ij, so the total is conserved.
#[kernel]
pub fn drain_momentum(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    drain_dv: Field<Vec>,
    drain_norm: Field<Real>,
    period: Param<Vec>,
    v: InOut<Vec>,
) {
    let mut back = vec_zero();
    for j in neighbors() {
        if j != i && drain_norm[j] > 0.0 {
            let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
            back += (m[j] * wij / drain_norm[j]) * drain_dv[j];
        }
    }
    v[i] += drain_dv[i] - back;
}

/// The number of particles light enough to be carried (`own_pressure_weight` below 1): with
/// none, both kernels above change nothing and are skipped.
#[kernel(reduce = sum)]
pub fn light_count(m: Field<Real>, h: Field<Real>, support_mass_density: Param<Real>) -> u32 {
    select(own_pressure_weight(m[i], h[i], support_mass_density) < 1.0, 1u32, 0u32)
}
