//! Temporal blending (Winchenbach, Hochstetter & Kolb 2017, Sec. 5; Winchenbach & Kolb 2021,
//! Sec. 5): after a split a child's density is blended from its parent's over `blend_steps`
//! steps, rho_i = beta_i rho_blend_i + (1 - beta_i) rho_i, and
//! a viscosity scaled by the pair's mean beta damps the children's relative motion while the
//! blend lasts.

use adasph_runtime::kernel;

/// rho_i = beta_i rho_blend_i + (1 - beta_i) rho_i.
#[kernel]
pub fn apply_blend_density(blend: Field<Real>, blend_density: Field<Real>, rho: InOut<Real>) {
    let beta = blend[i];
    if beta > 0.0 {
        rho[i] = beta * blend_density[i] + (1.0 - beta) * rho[i];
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
