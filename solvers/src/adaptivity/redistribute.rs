//! Mass redistribution, shared by merging and sharing (Winchenbach, Hochstetter & Kolb 2017,
//! Sec. 4.4 and 4.5): a giver offers the mass g_i to its receivers in proportion to W_ij
//! times their deficit (m_target_j - m_j) -- a merging particle all of its mass, a sharing
//! particle its excess over the target. No receiver ends above its target: a merge goes ahead
//! only if every receiver can take its offer in full (it is then removed), and a receiver
//! takes the same fraction of every share offer, at most what fills its remaining deficit.
//! Givers subtract exactly the accepted portions (the same products, computed the same way
//! on both sides), so mass is conserved to rounding; each portion carries the giver's
//! velocity (momentum conserved). Every particle whose mass changed starts blending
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

/// D_i = sum over receivers j of W_ij (m_target_j - m_j), for a giver.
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
) {
    let mut weights = 0.0;
    if given_mass(m[i], target_mass[i], class[i], merging[i]) > 0.0 {
        for j in neighbors() {
            if j != i && receiver(m[j], target_mass[j], class[j], merging[j], blend[j]) == 1u32 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                weights += wij * (target_mass[j] - m[j]);
            }
        }
    }
    give_weight[i] = weights;
}

/// The smallest weight sum D_i with which a giver gives: 1e-4 W(0, h_i) m_target_i. A giver
/// whose only receivers sit at the edge of its support has a D_i of 1e-38 in f32, and its
/// offers must not depend on how such values round (or flush to zero on a GPU).
#[func]
pub fn weight_floor(h: Real, target: Real) -> Real {
    1e-4 * w(vec_zero(), h) * target
}

/// The portion a giver offers a receiver: g W_ij (m_target_j - m_j) / D, 0 below the floor.
#[func]
pub fn offer(g: Real, weights: Real, floor: Real, wij: Real, deficit: Real) -> Real {
    select(g > 0.0 && weights > floor, g * wij * deficit / max(weights, floor), 0.0)
}

/// The merge offers a receiver gets (stage 1): a_j = min(1, deficit_j / offered_j). A
/// merging particle merges only if every one of its receivers takes its offer in full, so no
/// particle is left with a remainder.
#[kernel]
pub fn merge_acceptance(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    target_mass: Field<Real>,
    class: Field<u32>,
    merging: Field<u32>,
    blend: Field<Real>,
    give_weight: Field<Real>,
    period: Param<Vec>,
    merge_accept: Out<Real>,
) {
    let mut a = 0.0;
    if receiver(m[i], target_mass[i], class[i], merging[i], blend[i]) == 1u32 {
        let deficit = target_mass[i] - m[i];
        let mut offered = 0.0;
        for j in neighbors() {
            if j != i && merging[j] == 1u32 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                offered += offer(m[j], give_weight[j], weight_floor(h[j], target_mass[j]), wij, deficit);
            }
        }
        a = select(offered > deficit, deficit / max(offered, 1e-30), 1.0);
    }
    merge_accept[i] = a;
}

/// merges_i = 1 for a merging particle all of whose receivers take its offer in full.
#[kernel]
pub fn merge_confirm(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    target_mass: Field<Real>,
    merging: Field<u32>,
    give_weight: Field<Real>,
    merge_accept: Field<Real>,
    period: Param<Vec>,
    merges: Out<u32>,
) {
    let mut ok = merging[i] == 1u32 && give_weight[i] > weight_floor(h[i], target_mass[i]);
    if ok {
        for j in neighbors() {
            if j != i && merge_accept[j] > 0.0 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                if wij > 0.0 && merge_accept[j] < 1.0 {
                    ok = false;
                }
            }
        }
    }
    merges[i] = select(ok, 1u32, 0u32);
}

/// The mass a receiver takes from the confirmed merges (in full) and the fraction it takes of
/// every share offer (stage 2): share_accept_j = min(1, deficit left / share offers).
#[kernel]
pub fn share_acceptance(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    target_mass: Field<Real>,
    class: Field<u32>,
    merging: Field<u32>,
    merges: Field<u32>,
    blend: Field<Real>,
    give_weight: Field<Real>,
    period: Param<Vec>,
    share_accept: Out<Real>,
) {
    let mut a = 0.0;
    if receiver(m[i], target_mass[i], class[i], merging[i], blend[i]) == 1u32 {
        let deficit = target_mass[i] - m[i];
        let mut merged_in = 0.0;
        let mut offered = 0.0;
        for j in neighbors() {
            if j != i {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                if merges[j] == 1u32 {
                    merged_in += offer(m[j], give_weight[j], weight_floor(h[j], target_mass[j]), wij, deficit);
                } else if class[j] == 2u32 {
                    offered += offer(
                        m[j] - target_mass[j],
                        give_weight[j],
                        weight_floor(h[j], target_mass[j]),
                        wij,
                        deficit,
                    );
                }
            }
        }
        let left = max(deficit - merged_in, 0.0);
        a = select(offered > left, left / max(offered, 1e-30), 1.0);
    }
    share_accept[i] = a;
}

/// The redistributed state: a receiver adds every confirmed merge offer and the accepted part
/// of every share offer, with their momentum; a confirmed merging particle is removed (mass
/// 0), a sharing one keeps what was not accepted.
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
    merges: Field<u32>,
    blend: Field<Real>,
    give_weight: Field<Real>,
    share_accept: Field<Real>,
    period: Param<Vec>,
    m_next: Out<Real>,
    v_next: Out<Vec>,
    gave: Out<u32>,
    blend_next: Out<Real>,
    blend_density: InOut<Real>,
) {
    m_next[i] = m[i];
    v_next[i] = v[i];
    gave[i] = 0u32;
    blend_next[i] = blend[i];
    let mut changed = false;
    if merges[i] == 1u32 {
        m_next[i] = 0.0;
        gave[i] = 1u32;
    } else if class[i] == 2u32 && merging[i] == 0u32 && give_weight[i] > weight_floor(h[i], target_mass[i]) {
        let g = m[i] - target_mass[i];
        let mut given = 0.0;
        for j in neighbors() {
            if j != i && share_accept[j] > 0.0 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                given += offer(
                    g,
                    give_weight[i],
                    weight_floor(h[i], target_mass[i]),
                    wij,
                    target_mass[j] - m[j],
                ) * share_accept[j];
            }
        }
        if given > 0.0 {
            m_next[i] = m[i] - given;
            gave[i] = 2u32;
            changed = true;
        }
    }
    if receiver(m[i], target_mass[i], class[i], merging[i], blend[i]) == 1u32 {
        let deficit = target_mass[i] - m[i];
        let mut gain = 0.0;
        let mut momentum = vec_zero();
        for j in neighbors() {
            if j != i {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                let mut part = 0.0;
                if merges[j] == 1u32 {
                    part = offer(m[j], give_weight[j], weight_floor(h[j], target_mass[j]), wij, deficit);
                } else if class[j] == 2u32 && merging[j] == 0u32 {
                    part = offer(
                        m[j] - target_mass[j],
                        give_weight[j],
                        weight_floor(h[j], target_mass[j]),
                        wij,
                        deficit,
                    ) * share_accept[i];
                }
                gain += part;
                momentum += part * v[j];
            }
        }
        if gain > 0.0 {
            m_next[i] = m[i] + gain;
            v_next[i] = (m[i] * v[i] + momentum) / (m[i] + gain);
            changed = true;
        }
    }
    if changed {
        blend_next[i] = 1.0;
        blend_density[i] = rho[i];
    }
}

/// The number of particles that gave `which` (1 merged away, 2 shared).
#[kernel(reduce = sum)]
pub fn gave_count(gave: Field<u32>, which: Param<u32>) -> u32 {
    select(gave[i] == which, 1u32, 0u32)
}
