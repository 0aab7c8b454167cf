//! The candidate passes of the multi-level search. Particle i (level l_i) visits the 3^d
//! cells of its own level around it (Winchenbach & Kolb 2019): they hold every j with
//! |x_ij| < c_{l_i}, so every j of level l_j <= l_i with |x_ij| < h_ij <= c_{l_i}. A pair with a
//! coarser j (l_j > l_i) may lie beyond i's cells; j's own cells cover it (h_ij < h_j <=
//! c_{l_j}), so j finds it and hands it to i: i keeps the j of its own or a finer level and
//! emits the pair (j -> i) for every finer j. The emitted pairs are sorted by receiver with
//! the backend's radix sort and appended to the receivers' lists. Each pair is thus found
//! by exactly one side, or by both when the levels are equal, and nobody searches cells
//! sized for another level.

use adasph_runtime::kernel;

/// Counting pass.
pub const COUNT: u32 = 0;
/// Emitting pass.
pub const EMIT: u32 = 1;
/// Writing pass.
pub const WRITE: u32 = 2;

/// One candidate pass over the cells of i's own level around it; the three passes share this
/// one body so that every pass decides each pair identically (one compiled test, whatever
/// the GPU compiler contracts). `mode`:
/// - `COUNT` (0): `own_count` (the j of level <= l_i), `emit_count` (the j of level < l_i,
///   whose lists receive i), the occupied cells visited and the candidates tested;
/// - `EMIT` (1): the pairs (receiver j into `list`, sender i into `sender`) from
///   `offsets[i]` on (`offsets` bound to the scan of `emit_count`);
/// - `WRITE` (2): from `offsets[i]` on, the own pairs in cell order (cells by offset,
///   particles by sorted index), then the received senders
///   `received_sender[received[2 i] .. received[2 i + 1]]` in increasing index order (the
///   radix sort is stable and senders emit in index order): the same on every backend.
#[kernel]
pub fn pair_pass(
    x: Field<Vec>,
    h: Field<Real>,
    level: Array<u32>,
    own_cell: Array<u32>,
    cell_begin: Array<u32>,
    cell_end: Array<u32>,
    around: Array<u32>,
    offsets: Array<u32>,
    received: Array<u32>,
    received_sender: Array<u32>,
    cells: Param<u32>,
    mode: Param<u32>,
    period: Param<Vec>,
    own_count: Out<u32>,
    emit_count: Out<u32>,
    visited: Out<u32>,
    candidates: Out<u32>,
    list: Scatter<u32>,
    sender: Scatter<u32>,
) {
    let stride = select(DIM == 2, 9u32, 27u32);
    let row = own_cell[i] * stride;
    let level_i = level[i];
    let mut base = 0u32;
    if mode != 0u32 {
        base = offsets[i];
    }
    let mut own = 0u32;
    let mut emit = 0u32;
    let mut cells_visited = 0u32;
    let mut tested = 0u32;
    for c in 0..stride {
        let cell = around[row + c];
        if cell == cells {
            continue;
        }
        cells_visited += 1u32;
        tested += cell_end[cell] - cell_begin[cell];
        for j in cell_begin[cell]..cell_end[cell] {
            let r = min_image(x[i] - x[j], period);
            let hij = 0.5 * (h[i] + h[j]);
            if dot(r, r) < hij * hij {
                let level_j = level[j];
                if level_j <= level_i {
                    if mode == 2u32 {
                        list[base + own] = j;
                    }
                    own += 1u32;
                }
                if level_j < level_i {
                    if mode == 1u32 {
                        list[base + emit] = j;
                        sender[base + emit] = i;
                    }
                    emit += 1u32;
                }
            }
        }
    }
    if mode == 2u32 {
        let first = received[2u32 * i];
        for k in first..received[2u32 * i + 1u32] {
            list[base + own + k - first] = received_sender[k];
        }
    }
    own_count[i] = own;
    emit_count[i] = emit;
    visited[i] = cells_visited;
    candidates[i] = tested;
}

/// With the emitted pairs sorted by receiver: receiver r's senders are
/// `received[2 r] .. received[2 r + 1]` (zero-filled before, so empty by default).
#[kernel]
pub fn received_ranges(receiver: Array<u32>, received: Scatter<u32>) {
    let r = receiver[i];
    if i == 0u32 {
        received[2u32 * r] = i;
    } else if receiver[i - 1u32] != r {
        received[2u32 * r] = i;
    }
    if i + 1u32 == particle_count() {
        received[2u32 * r + 1u32] = i + 1u32;
    } else if receiver[i + 1u32] != r {
        received[2u32 * r + 1u32] = i + 1u32;
    }
}

/// Each particle's list length: its own pairs plus the pairs it received.
#[kernel]
pub fn list_lengths(own_count: Array<u32>, received: Array<u32>, count: Out<u32>) {
    count[i] = own_count[i] + received[2u32 * i + 1u32] - received[2u32 * i];
}

/// The total of a count, as a `Real` (a u32 sum of candidates could wrap).
#[kernel(reduce = sum)]
pub fn count_total(count: Field<u32>) -> Real {
    to_real(count[i])
}
