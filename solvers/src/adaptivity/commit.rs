//! The state after a redistribution pass becomes the current one, and every particle's
//! support follows its mass.

use adasph_runtime::kernel;

/// v, m = v_next, m_next (a share moves no particle).
#[kernel]
pub fn adapt_commit_mass(v_next: Field<Vec>, m_next: Field<Real>, v: Out<Vec>, m: Out<Real>) {
    v[i] = v_next[i];
    m[i] = m_next[i];
}

/// beta = beta_next: the blend weights a redistribution pass restarted.
#[kernel]
pub fn commit_blend(blend_next: Field<Real>, blend: Out<Real>) {
    blend[i] = blend_next[i];
}

/// h_i = h_ref (m_i / m_ref)^(1/d): the support of a lattice of particles of this mass at
/// the rest density (h_ref the support at mass m_ref). A removed particle (m = 0) keeps h_ref.
#[kernel]
pub fn support_from_mass(m: Field<Real>, support_ref: Param<Real>, mass_ref: Param<Real>, h: Out<Real>) {
    let mut s = support_ref;
    if m[i] > 0.0 {
        s = support_ref * powf(m[i] / mass_ref, 1.0 / to_real(DIM));
    }
    h[i] = s;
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
