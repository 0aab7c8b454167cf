//! Mass redistribution, shared by merging and sharing (Winchenbach, Hochstetter & Kolb 2017,
//! Sec. 4.4 and 4.5): a giver offers the mass g_i to its receivers in proportion to W_ij
//! times their deficit (m_target_j - m_j). No receiver ends above its target.
//!
//! Mass moves gradually: one pass gives at most `rate` m_target_i (rate = 0.5 /
//! `transfer_steps`). A merging particle drains over several passes and is removed by the
//! pass whose portion is all it has left, which goes ahead only if every receiver takes it in
//! full. Draining and sharing givers keep what their receivers do not take; a receiver takes
//! the same fraction of every such offer, at most what fills its remaining deficit. Removing
//! a particle in one pass, its mass spread over its neighbours, raises the density summed at
//! their neighbours by 4.6 % on average and 19 % at most on a 2-D lattice: the pressure
//! solvers turned such jumps, every pass, into growing velocities (docs/adaptivity.md). Givers
//! subtract exactly the accepted portions (the same products, computed the same way on both
//! sides), so mass is conserved to rounding; each portion carries the giver's velocity
//! (momentum conserved).

use adasph_runtime::{func, kernel};

/// The mass a giver offers this pass, at most `rate` times the W-weighted mean mass of its
/// neighbours m_local: a merging particle min(m, rate m_local), a sharing one (class 2)
/// min(m - m_target, rate m_local), nothing otherwise.
#[func]
pub fn given_mass(m: Real, target: Real, class: u32, merging: u32, local_mass: Real, rate: Real) -> Real {
    let mut g = 0.0;
    if merging == 1u32 {
        g = min(m, rate * local_mass);
    } else if class == 2u32 {
        g = min(m - target, rate * local_mass);
    }
    g
}

/// 1 for a merging particle whose offer is all it has left: it is removed if its receivers
/// take all of it.
#[func]
pub fn final_portion(m: Real, give: Real, merging: u32) -> u32 {
    select(merging == 1u32 && give >= m, 1u32, 0u32)
}

/// 1 for a giver that keeps what is not taken: a sharing particle, or a merging one still
/// draining.
#[func]
pub fn partial_giver(m: Real, give: Real, merging: u32) -> u32 {
    select(give > 0.0 && (merging == 0u32 || give < m), 1u32, 0u32)
}

/// What a receiver can take this pass: its deficit, at most `rate` times its mass.
#[func]
pub fn capacity(m: Real, target: Real, rate: Real) -> Real {
    min(target - m, rate * m)
}

/// 1 for a particle that can receive mass: keeping or merging but not selected, below its
/// target, and not blending (a split child's density is held near its parent's; adapting it
/// again would keep the solver from ever seeing its real one).
#[func]
pub fn receiver(m: Real, target: Real, class: u32, merging: u32, blend: Real) -> u32 {
    select(
        merging == 0u32 && (class == 0u32 || class == 3u32) && m < target && blend <= 0.0,
        1u32,
        0u32,
    )
}

/// For a giver, D_i = sum over receivers j of W_ij (m_target_j - m_j) and its offer
/// `give_mass` (`given_mass`); 0 and 0 for every other particle.
#[kernel]
pub fn redistribution_weights(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    target_mass: Field<Real>,
    class: Field<u32>,
    merging: Field<u32>,
    blend: Field<Real>,
    rate: Param<Real>,
    period: Param<Vec>,
    give_weight: Out<Real>,
    give_mass: Out<Real>,
) {
    let mut weights = 0.0;
    let mut g = 0.0;
    if merging[i] == 1u32 || class[i] == 2u32 {
        let mut mass_weights = 0.0;
        let mut all_weights = 0.0;
        for j in neighbors() {
            if j != i {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                mass_weights += wij * m[j];
                all_weights += wij;
                if receiver(m[j], target_mass[j], class[j], merging[j], blend[j]) == 1u32 {
                    weights += wij * (target_mass[j] - m[j]);
                }
            }
        }
        let local_mass = select(all_weights > 0.0, mass_weights / max(all_weights, 1e-30), m[i]);
        g = max(
            given_mass(m[i], target_mass[i], class[i], merging[i], local_mass, rate),
            0.0,
        );
    }
    give_weight[i] = weights;
    give_mass[i] = g;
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

/// The final merge portions a receiver gets (stage 1): a_j = min(1, capacity_j / offered_j).
/// A merging particle is removed only if every one of its receivers takes its offer in
/// full, so no particle is left with a remainder.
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
    give_mass: Field<Real>,
    rate: Param<Real>,
    period: Param<Vec>,
    merge_accept: Out<Real>,
) {
    let mut a = 0.0;
    if receiver(m[i], target_mass[i], class[i], merging[i], blend[i]) == 1u32 {
        let deficit = target_mass[i] - m[i];
        let mut offered = 0.0;
        for j in neighbors() {
            if j != i && final_portion(m[j], give_mass[j], merging[j]) == 1u32 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                offered += offer(
                    give_mass[j],
                    give_weight[j],
                    weight_floor(h[j], target_mass[j]),
                    wij,
                    deficit,
                );
            }
        }
        let room = capacity(m[i], target_mass[i], rate);
        a = select(offered > room, room / max(offered, 1e-30), 1.0);
    }
    merge_accept[i] = a;
}

/// merges_i = 1 for a merging particle on its final portion all of whose receivers take it
/// in full.
#[kernel]
pub fn merge_confirm(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    target_mass: Field<Real>,
    merging: Field<u32>,
    give_weight: Field<Real>,
    give_mass: Field<Real>,
    merge_accept: Field<Real>,
    period: Param<Vec>,
    merges: Out<u32>,
) {
    let mut ok =
        final_portion(m[i], give_mass[i], merging[i]) == 1u32 && give_weight[i] > weight_floor(h[i], target_mass[i]);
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
/// every partial offer (stage 2): share_accept_j = min(1, capacity left / partial offers).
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
    give_mass: Field<Real>,
    rate: Param<Real>,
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
                let part = offer(
                    give_mass[j],
                    give_weight[j],
                    weight_floor(h[j], target_mass[j]),
                    wij,
                    deficit,
                );
                if merges[j] == 1u32 {
                    merged_in += part;
                } else if partial_giver(m[j], give_mass[j], merging[j]) == 1u32 {
                    offered += part;
                }
            }
        }
        let left = max(capacity(m[i], target_mass[i], rate) - merged_in, 0.0);
        a = select(offered > left, left / max(offered, 1e-30), 1.0);
    }
    share_accept[i] = a;
}

/// The redistributed state: a receiver adds every confirmed merge portion and the accepted
/// part of every partial offer, with their momentum; a confirmed merging particle is removed
/// (mass 0), a partial giver keeps what was not accepted. `gave` = 1 removed, 2 shared,
/// 3 drained.
#[kernel]
pub fn redistribute_apply(
    x: Field<Vec>,
    h: Field<Real>,
    m: Field<Real>,
    v: Field<Vec>,
    target_mass: Field<Real>,
    class: Field<u32>,
    merging: Field<u32>,
    merges: Field<u32>,
    blend: Field<Real>,
    give_weight: Field<Real>,
    give_mass: Field<Real>,
    share_accept: Field<Real>,
    period: Param<Vec>,
    m_next: Out<Real>,
    v_next: Out<Vec>,
    gave: Out<u32>,
) {
    m_next[i] = m[i];
    v_next[i] = v[i];
    gave[i] = 0u32;
    let own_floor = weight_floor(h[i], target_mass[i]);
    if merges[i] == 1u32 {
        m_next[i] = 0.0;
        gave[i] = 1u32;
    } else if partial_giver(m[i], give_mass[i], merging[i]) == 1u32 && give_weight[i] > own_floor {
        let mut given = 0.0;
        for j in neighbors() {
            if j != i && share_accept[j] > 0.0 {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                given += offer(give_mass[i], give_weight[i], own_floor, wij, target_mass[j] - m[j]) * share_accept[j];
            }
        }
        if given > 0.0 {
            m_next[i] = m[i] - given;
            gave[i] = select(merging[i] == 1u32, 3u32, 2u32);
        }
    }
    if receiver(m[i], target_mass[i], class[i], merging[i], blend[i]) == 1u32 {
        let deficit = target_mass[i] - m[i];
        let mut gain = 0.0;
        let mut momentum = vec_zero();
        for j in neighbors() {
            if j != i {
                let wij = w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
                let offered = offer(
                    give_mass[j],
                    give_weight[j],
                    weight_floor(h[j], target_mass[j]),
                    wij,
                    deficit,
                );
                let mut part = 0.0;
                if merges[j] == 1u32 {
                    part = offered;
                } else if partial_giver(m[j], give_mass[j], merging[j]) == 1u32 {
                    part = offered * share_accept[i];
                }
                gain += part;
                momentum += part * v[j];
            }
        }
        if gain > 0.0 {
            m_next[i] = m[i] + gain;
            v_next[i] = (m[i] * v[i] + momentum) / (m[i] + gain);
        }
    }
}

/// The number of particles that gave `which` (1 merged away, 2 shared, 3 drained).
#[kernel(reduce = sum)]
pub fn gave_count(gave: Field<u32>, which: Param<u32>) -> u32 {
    select(gave[i] == which, 1u32, 0u32)
}
