//! Weakly compressible SPH (Becker & Teschner 2007): the Tait equation of state and the
//! symmetric pressure acceleration.

use adasph_runtime::kernel;

/// p_i = B ((rho_i / rho0)^gamma - 1), clamped at zero (Becker & Teschner 2007, eq. 6).
#[kernel]
pub fn tait_pressure(rho: Field<Real>, rho0: Param<Real>, stiffness: Param<Real>, gamma: Param<Real>, p: Out<Real>) {
    p[i] = max(stiffness * (powf(rho[i] / rho0, gamma) - 1.0), 0.0);
}

/// a_i -= sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad W_ij + beta (p_i / rho_i^2) g_b,i
/// (Becker & Teschner 2007, eq. 5; the wall term mirrors p_i onto the boundary).
#[kernel]
pub fn pressure_acceleration(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    p: Field<Real>,
    boundary_gradient: Field<Vec>,
    beta: Param<Real>,
    period: Param<Vec>,
    a: InOut<Vec>,
) {
    let own = p[i] / (rho[i] * rho[i]);
    let mut acc = beta * own * boundary_gradient[i];
    for j in neighbors() {
        acc += m[j] * (own + p[j] / (rho[j] * rho[j])) * grad_w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
    }
    a[i] -= acc;
}
