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

/// Each particle's support from its mass (`support_of_mass`), s_i. A support grows to s_i at
/// once (the mass only grows by a transfer's portion per pass), but one above s_i shrinks by
/// at most the factor 1 - `shrink` per pass:
/// - a merge candidate's support never shrinks: a particle draining into its neighbours keeps
///   the neighbourhood, and with it the density estimate, that its neighbours see, and its
///   share of their density fades with its mass alone;
/// - a drained particle that stops draining (the surface came near, its target fell) would
///   otherwise snap back to the support of its mass. Its own term m_i W(0, h_i) grows as
///   h_i^-d: in the 3-D double dam break a particle drained from 8 to 2 finest masses with
///   its support held at 0.16 summed 1396 instead of 983 kg/m^3 at 0.10, and its children,
///   blending from that, left at 17 m/s. With `shrink` = 1 / (d `transfer_steps`) that term
///   changes by about 1 / `transfer_steps` per pass, as much as a transfer moves.
///
/// Split children take their own support when they are placed (split.rs): the optimised
/// patterns are optimised for it, and the density jump it makes is blended out (blending.rs).
#[kernel]
pub fn relax_support(
    m: Field<Real>,
    class: Field<u32>,
    support_ref: Param<Real>,
    mass_ref: Param<Real>,
    floor: Param<Real>,
    shrink: Param<Real>,
    h: InOut<Real>,
) {
    let s = support_of_mass(m[i], support_ref, mass_ref, floor);
    let held = select(class[i] == 3u32, h[i], h[i] * (1.0 - shrink));
    h[i] = max(s, held);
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
