//! Kernels every fluid scheme shares: the summed density with its boundary part, forces
//! other than pressure, time integration and the per-step statistics.

use adasph_runtime::kernel;

/// rho_i = sum_j m_j W_ij + rho_b,i: the fluid sum with the boundary model's contribution
/// `boundary_density` (Akinci et al. 2012 eq. 4; Winchenbach et al. 2020 for SDF walls).
#[kernel]
pub fn fluid_density(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    boundary_density: Field<Real>,
    period: Param<Vec>,
    rho: Out<Real>,
) {
    let mut sum = boundary_density[i];
    for j in neighbors() {
        sum += m[j] * w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
    }
    rho[i] = sum;
}

/// `fluid_density` that also keeps grad W_ij per pair of the list. Positions and supports
/// stay put from the neighbour search to the position update, so the step's later pair
/// loops (the DFSPH factor and solves, the Laplacian viscosity) read the gradients instead
/// of evaluating the kernel again (SPlisHSPlasH keeps V_j grad W_ij per pair the same way).
#[kernel]
pub fn fluid_density_gradients(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    boundary_density: Field<Real>,
    period: Param<Vec>,
    rho: Out<Real>,
    grad_w_ij: PairOut<Vec>,
) {
    let mut sum = boundary_density[i];
    for j in neighbors() {
        let r = min_image(x[i] - x[j], period);
        let hij = 0.5 * (h[i] + h[j]);
        sum += m[j] * w(r, hij);
        grad_w_ij[j] = grad_w(r, hij);
    }
    rho[i] = sum;
}

/// a_i = g: the start of the non-pressure accelerations.
#[kernel]
pub fn gravity(g: Param<Vec>, a: Out<Vec>) {
    a[i] = g;
}

/// XSPH viscosity as an acceleration (Schechter & Bridson 2012; SPlisHSPlasH's form):
/// a_i += (c / dt) sum_j (m_j / rho_j) (v_j - v_i) W_ij.
#[kernel]
pub fn xsph_viscosity(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    coefficient: Param<Real>,
    dt: Param<Real>,
    period: Param<Vec>,
    a: InOut<Vec>,
) {
    let mut sum = vec_zero();
    for j in neighbors() {
        sum += (m[j] / rho[j]) * w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j])) * (v[j] - v[i]);
    }
    a[i] += (coefficient / dt) * sum;
}

/// Monaghan's artificial viscosity (Monaghan 1992, eq. 4.2 with beta = 0):
/// a_i -= sum_j m_j Pi_ij grad W_ij, Pi_ij = -alpha c h_ij mu_ij / rho_ij for approaching pairs,
/// mu_ij = v_ij . x_ij / (|x_ij|^2 + 0.01 h_ij^2).
#[kernel]
pub fn artificial_viscosity(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    alpha: Param<Real>,
    speed_of_sound: Param<Real>,
    period: Param<Vec>,
    a: InOut<Vec>,
) {
    let mut acc = vec_zero();
    for j in neighbors() {
        let xij = min_image(x[i] - x[j], period);
        let vij = v[i] - v[j];
        let approach = dot(vij, xij);
        if approach < 0.0 {
            let hij = 0.5 * (h[i] + h[j]);
            let mu = hij * approach / (dot(xij, xij) + 0.01 * hij * hij);
            let pi_ij = -alpha * speed_of_sound * mu / (0.5 * (rho[i] + rho[j]));
            acc -= m[j] * pi_ij * grad_w(xij, hij);
        }
    }
    a[i] += acc;
}

/// Laplacian viscosity of Morris et al. 1997 (eq. 8), nu the kinematic viscosity:
/// a_i += sum_j m_j (mu_i + mu_j) / (rho_i rho_j) (x_ij . grad W_ij) / (|x_ij|^2 + eta^2) v_ij,
/// with mu = rho nu (so (mu_i + mu_j) / (rho_i rho_j) = nu (1/rho_j + 1/rho_i)) and Morris's
/// eta^2 = 0.01 l^2 of his smoothing length l = h_ij / 2 (our h is the support radius): with
/// 0.01 h_ij^2 the operator gives 0.98 of the Laplacian on a lattice (cubic spline, h = 2 dx).
#[kernel]
pub fn laplacian_viscosity(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    grad_w_ij: Pair<Vec>,
    nu: Param<Real>,
    period: Param<Vec>,
    a: InOut<Vec>,
) {
    let mut acc = vec_zero();
    for j in neighbors() {
        let xij = min_image(x[i] - x[j], period);
        let hij = 0.5 * (h[i] + h[j]);
        let grad = grad_w_ij[j];
        let factor = nu * (1.0 / rho[i] + 1.0 / rho[j]) * dot(xij, grad) / (dot(xij, xij) + 0.0025 * hij * hij);
        acc += m[j] * factor * (v[i] - v[j]);
    }
    a[i] += acc;
}

/// v_i += dt a_i.
#[kernel]
pub fn advance_velocity(a: Field<Vec>, dt: Param<Real>, v: InOut<Vec>) {
    v[i] += dt * a[i];
}

/// x_i += dt v_i.
#[kernel]
pub fn advance_position(v: Field<Vec>, dt: Param<Real>, x: InOut<Vec>) {
    x[i] += dt * v[i];
}

/// Periodic axes: x_i moved by whole periods into [lo, hi) (`domain_center` = (lo + hi) / 2).
/// Written as x + (image - offset) so that a non-periodic axis, whose image is the offset
/// itself, keeps x bit for bit.
#[kernel]
pub fn wrap_positions(domain_center: Param<Vec>, period: Param<Vec>, x: InOut<Vec>) {
    let offset = x[i] - domain_center;
    x[i] += min_image(offset, period) - offset;
}

/// The largest speed (for the CFL condition and the blow-up check).
#[kernel(reduce = max)]
pub fn max_speed(v: Field<Vec>) -> Real {
    length(v[i])
}

/// The smallest support radius (sets the CFL length).
#[kernel(reduce = min)]
pub fn min_support(h: Field<Real>) -> Real {
    h[i]
}

/// Sum of 1/2 m v^2.
#[kernel(reduce = sum)]
pub fn kinetic_energy(m: Field<Real>, v: Field<Vec>) -> Real {
    0.5 * m[i] * dot(v[i], v[i])
}

/// Sum over particles of max(rho_i / rho_0 - 1, 0).
#[kernel(reduce = sum)]
pub fn compression_sum(rho: Field<Real>, rho0: Param<Real>) -> Real {
    max(rho[i] / rho0 - 1.0, 0.0)
}

/// The largest max(rho_i / rho_0 - 1, 0).
#[kernel(reduce = max)]
pub fn compression_max(rho: Field<Real>, rho0: Param<Real>) -> Real {
    max(rho[i] / rho0 - 1.0, 0.0)
}

/// Particles outside the domain or with a non-finite position.
#[kernel(reduce = sum)]
pub fn escaped_count(x: Field<Vec>, domain_min: Param<Vec>, domain_max: Param<Vec>) -> u32 {
    let mut outside = 0u32;
    for k in 0..DIM {
        let c = component(x[i], k);
        // NaN fails both comparisons below.
        if !(c >= component(domain_min, k) && c <= component(domain_max, k)) {
            outside = 1;
        }
    }
    outside
}
