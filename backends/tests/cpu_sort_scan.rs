//! CPU backend: `sort_by_key` against std's stable sort and `exclusive_scan` against a
//! sequential sum, on every CPU backend, plus their errors and a timing print for 1M keys.

use adasph_backends::create_backend;
use adasph_runtime::{Backend, BackendError, BackendSelector, BufferId, ElemType, HostData};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

const CPU_SELECTORS: [(BackendSelector, u32); 4] = [
    (BackendSelector::Cpu, 2),
    (BackendSelector::Cpu, 3),
    (BackendSelector::CpuF64, 2),
    (BackendSelector::CpuF64, 3),
];

const SIZES: [usize; 11] = [0, 1, 2, 3, 255, 256, 257, 1000, 4097, 65537, 1_000_000];

fn backends() -> Vec<Box<dyn Backend>> {
    CPU_SELECTORS
        .iter()
        .map(|&(sel, dim)| create_backend(sel, dim).expect("CPU backend"))
        .collect()
}

fn mask(key_bits: u32) -> u32 {
    if key_bits >= 32 { u32::MAX } else { (1 << key_bits) - 1 }
}

/// The reference: std's stable sort of the indices by masked key.
fn reference_sort(keys: &[u32], key_bits: u32) -> (Vec<u32>, Vec<u32>) {
    let m = mask(key_bits);
    let mut pairs: Vec<(u32, u32)> = keys.iter().enumerate().map(|(i, &k)| (k & m, i as u32)).collect();
    pairs.sort_by_key(|&(k, _)| k);
    let perm: Vec<u32> = pairs.iter().map(|&(_, i)| i).collect();
    let sorted = perm.iter().map(|&i| keys[i as usize]).collect();
    (sorted, perm)
}

fn u32s(b: &mut dyn Backend, id: BufferId) -> Vec<u32> {
    match b.download(id).unwrap() {
        HostData::U32(v) => v,
        other => panic!("not a u32 buffer: {:?}", other.elem_type()),
    }
}

/// Key sets: uniformly random; many duplicates that differ only in high bits (so that
/// `key_bits` < 32 sees equal keys whose full values differ); and few distinct values.
fn key_sets(rng: &mut SmallRng, n: usize) -> Vec<(&'static str, Vec<u32>)> {
    vec![
        ("random", (0..n).map(|_| rng.random()).collect()),
        (
            "duplicates, noisy high bits",
            (0..n)
                .map(|_| rng.random_range(0..13u32) | (rng.random::<u32>() << 29) | (rng.random_range(0..3u32) << 8))
                .collect(),
        ),
        (
            "few distinct",
            (0..n).map(|_| rng.random_range(0..5u32) * 0x0101_0101).collect(),
        ),
    ]
}

#[test]
fn sort_by_key_matches_std_stable_sort() {
    let mut rng = SmallRng::seed_from_u64(10);
    let mut backends = backends();
    for n in SIZES {
        for (what, keys) in key_sets(&mut rng, n) {
            for key_bits in [32u32, 30, 8] {
                let (want_keys, want_perm) = reference_sort(&keys, key_bits);
                for b in backends.iter_mut() {
                    let b = b.as_mut();
                    // Buffers longer than n: the tail must stay untouched.
                    let k = b.alloc(ElemType::U32, n + 3).unwrap();
                    let p = b.alloc(ElemType::U32, n + 3).unwrap();
                    let mut data = keys.clone();
                    data.extend([7, 5, 3]);
                    b.upload(k, &HostData::U32(data)).unwrap();
                    b.upload(p, &HostData::U32(vec![u32::MAX; n + 3])).unwrap();
                    b.sort_by_key(k, p, n, key_bits).unwrap();
                    let got_k = u32s(b, k);
                    let got_p = u32s(b, p);
                    let ctx = format!("{} n={n} {what} key_bits={key_bits}", b.device_name());
                    assert_eq!(&got_k[..n], &want_keys[..], "keys, {ctx}");
                    assert_eq!(&got_p[..n], &want_perm[..], "perm, {ctx}");
                    assert_eq!(&got_k[n..], &[7, 5, 3], "keys tail, {ctx}");
                    assert_eq!(&got_p[n..], &[u32::MAX; 3], "perm tail, {ctx}");
                    b.free(k);
                    b.free(p);
                }
            }
        }
    }
}

#[test]
fn sort_by_key_sorted_and_reversed_inputs() {
    let mut backends = backends();
    for n in [5000usize, 300_000] {
        let sorted: Vec<u32> = (0..n as u32).map(|k| k * 4).collect();
        let reversed: Vec<u32> = sorted.iter().rev().copied().collect();
        for (what, keys) in [("sorted", sorted), ("reversed", reversed)] {
            for key_bits in [32u32, 20, 0] {
                let (want_keys, want_perm) = reference_sort(&keys, key_bits);
                for b in backends.iter_mut() {
                    let b = b.as_mut();
                    let k = b.alloc(ElemType::U32, n).unwrap();
                    let p = b.alloc(ElemType::U32, n).unwrap();
                    b.upload(k, &HostData::U32(keys.clone())).unwrap();
                    b.sort_by_key(k, p, n, key_bits).unwrap();
                    assert_eq!(u32s(b, k), want_keys, "{what} n={n} key_bits={key_bits}");
                    assert_eq!(u32s(b, p), want_perm, "{what} n={n} key_bits={key_bits}");
                    b.free(k);
                    b.free(p);
                }
            }
        }
    }
}

#[test]
fn sort_by_key_errors() {
    for mut b in backends() {
        let k = b.alloc(ElemType::U32, 10).unwrap();
        let p = b.alloc(ElemType::U32, 10).unwrap();
        let short = b.alloc(ElemType::U32, 9).unwrap();
        let r = b.alloc(ElemType::Real, 10).unwrap();
        let keys: Vec<u32> = (0..10).rev().collect();
        b.upload(k, &HostData::U32(keys.clone())).unwrap();
        assert!(matches!(
            b.sort_by_key(k, p, 11, 32),
            Err(BackendError::LengthMismatch { .. })
        ));
        assert_eq!(
            b.sort_by_key(k, short, 10, 32),
            Err(BackendError::LengthMismatch {
                buffer: short,
                have: 9,
                want: 10
            })
        );
        assert!(matches!(
            b.sort_by_key(r, p, 10, 32),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert!(matches!(
            b.sort_by_key(k, r, 10, 32),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert!(matches!(b.sort_by_key(k, k, 10, 32), Err(BackendError::Unsupported(_))));
        b.free(short);
        assert_eq!(b.sort_by_key(k, short, 5, 32), Err(BackendError::UnknownBuffer(short)));
        // Nothing was sorted by the failed calls.
        assert_eq!(u32s(b.as_mut(), k), keys);
        // More than 32 key bits count as 32 (as on the GPU).
        b.sort_by_key(k, p, 10, 40).unwrap();
        assert_eq!(u32s(b.as_mut(), k), (0..10).collect::<Vec<u32>>());
        assert_eq!(u32s(b.as_mut(), p), keys);
    }
}

fn reference_scan(input: &[u32]) -> (Vec<u32>, u32) {
    let mut acc = 0u32;
    let out = input
        .iter()
        .map(|&x| {
            let o = acc;
            acc = acc.wrapping_add(x);
            o
        })
        .collect();
    (out, acc)
}

#[test]
fn exclusive_scan_matches_sequential_sum() {
    let mut rng = SmallRng::seed_from_u64(11);
    let mut backends = backends();
    for n in [0usize, 1, 2, 3, 255, 1000, 65_535, 65_536, 65_537, 1_000_000, 3_000_001] {
        let inputs: [(&str, Vec<u32>); 2] = [
            ("small", (0..n).map(|_| rng.random_range(0..40)).collect()),
            // Large values: the sum wraps around.
            (
                "wrapping",
                (0..n).map(|_| rng.random_range(u32::MAX / 2..=u32::MAX)).collect(),
            ),
        ];
        for (what, input) in inputs {
            let (want, total) = reference_scan(&input);
            for b in backends.iter_mut() {
                let b = b.as_mut();
                let ctx = format!("{} n={n} {what}", b.device_name());
                let i = b.alloc(ElemType::U32, n).unwrap();
                b.upload(i, &HostData::U32(input.clone())).unwrap();

                // Output of exactly n: nothing past n.
                let o = b.alloc(ElemType::U32, n).unwrap();
                assert_eq!(b.exclusive_scan(i, o, n).unwrap(), total, "{ctx}");
                assert_eq!(u32s(b, o), want, "{ctx}");

                // Output of n + 3: the total at n, the rest untouched.
                let o3 = b.alloc(ElemType::U32, n + 3).unwrap();
                b.upload(o3, &HostData::U32(vec![9; n + 3])).unwrap();
                assert_eq!(b.exclusive_scan(i, o3, n).unwrap(), total, "{ctx}");
                let got = u32s(b, o3);
                assert_eq!(&got[..n], &want[..], "{ctx}");
                assert_eq!(&got[n..], &[total, 9, 9], "{ctx}");
                // The input is unchanged.
                assert_eq!(u32s(b, i), input, "{ctx}");

                // In place, with room for the total.
                let ip = b.alloc(ElemType::U32, n + 1).unwrap();
                let mut data = input.clone();
                data.push(12345);
                b.upload(ip, &HostData::U32(data)).unwrap();
                assert_eq!(b.exclusive_scan(ip, ip, n).unwrap(), total, "{ctx}");
                let got = u32s(b, ip);
                assert_eq!(&got[..n], &want[..], "in place, {ctx}");
                assert_eq!(got[n], total, "in place, {ctx}");

                // In place, exactly n.
                b.upload(i, &HostData::U32(input.clone())).unwrap();
                assert_eq!(b.exclusive_scan(i, i, n).unwrap(), total, "{ctx}");
                assert_eq!(u32s(b, i), want, "in place, {ctx}");
                for id in [i, o, o3, ip] {
                    b.free(id);
                }
            }
        }
    }
}

#[test]
fn exclusive_scan_of_a_prefix() {
    for mut b in backends() {
        let input: Vec<u32> = (1..=100).collect();
        let i = b.alloc(ElemType::U32, 100).unwrap();
        let o = b.alloc(ElemType::U32, 100).unwrap();
        b.upload(i, &HostData::U32(input)).unwrap();
        // n = 10 < len: the total (1 + .. + 10) lands at output[10].
        assert_eq!(b.exclusive_scan(i, o, 10).unwrap(), 55);
        let got = u32s(b.as_mut(), o);
        assert_eq!(&got[..11], &[0, 1, 3, 6, 10, 15, 21, 28, 36, 45, 55]);
        assert!(got[11..].iter().all(|&x| x == 0));
    }
}

#[test]
fn exclusive_scan_errors() {
    for mut b in backends() {
        let i = b.alloc(ElemType::U32, 10).unwrap();
        let o = b.alloc(ElemType::U32, 9).unwrap();
        let r = b.alloc(ElemType::Real, 10).unwrap();
        assert_eq!(
            b.exclusive_scan(i, o, 10),
            Err(BackendError::LengthMismatch {
                buffer: o,
                have: 9,
                want: 10
            })
        );
        assert!(matches!(
            b.exclusive_scan(i, i, 11),
            Err(BackendError::LengthMismatch { .. })
        ));
        assert!(matches!(
            b.exclusive_scan(r, i, 5),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert!(matches!(
            b.exclusive_scan(i, r, 5),
            Err(BackendError::TypeMismatch { .. })
        ));
        b.free(o);
        assert_eq!(b.exclusive_scan(i, o, 5), Err(BackendError::UnknownBuffer(o)));
    }
}

/// Times for 1M keys, printed (`--nocapture`), never asserted.
#[test]
fn timing_sort_and_scan_1m() {
    const N: usize = 1_000_000;
    const REPS: u32 = 10;
    let mut rng = SmallRng::seed_from_u64(12);
    let random: Vec<u32> = (0..N).map(|_| rng.random()).collect();
    let morton30: Vec<u32> = (0..N).map(|_| rng.random::<u32>() >> 2).collect();
    // A step later: sorted codes of which 2% changed.
    let mut nearly = morton30.clone();
    nearly.sort_unstable();
    for _ in 0..N / 50 {
        let k = rng.random_range(0..N);
        nearly[k] = rng.random::<u32>() >> 2;
    }
    let counts: Vec<u32> = (0..N).map(|_| rng.random_range(0..64)).collect();
    for sel in [BackendSelector::Cpu, BackendSelector::CpuF64] {
        let mut b = create_backend(sel, 3).unwrap();
        let k = b.alloc(ElemType::U32, N).unwrap();
        let p = b.alloc(ElemType::U32, N).unwrap();
        for (what, keys, bits) in [
            ("random keys, 32 bits", &random, 32),
            ("random keys, 30 bits", &morton30, 30),
            ("nearly sorted, 30 bits", &nearly, 30),
        ] {
            let mut best = f64::MAX;
            let mut total = 0.0;
            for _ in 0..REPS {
                b.upload(k, &HostData::U32(keys.clone())).unwrap();
                let t = Instant::now();
                b.sort_by_key(k, p, N, bits).unwrap();
                let s = t.elapsed().as_secs_f64();
                best = best.min(s);
                total += s;
            }
            println!(
                "{}: sort_by_key 1M {what}: best {:.2} ms, mean {:.2} ms",
                b.device_name(),
                best * 1e3,
                total / f64::from(REPS) * 1e3
            );
        }
        let i = b.alloc(ElemType::U32, N).unwrap();
        let o = b.alloc(ElemType::U32, N + 1).unwrap();
        b.upload(i, &HostData::U32(counts.clone())).unwrap();
        let mut best = f64::MAX;
        let mut total = 0.0;
        for _ in 0..REPS {
            let t = Instant::now();
            b.exclusive_scan(i, o, N).unwrap();
            let s = t.elapsed().as_secs_f64();
            best = best.min(s);
            total += s;
        }
        println!(
            "{}: exclusive_scan 1M: best {:.3} ms, mean {:.3} ms",
            b.device_name(),
            best * 1e3,
            total / f64::from(REPS) * 1e3
        );
    }
}
