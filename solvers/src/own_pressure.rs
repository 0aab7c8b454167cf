//! How much of a particle's own density constraint the pressure solvers enforce.

use adasph_runtime::func;

/// The weight of particle i's own pressure: 1 unless it is much lighter than its support is
/// sized for. The density change its own pressure causes has two parts (Bender & Koschier
/// 2017, eq. 9): its own motion, through |sum_j m_j grad W_ij|, which vanishes in a full
/// neighbourhood, and the push on its neighbours, which is proportional to m_i. A particle
/// draining into its neighbours (adaptivity's merge) therefore has a near-singular
/// constraint: its pressure grows as 1 / m_i and flings it away (the adaptive box at rest of
/// docs/adaptivity.md). It follows its neighbours' pressures instead.
///
/// A draining particle keeps its support while its mass falls (adaptivity/commit.rs), so the
/// measure is m_i against the mass m(h_i) = `support_mass_density` h_i^d of a rest lattice of
/// support h_i: weight 0 at or below a quarter of it, 1 from half of it, and exactly 1 in a
/// uniform scene, whose particles all have m = m(h). Measured against the neighbourhood's
/// mean mass instead, a split's children beside particles four times heavier lost their
/// pressure and were squashed to 1.29 rho_0 (the Martin & Moyce column with alpha = 16).
#[func]
pub fn own_pressure_weight(m: Real, h: Real, support_mass_density: Real) -> Real {
    // h^d as products: `powf` per particle and iteration cost the 3-D benchmark 2.5 %.
    let sized_for = support_mass_density * select(DIM == 2, h * h, h * h * h);
    clamp(4.0 * m / max(sized_for, 1e-30) - 1.0, 0.0, 1.0)
}
