//! Temporal blending (Winchenbach, Hochstetter & Kolb 2017, Sec. 5; Winchenbach & Kolb 2021,
//! Sec. 5): a split changes the summed density of its children and of their neighbours by a
//! jump that no motion caused. The jump, rho_pre - rho_i at the first density summation after
//! the split (rho_pre summed just before it, at the same positions), is added back and fades
//! out over `blend_steps` steps, rho_i = rho_i + beta_i (rho_pre - rho_i^first), and
//! a viscosity scaled by the pair's mean beta damps the children's relative motion while the
//! blend lasts.
//!
//! Blending the jump, not the density itself, keeps a child's density answering its motion:
//! with rho_i = beta_i rho_parent + (1 - beta_i) rho_i the pressure solvers saw a compression
//! that moving the child could reduce only by the factor 1 - beta_i, and pushed the children
//! of a compressed parent apart with pressures of 1e6 Pa (the Martin & Moyce column with
//! alpha = 16 diverged three steps after a split of parents at 1.05 rho_0).

use adasph_runtime::kernel;

/// At beta_i = 1, the first summation after the split (`start_split_blend` and split.rs
/// `place_children` set it after the pass's decay), blend_density_i holds rho_pre and becomes
/// the jump rho_pre - rho_i; then rho_i += beta_i jump_i.
#[kernel]
pub fn apply_blend_density(blend: Field<Real>, blend_density: InOut<Real>, rho: InOut<Real>) {
    let beta = blend[i];
    if beta >= 1.0 {
        blend_density[i] = blend_density[i] - rho[i];
    }
    if beta > 0.0 {
        rho[i] = rho[i] + beta * blend_density[i];
    }
}

/// The start of a split's blend, before the gather: a splitting particle and every kept
/// particle within its support sum their density now, rho_pre_i = rho_b,i + sum_j m_j
/// W(x_i - x_j, h_ij) (the positions of the next summation, the step's lists, the wall term
/// of the current positions), into blend_density; the children inherit their parent's with
/// the gather. The next summation's difference to it is then the split's jump alone.
///
/// A neighbour's density moves with the split as much as a child's (with the patterns of
/// split_patterns/, up to 6 % beside a parent of 15 m_f); unblended, DFSPH corrected that
/// within one step and kicked the column's particles by 0.7 m/s (the Martin & Moyce column with
/// alpha = 16). A neighbour already blending keeps the part of its jump still hidden,
/// beta_i jump_i, and its blend restarts. Measured against the density of the step instead of
/// rho_pre, a particle beside a split every step had its compression hidden every step, and
/// the pressure solve pushed it again and again: the kinetic energy of the column at
/// a/dx = 40 grew by 30 % per step from t = 0.065 s.
#[kernel]
pub fn start_split_blend(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    boundary_density: Field<Real>,
    successors: Field<u32>,
    period: Param<Vec>,
    blend: InOut<Real>,
    blend_density: InOut<Real>,
) {
    let mut beside_split = false;
    let mut sum = boundary_density[i];
    for j in neighbors() {
        sum += m[j] * w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
        if successors[j] >= 2u32 {
            beside_split = true;
        }
    }
    if successors[i] >= 2u32 {
        blend_density[i] = sum;
    } else if beside_split && successors[i] == 1u32 {
        blend_density[i] = sum + select(blend[i] > 0.0, blend[i] * blend_density[i], 0.0);
        blend[i] = 1.0;
    }
}

/// a_i += (c / dt) sum_j (beta_i + beta_j) / 2 * 2 m_j / (rho_i + rho_j) (v_j - v_i) W_ij: XSPH
/// acting on blending pairs only, symmetric in i and j so that momentum is conserved.
#[kernel]
pub fn blend_viscosity(
    x: Field<Vec>,
    v: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    blend: Field<Real>,
    coefficient: Param<Real>,
    dt: Param<Real>,
    period: Param<Vec>,
    a: InOut<Vec>,
) {
    let mut sum = vec_zero();
    for j in neighbors() {
        let beta = 0.5 * (blend[i] + blend[j]);
        if beta > 0.0 {
            let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
            sum += (beta * 2.0 * m[j] / (rho[i] + rho[j]) * wij) * (v[j] - v[i]);
        }
    }
    a[i] += (coefficient / dt) * sum;
}

/// beta_i = beta_i - rate, 0 once below rate / 1000: one step of the blend (ten steps of 0.1
/// leave 1e-16 in f64, which would keep the particle blending one pass longer).
#[kernel]
pub fn blend_decay(rate: Param<Real>, blend: InOut<Real>) {
    let next = blend[i] - rate;
    blend[i] = select(next > 1e-3 * rate, next, 0.0);
}

/// The number of particles blending.
#[kernel(reduce = sum)]
pub fn blending_count(blend: Field<Real>) -> u32 {
    select(blend[i] > 0.0, 1u32, 0u32)
}
