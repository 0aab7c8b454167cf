//! Mass redistribution, shared by merging and sharing (Winchenbach, Hochstetter & Kolb 2017,
//! Sec. 4.4 and 4.5): a giver hands the mass g_i to its receivers in proportion to W_ij
//! times their deficit (m_target_j - m_j) -- a merging particle all of its mass (it is then
//! removed), a sharing particle its excess over the target. Receivers gather, so the pass is
//! conflict-free; the giver's weight sum D_i runs over the same pairs its receivers see, so
//! the mass given equals the mass received (to rounding), and each portion carries the
//! giver's velocity (momentum conserved). Every particle whose mass changed starts blending
//! from its density before the pass: moving mass onto a receiver raises the density summed
//! at its neighbours (a particle removed from a 2-D lattice and spread over its neighbours
//! raises theirs by 4.6 % on average, 19 % at most), which the blend hands to the pressure
//! solver gradually.

use adasph_runtime::{func, kernel};

/// The mass a giver hands out: all of it when merging, the excess over the target when
/// sharing (class 2), nothing otherwise.
#[func]
pub fn given_mass(m: Real, target: Real, class: u32, merging: u32) -> Real {
    let mut g = 0.0;
    if merging == 1u32 {
        g = m;
    } else if class == 2u32 {
        g = m - target;
    }
    g
}

/// 1 for a particle that can receive mass: keeping or merging but not selected, below its
/// target, and not blending (a blending particle's density is held near its value before its
/// last adaptation; adapting it again would keep the solver from ever seeing its real one).
#[func]
pub fn receiver(m: Real, target: Real, class: u32, merging: u32, blend: Real) -> u32 {
    select(
        merging == 0u32 && (class == 0u32 || class == 3u32) && m < target && blend <= 0.0,
        1u32,
        0u32,
    )
}

/// D_i = sum over receivers j of W_ij (m_target_j - m_j) and the receivers' total deficit
/// S_i, for a giver.
#[kernel]
pub fn redistribution_weights(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    target_mass: Field<Real>,
    class: Field<u32>,
    merging: Field<u32>,
    blend: Field<Real>,
    period: Param<Vec>,
    give_weight: Out<Real>,
    receiver_deficit: Out<Real>,
) {
    let mut weights = 0.0;
    let mut deficit = 0.0;
    if given_mass(m[i], target_mass[i], class[i], merging[i]) > 0.0 {
        for j in neighbors() {
            let receives = j != i && receiver(m[j], target_mass[j], class[j], merging[j], blend[j]) == 1u32;
            if receives {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                if wij > 0.0 {
                    weights += wij * (target_mass[j] - m[j]);
                    deficit += target_mass[j] - m[j];
                }
            }
        }
    }
    give_weight[i] = weights;
    receiver_deficit[i] = deficit;
}

/// 1 where giver `i` gives this pass: it has receivers, and a merging particle only if
/// they can take all of its mass without exceeding their targets in sum.
#[func]
pub fn gives(g: Real, weights: Real, deficit: Real, merging: u32) -> u32 {
    select(
        g > 0.0 && weights > 0.0 && (merging == 0u32 || g <= deficit),
        1u32,
        0u32,
    )
}

/// The redistributed state: a giver keeps m - g_i (0 when merging: it is removed); a
/// receiver adds g_i W_ij (m_target_j - m_j) / D_i from every giving neighbour i, with the
/// portion's momentum.
#[kernel]
pub fn redistribute_apply(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    v: Field<Vec>,
    target_mass: Field<Real>,
    rho: Field<Real>,
    class: Field<u32>,
    merging: Field<u32>,
    give_weight: Field<Real>,
    receiver_deficit: Field<Real>,
    period: Param<Vec>,
    m_next: Out<Real>,
    v_next: Out<Vec>,
    gave: Out<u32>,
    blend: InOut<Real>,
    blend_density: InOut<Real>,
) {
    m_next[i] = m[i];
    v_next[i] = v[i];
    gave[i] = 0u32;
    let g = given_mass(m[i], target_mass[i], class[i], merging[i]);
    if gives(g, give_weight[i], receiver_deficit[i], merging[i]) == 1u32 {
        m_next[i] = select(merging[i] == 1u32, 0.0, target_mass[i]);
        gave[i] = select(merging[i] == 1u32, 1u32, 2u32);
        blend[i] = 1.0;
        blend_density[i] = rho[i];
    }
    if receiver(m[i], target_mass[i], class[i], merging[i], blend[i]) == 1u32 {
        let deficit = target_mass[i] - m[i];
        let mut gain = 0.0;
        let mut momentum = vec_zero();
        for j in neighbors() {
            if j != i {
                let gj = given_mass(m[j], target_mass[j], class[j], merging[j]);
                if gives(gj, give_weight[j], receiver_deficit[j], merging[j]) == 1u32 {
                    let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                    let part = gj * wij * deficit / give_weight[j];
                    gain += part;
                    momentum += part * v[j];
                }
            }
        }
        if gain > 0.0 {
            m_next[i] = m[i] + gain;
            v_next[i] = (m[i] * v[i] + momentum) / (m[i] + gain);
            blend[i] = 1.0;
            blend_density[i] = rho[i];
        }
    }
}

/// The number of particles that gave `which` (1 merged, 2 shared).
#[kernel(reduce = sum)]
pub fn gave_count(gave: Field<u32>, which: Param<u32>) -> u32 {
    select(gave[i] == which, 1u32, 0u32)
}
