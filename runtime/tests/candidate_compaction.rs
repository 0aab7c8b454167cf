//! The AVX2 and AVX-512 candidate loops (`candidate_compaction::append_within`) against the loop it
//! replaces, written out here: the same final slot and the same list memory, to the bit, for
//! ranges of every length up to three groups of 16, with room to spare, with the spill slot
//! reached inside a group, with a list shorter than the spill slot, and with the last
//! candidate accepted or rejected.

use adasph_runtime::candidate_compaction::append_within;
use adasph_runtime::cpu_launch::{KernelCopy, ScatterU32, as_atomic_u32};
use adasph_runtime::svec::SVec;

/// A small deterministic generator (xorshift), uniform in [0, 1).
struct Uniform(u64);
impl Uniform {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// The loop of `neighbor_pass`'s rows pass, as the DSL states it.
fn written_loop(
    x: &[SVec<f32, 3>],
    xi: SVec<f32, 3>,
    bound: f32,
    range: (u32, u32),
    mut slot: u32,
    spill: u32,
    list: &mut [u32],
) -> u32 {
    for j in range.0..range.1 {
        let r = xi - x[j as usize];
        let at = slot.min(spill) as usize;
        if at < list.len() {
            list[at] = j;
        }
        slot += (r.dot(r) < bound) as u32;
    }
    slot
}

fn points(n: usize, seed: u64) -> Vec<SVec<f32, 3>> {
    let mut u = Uniform(seed);
    (0..n).map(|_| SVec([u.next(), u.next(), u.next()])).collect()
}

#[test]
fn vector_loops_leave_the_written_loops_memory() {
    for copy in vector_copies() {
        leaves_the_written_loops_memory(copy);
    }
}

/// The copies with a vector loop (AVX2, AVX-512) this CPU runs.
fn vector_copies() -> Vec<KernelCopy> {
    let copies: Vec<KernelCopy> = [KernelCopy::X86_64V3, KernelCopy::X86_64V4]
        .into_iter()
        .filter(|c| c.runs_here())
        .collect();
    for copy in [KernelCopy::X86_64V3, KernelCopy::X86_64V4] {
        if !copies.contains(&copy) {
            eprintln!("skipped for {}: this CPU lacks its features", copy.name());
        }
    }
    copies
}

fn leaves_the_written_loops_memory(copy: KernelCopy) {
    let x = points(200, 0x9e37_79b9_7f4a_7c15);
    let mut u = Uniform(12345);
    let mut cases = 0;
    let (mut full_rows, mut last_rejected, mut last_accepted) = (0, 0, 0);
    for len in 0..=48u32 {
        for trial in 0..12 {
            let start = (u.next() * 150.0) as u32;
            let end = start + len;
            let xi = SVec([u.next(), u.next(), u.next()]);
            // Bounds from none to all of the candidates inside.
            let bound = [0.0, 0.05, 0.15, 0.4, 3.1][(trial + len as usize) % 5];
            let slot = 7;
            // Room for all, the spill slot inside the range, or a list ending before it.
            let (spill, list_len) = match trial % 4 {
                0 | 1 => (slot + len + 1, slot as usize + len as usize + 8),
                2 => (slot + len / 3, slot as usize + len as usize + 8),
                _ => (slot + len, slot as usize + len as usize / 2),
            };
            let mut expected = vec![u32::MAX; list_len];
            let expected_slot = written_loop(&x, xi, bound, (start, end), slot, spill, &mut expected);
            let mut got = vec![u32::MAX; list_len];
            let got_slot = {
                let atomics = ScatterU32(as_atomic_u32(&mut got));
                // SAFETY: the CPU has the copy's features (`vector_copies`).
                unsafe { append_within(copy, &x, xi, bound, (start, end), slot, spill, &atomics) }
            };
            let name = copy.name();
            assert_eq!(
                got_slot,
                Some(expected_slot),
                "{name}: final slot, len {len}, trial {trial}"
            );
            assert_eq!(got, expected, "{name}: list memory, len {len}, trial {trial}");
            cases += 1;
            if expected_slot > slot && expected_slot - slot == len && len > 0 {
                last_accepted += 1;
            }
            if len > 0 && {
                let r = xi - x[end as usize - 1];
                r.dot(r) >= bound
            } {
                last_rejected += 1;
            }
            if expected_slot > spill {
                full_rows += 1;
            }
        }
    }
    // The cases cover what they claim to.
    assert_eq!(cases, 49 * 12);
    assert!(full_rows > 20, "only {full_rows} ranges overflowed their row");
    assert!(
        last_rejected > 100 && last_accepted > 20,
        "{last_rejected} / {last_accepted}"
    );
}

#[test]
fn other_copies_scalars_and_ranges_run_the_loop_as_written() {
    // SAFETY (every call below): each returns before any vector instruction, on any CPU.
    let x = points(40, 7);
    let mut storage = vec![0u32; 64];
    let list = ScatterU32(as_atomic_u32(&mut storage));
    let xi = x[3];
    assert_eq!(
        unsafe { append_within(KernelCopy::Baseline, &x, xi, 0.1, (0, 40), 0, 63, &list) },
        None
    );
    for copy in [KernelCopy::X86_64V3, KernelCopy::X86_64V4] {
        // Past the array: the caller's checked loop reports it.
        assert_eq!(unsafe { append_within(copy, &x, xi, 0.1, (0, 41), 0, 63, &list) }, None);
        let x64: Vec<SVec<f64, 3>> = x.iter().map(|p| SVec(p.0.map(f64::from))).collect();
        assert_eq!(
            unsafe { append_within(copy, &x64, x64[3], 0.1, (0, 40), 0, 63, &list) },
            None
        );
        let x2: Vec<SVec<f32, 2>> = x.iter().map(|p| SVec([p.0[0], p.0[1]])).collect();
        assert_eq!(
            unsafe { append_within(copy, &x2, x2[3], 0.1, (0, 40), 0, 63, &list) },
            None
        );
    }
}

#[test]
fn candidates_at_exactly_the_bound_are_rejected_as_written() {
    for copy in vector_copies() {
        rejects_the_bound_as_written(copy);
    }
}

fn rejects_the_bound_as_written(copy: KernelCopy) {
    // A lattice of spacing 1/8 (exact in f32): from a lattice point, the six nearest lie at
    // squared distance exactly 1/64 and the twelve next at exactly 2/64.
    let x: Vec<SVec<f32, 3>> = (0..216)
        .map(|k| {
            SVec([
                (k % 6) as f32 * 0.125,
                ((k / 6) % 6) as f32 * 0.125,
                (k / 36) as f32 * 0.125,
            ])
        })
        .collect();
    let xi = SVec([0.25f32, 0.25, 0.25]);
    for (bound, inside) in [(1.0f32 / 64.0, 1), (2.0 / 64.0, 7), (2.0 / 64.0 + 1e-6, 19)] {
        let mut expected = vec![u32::MAX; 300];
        let expected_slot = written_loop(&x, xi, bound, (0, 216), 0, 299, &mut expected);
        assert_eq!(expected_slot, inside, "lattice points strictly inside {bound}");
        let mut got = vec![u32::MAX; 300];
        let got_slot = {
            let atomics = ScatterU32(as_atomic_u32(&mut got));
            // SAFETY: the CPU has the copy's features (`vector_copies`).
            unsafe { append_within(copy, &x, xi, bound, (0, 216), 0, 299, &atomics) }
        };
        assert_eq!(got_slot, Some(expected_slot));
        assert_eq!(got, expected);
    }
}
