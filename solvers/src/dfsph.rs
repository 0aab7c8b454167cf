//! Divergence-free SPH (Bender & Koschier 2015, 2017): a divergence solver that makes the
//! velocity field divergence-free and a constant-density solver on the predicted
//! velocities, both Jacobi iterations with warm starts, stopping on a mean error tolerance.
//! Written in pressures p (= kappa rho of the papers) with per-particle mass and support:
//! a velocity update is v_i -= dt [sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij
//! + beta (p_i / rho_i^2) g_b,i], with g_b the boundary model's gradient sum.

use crate::own_pressure::own_pressure_weight;
use adasph_runtime::kernel;

/// The density pass of DFSPH: `fluid_density_gradients` (rho_i, and grad W_ij per pair for
/// the solver's loops and the Laplacian viscosity) with the DFSPH factor (Bender & Koschier
/// 2017, eq. 9, with per-particle mass and the boundary gradient g_b) in the same loop:
/// alpha_i = 1 / ((g_f + beta g_b) . (g_f + g_b) + sum_j m_i m_j |grad W_ij|^2),
/// g_f = sum_j m_j grad W_ij; 0 for a particle without neighbours. It also counts the
/// neighbours well inside the support for the divergence solve. One pass over the pairs
/// instead of two (the factor's own pass was 5 % of the benchmark's time); the sums are
/// the same, term for term.
#[kernel]
pub fn dfsph_density_factor(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    boundary_density: Field<Real>,
    boundary_gradient: Field<Vec>,
    beta: Param<Real>,
    period: Param<Vec>,
    rho: Out<Real>,
    grad_w_ij: PairOut<Vec>,
    alpha: Out<Real>,
    close_neighbors: Out<u32>,
) {
    let mut sum = boundary_density[i];
    let mut gf = vec_zero();
    let mut squares = 0.0;
    let mut count = 0u32;
    for j in neighbors() {
        let r = min_image(x[i] - x[j], period);
        let hij = 0.5 * (h[i] + h[j]);
        sum += m[j] * w(r, hij);
        let grad = grad_w(r, hij);
        grad_w_ij[j] = grad;
        let g = m[j] * grad;
        gf += g;
        squares += m[i] / m[j] * dot(g, g);
        // Only neighbours well inside the support count: a lattice with h = 2 dx has many
        // pairs at exactly h_ij, which contribute nothing and whose listing f32 rounding
        // decides, so counting them would flip the divergence solve's threshold between
        // backends.
        if dot(r, r) < 0.998 * hij * hij {
            count += 1u32;
        }
    }
    rho[i] = sum;
    let gb = boundary_gradient[i];
    let denominator = dot(gf + beta * gb, gf + gb) + squares;
    alpha[i] = select(denominator > 1e-9, 1.0 / max(denominator, 1e-9), 0.0);
    close_neighbors[i] = count;
}

/// Constant-density step: predicted density rho*_i = rho_i + dt D rho_i / Dt from the current
/// velocities (eq. 12), its compression e = max(rho* - rho0, 0) (times `own_pressure_weight`),
/// the convergence measure
/// `deviation` = e / rho0 and the pressure increment dp_i = e rho_i^2 alpha_i / dt^2 (eq. 10
/// times rho_i). The host applies dp (`accumulate_pressure`, `pressure_velocity_update`)
/// only while the solve goes on, so the pressures always equal the applied corrections.
#[kernel]
pub fn dfsph_density_pressure(
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    alpha: Field<Real>,
    boundary_gradient: Field<Vec>,
    grad_w_ij: Pair<Vec>,
    rho0: Param<Real>,
    dt: Param<Real>,
    support_mass_density: Param<Real>,
    deviation: Out<Real>,
    dp: Out<Real>,
    dp_rho2: Out<Real>,
) {
    let mut rate = dot(v[i], boundary_gradient[i]);
    for j in neighbors() {
        rate += m[j] * dot(v[i] - v[j], grad_w_ij[j]);
    }
    let e = max(rho[i] + dt * rate - rho0, 0.0) * own_pressure_weight(m[i], h[i], support_mass_density);
    deviation[i] = e / rho0;
    dp[i] = e * rho[i] * rho[i] * alpha[i] / (dt * dt);
    dp_rho2[i] = dp[i] / (rho[i] * rho[i]);
}

/// Divergence step: the density change rate D rho_i / Dt (only compression, eq. 8),
/// dp_i = max(D rho / Dt, 0) rho_i^2 alpha_i / dt, applied like the density step's, and
/// `deviation` = dt max(D rho / Dt, 0) / rho0. A particle with fewer than `min_neighbors`
/// fluid neighbours closer than 0.999 h_ij (itself excluded; `close_neighbors` of the factor)
/// is left alone, as in SPlisHSPlasH: its rate measures the missing neighbourhood, not a
/// compression, and correcting it launches spray particles.
#[kernel]
pub fn dfsph_divergence_pressure(
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    alpha: Field<Real>,
    boundary_gradient: Field<Vec>,
    close_neighbors: Field<u32>,
    grad_w_ij: Pair<Vec>,
    rho0: Param<Real>,
    dt: Param<Real>,
    min_neighbors: Param<u32>,
    support_mass_density: Param<Real>,
    deviation: Out<Real>,
    dp: Out<Real>,
    dp_rho2: Out<Real>,
) {
    let mut rate = dot(v[i], boundary_gradient[i]);
    for j in neighbors() {
        rate += m[j] * dot(v[i] - v[j], grad_w_ij[j]);
    }
    let e = select(close_neighbors[i] > min_neighbors, max(rate, 0.0), 0.0)
        * own_pressure_weight(m[i], h[i], support_mass_density);
    deviation[i] = dt * e / rho0;
    dp[i] = e * rho[i] * rho[i] * alpha[i] / dt;
    dp_rho2[i] = dp[i] / (rho[i] * rho[i]);
}

/// An applied increment joins the step's pressure `p` (warm start included, for output) and
/// `p_step` (this step's increments only: the next step's warm start, as in SPlisHSPlasH).
#[kernel]
pub fn accumulate_pressure(dp: Field<Real>, p: InOut<Real>, p_step: InOut<Real>) {
    p[i] += dp[i];
    p_step[i] += dp[i];
}

/// The divergence solve's counterpart of `accumulate_pressure` (its own fields pv, pv_step).
#[kernel]
pub fn accumulate_divergence_pressure(dp: Field<Real>, pv: InOut<Real>, pv_step: InOut<Real>) {
    pv[i] += dp[i];
    pv_step[i] += dp[i];
}

/// The velocity update of a pressure increment dp (both solvers and the warm starts), from
/// `dp_rho2` = dp / rho^2, which the kernels that write dp store with it (one division per
/// particle instead of one per pair).
#[kernel]
pub fn pressure_velocity_update(
    m: Field<Real>,
    dp_rho2: Field<Real>,
    boundary_gradient: Field<Vec>,
    grad_w_ij: Pair<Vec>,
    beta: Param<Real>,
    dt: Param<Real>,
    v: InOut<Vec>,
) {
    let own = dp_rho2[i];
    let mut acc = beta * own * boundary_gradient[i];
    for j in neighbors() {
        acc += m[j] * (own + dp_rho2[j]) * grad_w_ij[j];
    }
    v[i] -= dt * acc;
}

/// A warm start re-applies the last step's increments (Bender & Koschier 2017, sec. 4.4):
/// dp = scale p_step, the step's pressure starts from it, and p_step restarts from zero. It
/// applies everywhere: restricted to the particles the current velocities compress (as
/// SPlisHSPlasH does), the 3-D hydrostatic column settled worse (probe L2 2.6 % instead of
/// 1.4 %), although a block thrown at a wall then gained less energy (docs/solvers.md).
#[kernel]
pub fn warm_start_pressure(
    rho: Field<Real>,
    scale: Param<Real>,
    p_step: InOut<Real>,
    dp: Out<Real>,
    dp_rho2: Out<Real>,
    p: Out<Real>,
) {
    dp[i] = scale * p_step[i];
    dp_rho2[i] = dp[i] / (rho[i] * rho[i]);
    p[i] = dp[i];
    p_step[i] = 0.0;
}

/// Sum of the per-particle deviations (the mean error is this over the count).
#[kernel(reduce = sum)]
pub fn deviation_sum(deviation: Field<Real>) -> Real {
    deviation[i]
}
