//! The online correction of a split's pattern (Winchenbach & Kolb 2021, Sec. 4.3): the
//! patterns of split_patterns/ are optimised a priori for a parent inside a uniform
//! neighbourhood of its own size. Beside smaller neighbours, a wall or the free surface the
//! children's summed densities differ from the parent's. After the split, the children move
//! to lower E = sum_k (rho_k - rho_pre,k)^2 over the split's fresh blending particles (the
//! children and their neighbours, `start_split_blend`), with rho_pre,k the density summed
//! just before the split: a few damped Gauss-Newton steps, each on a fresh density summation
//! with the actual neighbourhood and wall terms. What the correction removes is a jump that
//! the blend no longer has to hide.

use adasph_runtime::{func, kernel};

/// The largest move of one correction step, in supports of the child: the children of a pass
/// sit 0.2 to 0.5 of their parent's support apart, and the step linearises rho around them.
pub const MAX_SHIFT: f64 = 0.05;

/// Gauss-Newton damping of the Jacobi steps: siblings move at once, and each step is computed
/// as if the others stood still.
pub const DAMPING: f64 = 0.5;

/// Before `start_split_blend` overwrites it: the part of a blending particle's earlier jump
/// still hidden, beta_i jump_i, which that kernel adds to the reference of a neighbour of a
/// split. The correction's target is the reference without it.
#[kernel]
pub fn record_hidden_jump(blend: Field<Real>, blend_density: Field<Real>, hidden_jump: Out<Real>) {
    hidden_jump[i] = select(blend[i] > 0.0, blend[i] * blend_density[i], 0.0);
}

/// e_k = rho_k - rho_pre,k for a particle whose blend this pass started (beta = 1, before the
/// first summation turns its reference into a jump), else 0. A child's reference is its
/// parent's density; a neighbour's drops the hidden part of an earlier jump.
#[func]
pub fn split_density_error(rho: Real, blend: Real, blend_density: Real, hidden_jump: Real, successors: u32) -> Real {
    let hidden = select(successors >= 2u32, 0.0, hidden_jump);
    select(blend >= 1.0, rho - (blend_density - hidden), 0.0)
}

/// One step for every fresh child c (its parent's `successors` >= 2, beta = 1): with
/// d_c = d rho_c / d x_c = grad rho_b,c + sum_j m_j grad W_cj and d rho_j / d x_c = m_c grad
/// W_cj, the gradient of E / 2 is g_c = e_c d_c + m_c sum_j e_j grad W_cj, and its
/// Gauss-Newton curvature, by the trace, |d_c|^2 + m_c^2 sum_j |grad W_cj|^2. The shift is
/// -`damping` g_c / curvature, at most `max_shift` h_c long.
#[kernel]
pub fn pattern_correction_step(
    x: Field<Vec>,
    m: Field<Real>,
    h: Field<Real>,
    rho: Field<Real>,
    blend: Field<Real>,
    blend_density: Field<Real>,
    hidden_jump: Field<Real>,
    successors: Field<u32>,
    boundary_gradient: Field<Vec>,
    damping: Param<Real>,
    max_shift: Param<Real>,
    period: Param<Vec>,
    pattern_shift: Out<Vec>,
) {
    let mut shift = vec_zero();
    if successors[i] >= 2u32 && blend[i] >= 1.0 {
        let e_i = split_density_error(rho[i], blend[i], blend_density[i], hidden_jump[i], successors[i]);
        let mut own = boundary_gradient[i];
        let mut push = vec_zero();
        let mut spread = 0.0;
        for j in neighbors() {
            if j != i {
                let g = grad_w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                own += m[j] * g;
                let e_j = split_density_error(rho[j], blend[j], blend_density[j], hidden_jump[j], successors[j]);
                push += e_j * g;
                spread += dot(g, g);
            }
        }
        let gradient = e_i * own + m[i] * push;
        let curvature = dot(own, own) + m[i] * m[i] * spread;
        let slope = length(gradient);
        let longest = max_shift * h[i];
        // Clamped before dividing: a tiny curvature in f32 would overflow the step.
        if slope > 0.0 {
            if damping * slope > longest * curvature {
                shift = (-longest / slope) * gradient;
            } else {
                shift = (-damping / curvature) * gradient;
            }
        }
    }
    pattern_shift[i] = shift;
}

/// x_i += shift_i, after every child's shift was computed from the same positions.
#[kernel]
pub fn apply_pattern_shift(pattern_shift: Field<Vec>, x: InOut<Vec>) {
    x[i] += pattern_shift[i];
}

/// E = sum_k e_k^2 over the split's fresh blending particles: what the correction lowers
/// (`Adaptivity::pattern_error`, and the test of the correction).
#[kernel(reduce = sum)]
pub fn split_density_error_sum(
    rho: Field<Real>,
    blend: Field<Real>,
    blend_density: Field<Real>,
    hidden_jump: Field<Real>,
    successors: Field<u32>,
) -> Real {
    let e = split_density_error(rho[i], blend[i], blend_density[i], hidden_jump[i], successors[i]);
    e * e
}
