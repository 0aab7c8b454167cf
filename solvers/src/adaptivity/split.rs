//! Splitting (Winchenbach, Hochstetter & Kolb 2017, Sec. 4.6; patterns of Winchenbach & Kolb
//! 2021) and the compaction that removes merged particles, in one pass: every particle
//! counts its successors (0 removed, 1 kept, n children), an exclusive scan places them, a
//! scatter writes each successor's source and child number, the set is gathered into its new
//! order, and the children are moved to their pattern positions with their mass fractions.

use super::commit::support_of_mass;
use adasph_runtime::kernel;

/// The most children of one split: the pattern tables hold n = 2..=16.
pub const MAX_CHILDREN: u32 = crate::split_patterns::MAX_CHILDREN as u32;

/// The most children one pass makes of a particle: 2^d, its cell's sub-cells. A particle far
/// above its target splits again once its children have blended. Patterns of more children
/// spread them over the parent's whole cell, and where the parent's neighbours are smaller
/// than it (and so closer than its own spacing) children land within a quarter of a finest
/// spacing of them: the Martin & Moyce column with alpha = 16 diverged two steps after such
/// splits.
pub fn children_per_pass(dim: u32) -> u32 {
    (1u32 << dim).min(MAX_CHILDREN)
}

/// successors_i: 0 for a particle merged away (mass 0), n = clamp(ceil(lambda), 2,
/// `max_children`) for one classified to split, else 1.
#[kernel]
pub fn successor_count(
    m: Field<Real>,
    target_mass: Field<Real>,
    class: Field<u32>,
    max_children: Param<u32>,
    successors: Out<u32>,
) {
    let mut n = 1u32;
    if m[i] <= 0.0 {
        n = 0u32;
    } else if class[i] == 1u32 {
        let wanted = to_u32(floor(m[i] / target_mass[i] + 0.999999));
        n = clamp(wanted, 2u32, max_children);
    }
    successors[i] = n;
}

/// source[first_i + c] = i and child[first_i + c] = c for c < successors_i.
#[kernel]
pub fn successor_sources(
    successors: Field<u32>,
    first_successor: Array<u32>,
    source: Scatter<u32>,
    child: Scatter<u32>,
) {
    let first = first_successor[i];
    for c in 0..successors[i] {
        source[first + c] = i;
        child[first + c] = c;
    }
}

/// After the gather every successor holds its parent's fields; a child of a split (its
/// parent's `successors` >= 2) moves to x_p + h(m_p) o_c, h(m_p) the support of the parent's
/// mass (not a drained parent's support still shrinking, commit.rs), takes the mass fraction
/// f_c (the last child the remainder, so the children's masses sum to the parent's), takes
/// the support of its mass (commit.rs `support_of_mass`), and starts blending from the
/// parent's density summed before the split (blending.rs `start_split_blend`, gathered with
/// the rest).
#[kernel]
pub fn place_children(
    child: Array<u32>,
    successors: Field<u32>,
    pattern_offsets: Array<Vec>,
    pattern_fractions: Array<Real>,
    support_ref: Param<Real>,
    mass_ref: Param<Real>,
    floor: Param<Real>,
    x: InOut<Vec>,
    m: InOut<Real>,
    blend: InOut<Real>,
    h: InOut<Real>,
) {
    let n = successors[i];
    if n >= 2u32 {
        let c = child[i];
        let first = n * (n - 1u32) / 2u32 - 1u32;
        let parent_mass = m[i];
        let parent_support = support_of_mass(parent_mass, support_ref, mass_ref, floor);
        x[i] += parent_support * pattern_offsets[first + c];
        let mut mass = parent_mass * pattern_fractions[first + c];
        if c + 1u32 == n {
            let mut others = 0.0;
            for k in 0..c {
                others += parent_mass * pattern_fractions[first + k];
            }
            mass = parent_mass - others;
        }
        m[i] = mass;
        blend[i] = 1.0;
        h[i] = support_of_mass(mass, support_ref, mass_ref, floor);
    }
}

/// The number of particles split this pass.
#[kernel(reduce = sum)]
pub fn split_count(successors: Field<u32>) -> u32 {
    select(successors[i] >= 2u32, 1u32, 0u32)
}
