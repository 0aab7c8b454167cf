//! Exclusive prefix sums of `u32` (wrapping): sequential for small inputs, otherwise two
//! parallel passes over chunks (chunk sums, then each chunk scanned from its offset).

use rayon::prelude::*;

/// Below this many values the scan runs on the calling thread.
const PAR_MIN: usize = 1 << 16;
/// The smallest chunk of the parallel scan.
const MIN_CHUNK: usize = 1 << 14;

fn chunk_len(n: usize) -> usize {
    n.div_ceil(rayon::current_num_threads().max(1) * 4).max(MIN_CHUNK)
}

fn chunk_sum(c: &[u32]) -> u32 {
    c.iter().fold(0u32, |a, &x| a.wrapping_add(x))
}

/// Chunk offsets (exclusive) and the total.
fn chunk_offsets(sums: Vec<u32>) -> (Vec<u32>, u32) {
    let mut acc = 0u32;
    let offs = sums
        .into_iter()
        .map(|s| {
            let o = acc;
            acc = acc.wrapping_add(s);
            o
        })
        .collect();
    (offs, acc)
}

/// `out[k] = input[0] + .. + input[k-1]` (wrapping); returns the total. Same lengths.
pub(crate) fn exclusive_scan(input: &[u32], out: &mut [u32]) -> u32 {
    debug_assert_eq!(input.len(), out.len());
    let n = input.len().min(out.len());
    let (input, out) = (&input[..n], &mut out[..n]);
    if n < PAR_MIN {
        return scan_seq(input.iter().copied(), out, 0);
    }
    let chunk = chunk_len(n);
    let (offs, total) = chunk_offsets(input.par_chunks(chunk).map(chunk_sum).collect());
    out.par_chunks_mut(chunk)
        .zip(input.par_chunks(chunk))
        .zip(offs)
        .for_each(|((o, i), off)| {
            scan_seq(i.iter().copied(), o, off);
        });
    total
}

/// The exclusive scan of `data` in place; returns the total.
pub(crate) fn exclusive_scan_in_place(data: &mut [u32]) -> u32 {
    let n = data.len();
    if n < PAR_MIN {
        return scan_seq_in_place(data, 0);
    }
    let chunk = chunk_len(n);
    let (offs, total) = chunk_offsets(data.par_chunks(chunk).map(chunk_sum).collect());
    data.par_chunks_mut(chunk).zip(offs).for_each(|(c, off)| {
        scan_seq_in_place(c, off);
    });
    total
}

fn scan_seq(input: impl Iterator<Item = u32>, out: &mut [u32], start: u32) -> u32 {
    let mut acc = start;
    for (o, x) in out.iter_mut().zip(input) {
        *o = acc;
        acc = acc.wrapping_add(x);
    }
    acc
}

fn scan_seq_in_place(data: &mut [u32], start: u32) -> u32 {
    let mut acc = start;
    for x in data.iter_mut() {
        let v = *x;
        *x = acc;
        acc = acc.wrapping_add(v);
    }
    acc
}
