//! Implicit incompressible SPH (Ihmsen, Cornelis, Solenthaler, Horvath & Teschner 2014,
//! "Implicit Incompressible SPH", IEEE TVCG 20(3)): the pressure that makes the predicted
//! density rho0 solves the discretised continuity equation, by relaxed Jacobi iterations.
//! Written with per-particle mass and the symmetric support h_ij; boundaries enter only
//! through rho_b,i (inside rho) and g_b,i, with the wall pressure term beta p_i / rho_i^2 g_b,i.
//! The pressure displacement of a particle is dt^2 a_p,i = d_ii p_i + sum_j d_ij p_j with
//! d_ii = -dt^2 (sum_j m_j grad W_ij + beta g_b,i) / rho_i^2 and d_ij = -dt^2 m_j / rho_j^2 grad W_ij.

use crate::own_pressure::own_pressure_weight;
use adasph_runtime::kernel;

/// Procedure "predict advection" of the paper, on v = v_adv (already advanced by the
/// non-pressure accelerations): d_ii, the diagonal a_ii = sum_j m_j (d_ii - d_ji) . grad W_ij
/// + d_ii . g_b (d_ji = dt^2 m_i / rho_i^2 grad W_ij; the static wall moves by nothing, so it
/// adds only d_ii . g_b), the advected density rho_adv = rho + dt [sum_j m_j v_ij . grad W_ij
/// + v_i . g_b] and the warm start p^0 = warm_start p(t - dt) (the paper's 1/2).
#[kernel]
pub fn iisph_predict_advection(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    boundary_gradient: Field<Vec>,
    beta: Param<Real>,
    dt: Param<Real>,
    warm_start: Param<Real>,
    period: Param<Vec>,
    d_ii: Out<Vec>,
    a_ii: Out<Real>,
    rho_adv: Out<Real>,
    p: InOut<Real>,
) {
    let gb = boundary_gradient[i];
    let mut gf = vec_zero();
    let mut squares = 0.0;
    let mut rate = dot(v[i], gb);
    for j in neighbors() {
        let gw = grad_w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
        gf += m[j] * gw;
        squares += m[j] * dot(gw, gw);
        rate += m[j] * dot(v[i] - v[j], gw);
    }
    let scale = dt * dt / (rho[i] * rho[i]);
    d_ii[i] = -scale * (gf + beta * gb);
    // sum_j m_j d_ji . grad W_ij = dt^2 m_i / rho_i^2 sum_j m_j |grad W_ij|^2.
    a_ii[i] = dot(d_ii[i], gf + gb) - scale * m[i] * squares;
    rho_adv[i] = rho[i] + dt * rate;
    p[i] = warm_start * p[i];
}

/// First half of a Jacobi iteration: dij_pj_i = sum_j d_ij p_j^l = -dt^2 sum_j m_j p_j^l /
/// rho_j^2 grad W_ij, and p_l = p^l, the iterate the second half reads at the neighbours
/// while it writes p^(l+1) into `p`.
#[kernel]
pub fn iisph_dij_pj(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    p: Field<Real>,
    dt: Param<Real>,
    period: Param<Vec>,
    dij_pj: Out<Vec>,
    p_l: Out<Real>,
) {
    let mut sum = vec_zero();
    for j in neighbors() {
        sum += m[j] * p[j] / (rho[j] * rho[j]) * grad_w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
    }
    dij_pj[i] = -dt * dt * sum;
    p_l[i] = p[i];
}

/// Second half: the relaxed Jacobi update of the paper,
/// p_i^(l+1) = max((1 - omega) p_i^l + omega / a_ii (rho0 - rho_adv_i - r_i), 0) with the
/// off-diagonal part r_i = sum_j m_j (sum_j d_ij p_j - d_jj p_j - sum_(k != i) d_jk p_k) . grad W_ij
/// + sum_j d_ij p_j . g_b (p = p^l), and 0 where a_ii = 0 (no neighbour, no wall); times
/// `own_pressure_weight`.
/// `deviation`: SPlisHSPlasH's error estimate, rho_i / rho0 - 1 of the density the new
/// pressure predicts, rho_i = rho_adv_i + a_ii p_i^(l+1) + r_i, for particles with p > 0
/// (0 elsewhere).
#[kernel]
pub fn iisph_pressure_iteration(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    d_ii: Field<Vec>,
    dij_pj: Field<Vec>,
    p_l: Field<Real>,
    a_ii: Field<Real>,
    rho_adv: Field<Real>,
    boundary_gradient: Field<Vec>,
    rho0: Param<Real>,
    dt: Param<Real>,
    omega: Param<Real>,
    support_mass_density: Param<Real>,
    period: Param<Vec>,
    p: Out<Real>,
    deviation: Out<Real>,
) {
    // d_ji p_i = dji_pi grad W_ij.
    let dji_pi = dt * dt * m[i] / (rho[i] * rho[i]) * p_l[i];
    let mut r = dot(dij_pj[i], boundary_gradient[i]);
    for j in neighbors() {
        let gw = grad_w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
        let others = dij_pj[j] - dji_pi * gw;
        r += m[j] * dot(dij_pj[i] - p_l[j] * d_ii[j] - others, gw);
    }
    let mut pressure = 0.0;
    if abs(a_ii[i]) > 0.0 {
        pressure = max((1.0 - omega) * p_l[i] + omega / a_ii[i] * (rho0 - rho_adv[i] - r), 0.0)
            * own_pressure_weight(m[i], h[i], support_mass_density);
    }
    p[i] = pressure;
    deviation[i] = select(pressure > 0.0, (rho_adv[i] + a_ii[i] * pressure + r) / rho0 - 1.0, 0.0);
}

/// Procedure "integration": v_i = v_adv,i + dt a_p,i with the pressure acceleration
/// a_p,i = -sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij - beta p_i / rho_i^2 g_b,i.
#[kernel]
pub fn iisph_pressure_velocity(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    p: Field<Real>,
    boundary_gradient: Field<Vec>,
    beta: Param<Real>,
    dt: Param<Real>,
    period: Param<Vec>,
    v: InOut<Vec>,
) {
    let own = p[i] / (rho[i] * rho[i]);
    let mut acc = beta * own * boundary_gradient[i];
    for j in neighbors() {
        acc += m[j] * (own + p[j] / (rho[j] * rho[j])) * grad_w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
    }
    v[i] -= dt * acc;
}
