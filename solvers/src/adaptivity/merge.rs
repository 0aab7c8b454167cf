//! Which too-small particles merge this pass. A merging particle drains its mass and momentum
//! into its neighbours over several passes and is then removed (Winchenbach, Hochstetter &
//! Kolb 2017, Sec. 4.4: merging into the neighbourhood; see redistribute.rs). Two
//! neighbouring candidates never merge in the same pass, so that every receiver's state is
//! defined: a candidate merges only if it comes first among its candidate neighbours, the
//! lightest relative to its target, ties going to a pseudo-random priority (a maximal
//! independent set in expectation, which also bounds the merges per pass to about one per
//! neighbourhood).
//!
//! Pairwise merging (a candidate and its nearest partner joined at their centre of mass) was
//! tried first and dropped: on the Martin & Moyce column at a/dx = 60 with alpha = 16, its
//! first pass merged 45 % of the particles and DFSPH and IISPH diverged within six steps.

use adasph_runtime::{func, kernel};

/// A particle's priority in pass `seed`: a multiplicative hash of its index, so that the
/// selected set has no lattice pattern; ties go to the lower index.
#[func]
pub fn merge_priority(index: u32, seed: u32) -> u32 {
    (index ^ seed) * 2654435761u32
}

/// merging_i = 1 for a merge candidate that comes first among its candidate neighbours: the
/// lowest lambda = m / m_target, then the lowest priority. A draining particle gets lighter
/// every pass, so it keeps its place until it is removed.
#[kernel]
pub fn merge_select(class: Field<u32>, m: Field<Real>, target_mass: Field<Real>, seed: Param<u32>, merging: Out<u32>) {
    let mut lowest = class[i] == 3u32;
    if lowest {
        let mine = merge_priority(i, seed);
        let lambda = m[i] / target_mass[i];
        for j in neighbors() {
            if j != i && class[j] == 3u32 {
                let theirs = merge_priority(j, seed);
                let lambda_j = m[j] / target_mass[j];
                if lambda_j < lambda || (lambda_j == lambda && (theirs < mine || (theirs == mine && j < i))) {
                    lowest = false;
                }
            }
        }
    }
    merging[i] = select(lowest, 1u32, 0u32);
}
