//! Stable sort of `u32` keys with their permutation: a parallel LSD radix sort.
//!
//! Each element travels as one `u64`, `(full key << 32) | original index`; the digits are
//! taken from the masked key only, so bits at and above `key_bits` are ignored by the order
//! but kept in the keys. Only the bits that vary between the keys are sorted on, in passes
//! of at most `MAX_RADIX_BITS` bits. Each pass counts digits per chunk, turns the counts
//! into disjoint output ranges (digit-major, then chunk order, which keeps the sort stable)
//! and scatters the chunks in parallel. Keys that are already in order cost one read.

use rayon::prelude::*;

/// The widest radix digit (2048 buckets): three passes for 32-bit keys.
const MAX_RADIX_BITS: u32 = 11;
/// Below this many keys a sequential comparison sort is faster than the radix passes.
const SMALL: usize = 1 << 12;
/// The smallest chunk a parallel step hands to one task.
const MIN_CHUNK: usize = 1 << 12;

/// The mask of the bits `0..key_bits` (all ones for 32 and more).
pub(crate) fn key_mask(key_bits: u32) -> u32 {
    if key_bits >= 32 {
        u32::MAX
    } else {
        (1u32 << key_bits) - 1
    }
}

/// Scratch of the radix passes, kept between sorts (they run every time step).
#[derive(Default)]
pub(crate) struct SortScratch {
    a: Vec<u64>,
    b: Vec<u64>,
}

#[cfg(test)]
impl SortScratch {
    /// Bytes held (not part of `memory_bytes`, which counts buffers, as on the GPU).
    fn bytes(&self) -> usize {
        (self.a.capacity() + self.b.capacity()) * std::mem::size_of::<u64>()
    }
}

/// Sort `keys` stably by `key & key_mask(key_bits)`; `perm[k]` receives the original index of
/// the key now at `k`. `keys` and `perm` have the same length (below `u32::MAX`).
pub(crate) fn sort_by_key(keys: &mut [u32], perm: &mut [u32], key_bits: u32, scratch: &mut SortScratch) {
    debug_assert_eq!(keys.len(), perm.len());
    let n = keys.len().min(perm.len());
    let (keys, perm) = (&mut keys[..n], &mut perm[..n]);
    let mask = key_mask(key_bits);
    if n < SMALL {
        sort_small(keys, perm, mask);
        return;
    }
    // Already in order (a scene at rest): the identity. Unsorted input fails early.
    if keys
        .par_windows(2)
        .with_min_len(MIN_CHUNK)
        .all(|w| w[0] & mask <= w[1] & mask)
    {
        perm.par_iter_mut()
            .with_min_len(MIN_CHUNK)
            .enumerate()
            .for_each(|(i, p)| *p = i as u32);
        return;
    }
    // The bits in which the keys differ.
    let (or, and) = keys
        .par_iter()
        .with_min_len(MIN_CHUNK)
        .fold(|| (0u32, u32::MAX), |(o, a), &k| (o | k, a & k))
        .reduce(|| (0u32, u32::MAX), |(o1, a1), (o2, a2)| (o1 | o2, a1 & a2));
    let varying = (or ^ and) & mask;
    let lo = varying.trailing_zeros();
    let hi = 32 - varying.leading_zeros();

    let SortScratch { a, b } = scratch;
    a.resize(n, 0);
    b.resize(n, 0);
    a.par_iter_mut()
        .with_min_len(MIN_CHUNK)
        .zip(keys.par_iter())
        .enumerate()
        .for_each(|(i, (x, &k))| *x = (u64::from(k) << 32) | i as u64);
    let in_a = radix_passes(&mut a[..n], &mut b[..n], lo, hi);
    let sorted = if in_a { &a[..n] } else { &b[..n] };
    keys.par_iter_mut()
        .with_min_len(MIN_CHUNK)
        .zip(perm.par_iter_mut())
        .zip(sorted.par_iter())
        .for_each(|((k, p), &x)| {
            *k = (x >> 32) as u32;
            *p = x as u32;
        });
}

/// Sequential: a comparison sort of `(masked key, index)`, which is unique, so unstable
/// sorting gives the stable order.
fn sort_small(keys: &mut [u32], perm: &mut [u32], mask: u32) {
    let mut v: Vec<u64> = keys
        .iter()
        .enumerate()
        .map(|(i, &k)| (u64::from(k & mask) << 32) | i as u64)
        .collect();
    v.sort_unstable();
    let old = keys.to_vec();
    for ((k, p), &x) in keys.iter_mut().zip(perm.iter_mut()).zip(&v) {
        let idx = x as u32;
        *p = idx;
        *k = old[idx as usize];
    }
}

/// A raw pointer that rayon tasks may share; each task writes a disjoint set of indices.
#[derive(Clone, Copy)]
struct SharedOut(*mut u64);
// SAFETY: used only for writes to disjoint indices (see `radix_passes`).
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}
impl SharedOut {
    /// A method, so that closures capture the whole wrapper (not the raw field).
    fn ptr(self) -> *mut u64 {
        self.0
    }
}

/// Sort `a` stably by the key bits `lo..hi` of its high 32 bits, with `b` (same length)
/// as the other buffer. Returns whether the result is in `a` (else in `b`).
fn radix_passes(a: &mut [u64], b: &mut [u64], lo: u32, hi: u32) -> bool {
    let n = a.len();
    debug_assert_eq!(n, b.len());
    let width = hi.saturating_sub(lo);
    if width == 0 || n != b.len() {
        return true;
    }
    let passes = width.div_ceil(MAX_RADIX_BITS);
    let bits = width.div_ceil(passes);
    let threads = rayon::current_num_threads().max(1);
    let chunk = n.div_ceil(threads * 4).max(MIN_CHUNK);
    let (mut src, mut dst) = (a, b);
    let mut in_a = true;
    for pass in 0..passes {
        let first = lo + pass * bits;
        let pass_bits = bits.min(hi - first);
        let shift = 32 + first;
        let buckets = 1usize << pass_bits;
        let dmask = buckets - 1;
        let digit = move |x: u64| ((x >> shift) as usize) & dmask;
        // Per-chunk digit counts.
        let mut offsets: Vec<Vec<usize>> = src
            .par_chunks(chunk)
            .map(|c| {
                let mut h = vec![0usize; buckets];
                for &x in c {
                    h[digit(x)] += 1;
                }
                h
            })
            .collect();
        // Exclusive prefix over (digit, chunk): chunk c's elements of digit d go to
        // [offsets[c][d], offsets[c][d] + count).
        let mut running = 0usize;
        for d in 0..buckets {
            for off in offsets.iter_mut() {
                let count = off[d];
                off[d] = running;
                running += count;
            }
        }
        debug_assert_eq!(running, n);
        let out = SharedOut(dst.as_mut_ptr());
        src.par_chunks(chunk).zip(offsets.par_iter_mut()).for_each(|(c, off)| {
            let dst = out.ptr();
            for &x in c {
                let d = digit(x);
                // SAFETY: the ranges of all (chunk, digit) pairs are disjoint and cover
                // 0..n exactly; each index is written once, and `dst` has length n and
                // is not otherwise accessed during the scatter.
                unsafe { dst.add(off[d]).write(x) };
                off[d] += 1;
            }
        });
        std::mem::swap(&mut src, &mut dst);
        in_a = !in_a;
    }
    in_a
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(keys: &[u32], key_bits: u32) -> (Vec<u32>, Vec<u32>) {
        let mask = key_mask(key_bits);
        let mut idx: Vec<u32> = (0..keys.len() as u32).collect();
        idx.sort_by_key(|&i| keys[i as usize] & mask);
        (idx.iter().map(|&i| keys[i as usize]).collect(), idx)
    }

    fn lcg(n: usize, seed: u64) -> Vec<u32> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (s >> 32) as u32
            })
            .collect()
    }

    #[test]
    fn radix_matches_stable_sort() {
        for &n in &[0usize, 1, 5, SMALL - 1, SMALL, 3 * SMALL + 7, 100_000] {
            for &bits in &[0u32, 1, 7, 8, 9, 16, 24, 31, 32] {
                let keys = lcg(n, n as u64 + u64::from(bits));
                let (want_k, want_p) = reference(&keys, bits);
                let mut k = keys.clone();
                let mut p = vec![0; n];
                sort_by_key(&mut k, &mut p, bits, &mut SortScratch::default());
                assert_eq!(k, want_k, "keys n={n} bits={bits}");
                assert_eq!(p, want_p, "perm n={n} bits={bits}");
            }
        }
    }

    #[test]
    fn only_varying_bits_are_sorted_and_scratch_is_reused() {
        let mut scratch = SortScratch::default();
        for (n, pattern, bits) in [
            // Middle bits vary, the high bits are constant: one 8-bit pass at bit 12.
            (50_000usize, 0x000F_F000u32, 32u32),
            // Low and high bits vary: the full width.
            (20_000, 0xF000_000F, 32),
            // Bits above key_bits vary but are ignored.
            (70_000, 0xFFFF_0FF0, 16),
            // A single varying bit.
            (9_000, 0x0000_0100, 32),
        ] {
            let keys: Vec<u32> = lcg(n, u64::from(pattern))
                .iter()
                .map(|&k| (k & pattern) | 0x0A00_0000)
                .collect();
            let (want_k, want_p) = reference(&keys, bits);
            let mut k = keys.clone();
            let mut p = vec![0; n];
            sort_by_key(&mut k, &mut p, bits, &mut scratch);
            assert_eq!(k, want_k, "pattern {pattern:#x}");
            assert_eq!(p, want_p, "pattern {pattern:#x}");
        }
        assert!(scratch.bytes() >= 70_000 * 16);
    }

    #[test]
    fn sorted_under_the_mask_is_the_identity() {
        // Ordered in the low 12 bits, disordered above them.
        let n = 30_000;
        let noise = lcg(n, 4);
        let keys: Vec<u32> = (0..n as u32).map(|i| (i / 8) | (noise[i as usize] << 12)).collect();
        let mut k = keys.clone();
        let mut p = vec![7; n];
        sort_by_key(&mut k, &mut p, 12, &mut SortScratch::default());
        assert_eq!(k, keys);
        assert_eq!(p, (0..n as u32).collect::<Vec<_>>());
        // The same keys under all 32 bits are not in order.
        let (want_k, want_p) = reference(&keys, 32);
        sort_by_key(&mut k, &mut p, 32, &mut SortScratch::default());
        assert_eq!(k, want_k);
        assert_eq!(p, want_p);
    }

    fn time<F: FnMut()>(reps: u32, mut f: F) -> f64 {
        let mut best = f64::MAX;
        for _ in 0..reps {
            let t = std::time::Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64());
        }
        best * 1e3
    }

    /// Compares sort strategies (best of 10):
    /// `cargo test --release -p adasph-backends sort_strategy -- --ignored --nocapture`.
    #[test]
    #[ignore = "a timing comparison of sort strategies, run by hand with -- --ignored --nocapture"]
    fn sort_strategy_timing() {
        let n = 1_000_000;
        let mut nearly: Vec<u32> = lcg(n, 2).iter().map(|k| k >> 2).collect();
        nearly.sort_unstable();
        for (k, r) in lcg(n / 50, 5).iter().enumerate() {
            nearly[(*r as usize) % n] = lcg(1, k as u64)[0] >> 2;
        }
        for (name, keys) in [
            ("random 32-bit", lcg(n, 1)),
            ("30-bit", lcg(n, 2).iter().map(|k| k >> 2).collect()),
            ("nearly sorted 30-bit", nearly),
            ("few distinct", lcg(n, 3).iter().map(|k| k % 64).collect()),
        ] {
            let mut scratch = SortScratch::default();
            let full = time(10, || {
                let mut k = keys.clone();
                let mut p = vec![0; n];
                sort_by_key(&mut k, &mut p, 32, &mut scratch);
                std::hint::black_box(&k);
            });
            let mut k = keys.clone();
            let mut p = vec![0; n];
            let in_place = time(10, || {
                k.copy_from_slice(&keys);
                sort_by_key(&mut k, &mut p, 32, &mut scratch);
                std::hint::black_box(&k);
            });
            let unstable = time(10, || {
                let mut v: Vec<u64> = keys
                    .par_iter()
                    .enumerate()
                    .map(|(i, &k)| (u64::from(k) << 32) | i as u64)
                    .collect();
                v.par_sort_unstable();
                std::hint::black_box(&v);
            });
            let stable = time(10, || {
                let mut v: Vec<(u32, u32)> = keys.par_iter().enumerate().map(|(i, &k)| (k, i as u32)).collect();
                v.par_sort_by_key(|p| p.0);
                std::hint::black_box(&v);
            });
            println!(
                "sort 1M {name}: sort_by_key {in_place:.2} ms (with key copy, {full:.2} ms with \
                 fresh buffers), par_sort_unstable(u64) {unstable:.2} ms, \
                 par_sort_by_key(stable pairs) {stable:.2} ms"
            );
        }
    }
}
