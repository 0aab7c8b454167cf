//! The state after a redistribution pass becomes the current one, and every particle's
//! support follows its mass.

use adasph_runtime::{func, kernel};

/// v, m = v_next, m_next (a share moves no particle).
#[kernel]
pub fn adapt_commit_mass(v_next: Field<Vec>, m_next: Field<Real>, v: Out<Vec>, m: Out<Real>) {
    v[i] = v_next[i];
    m[i] = m_next[i];
}

/// The lightest mass, as a fraction of the finest, whose support follows the mass: a
/// draining particle lighter than that keeps the support of this mass, which bounds the CFL
/// step and keeps its neighbourhood.
pub const SUPPORT_MASS_FLOOR: f64 = 0.5;

/// h = h_ref (max(m, floor m_ref) / m_ref)^(1/d): the support of a lattice of particles of
/// this mass at the rest density (h_ref the support at mass m_ref).
#[func]
pub fn support_of_mass(m: Real, support_ref: Real, mass_ref: Real, floor: Real) -> Real {
    support_ref * powf(max(m, floor * mass_ref) / mass_ref, 1.0 / to_real(DIM))
}

/// Each particle's support from its mass (`support_of_mass`). A merge candidate's support
/// never shrinks: a particle draining into its neighbours keeps the neighbourhood, and with it
/// the density estimate, that its neighbours see, and its share of their density fades with
/// its mass alone. Split children take their own support when they are placed (split.rs): the
/// optimised patterns are optimised for it, and the density jump it makes is blended out
/// (blending.rs).
#[kernel]
pub fn relax_support(
    m: Field<Real>,
    class: Field<u32>,
    support_ref: Param<Real>,
    mass_ref: Param<Real>,
    floor: Param<Real>,
    h: InOut<Real>,
) {
    let s = support_of_mass(m[i], support_ref, mass_ref, floor);
    h[i] = select(class[i] == 3u32, max(s, h[i]), s);
}

/// The smallest particle mass.
#[kernel(reduce = min)]
pub fn min_mass(m: Field<Real>) -> Real {
    m[i]
}

/// The largest particle mass.
#[kernel(reduce = max)]
pub fn max_mass(m: Field<Real>) -> Real {
    m[i]
}
