//! How much of a particle's own density constraint the pressure solvers enforce.

use adasph_runtime::func;

/// The weight of particle i's own pressure: 1 unless it is much lighter than its
/// neighbourhood. The density change its own pressure causes has two parts (Bender & Koschier
/// 2017, eq. 9): its own motion, through |sum_j m_j grad W_ij|, which vanishes in a full
/// neighbourhood, and the push on its neighbours, which is proportional to m_i. A particle
/// draining into its neighbours (adaptivity's merge) therefore has a near-singular
/// constraint: its pressure grows as 1 / m_i and flings it away (the adaptive box at rest of
/// docs/adaptivity.md). It follows its neighbours' pressures instead: weight 0 at or below a
/// quarter of the mean mass of its neighbourhood (itself included), 1 from half of it.
#[func]
pub fn own_pressure_weight(m: Real, neighborhood_mass: Real, count: u32) -> Real {
    let mean = neighborhood_mass / max(to_real(count), 1.0);
    clamp(4.0 * m / max(mean, 1e-30) - 1.0, 0.0, 1.0)
}
