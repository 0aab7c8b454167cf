//! Temporal blending (Winchenbach, Hochstetter & Kolb 2017, Sec. 5; Winchenbach & Kolb 2021,
//! Sec. 5): a split changes the children's summed density by a jump that no motion caused.
//! The jump, rho_parent - rho_i at the children's first density summation, is added back and
//! fades out over `blend_steps` steps, rho_i = rho_i + beta_i (rho_parent - rho_i^first), and
//! a viscosity scaled by the pair's mean beta damps the children's relative motion while the
//! blend lasts.
//!
//! Blending the jump, not the density itself, keeps a child's density answering its motion:
//! with rho_i = beta_i rho_parent + (1 - beta_i) rho_i the pressure solvers saw a compression
//! that moving the child could reduce only by the factor 1 - beta_i, and pushed the children
//! of a compressed parent apart with pressures of 1e6 Pa (the Martin & Moyce column with
//! alpha = 16 diverged three steps after a split of parents at 1.05 rho_0).

use adasph_runtime::kernel;

/// At beta_i = 1, the children's first summation (split.rs `place_children` sets it after the
/// pass's decay), blend_density_i holds the parent's density and becomes the jump
/// rho_parent - rho_i; then rho_i += beta_i jump_i.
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

/// A particle kept next to one that splits this pass starts blending from its own density:
/// the children change its summed density as much as their own (with the patterns of
/// split_patterns/, up to 6 % beside a parent of 15 m_f), and DFSPH corrected that jump within
/// one step, kicking the column's particles by 0.7 m/s (the Martin & Moyce column with
/// alpha = 16). Its jump then fades like the children's.
#[kernel]
pub fn blend_split_neighbours(
    successors: Field<u32>,
    rho: Field<Real>,
    blend: InOut<Real>,
    blend_density: InOut<Real>,
) {
    let mut beside_split = false;
    for j in neighbors() {
        if successors[j] >= 2u32 {
            beside_split = true;
        }
    }
    if beside_split && successors[i] == 1u32 {
        blend[i] = 1.0;
        blend_density[i] = rho[i];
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
