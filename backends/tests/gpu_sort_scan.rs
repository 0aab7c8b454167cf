//! GPU radix sort and exclusive scan against CPU references: a stable sort of
//! `(key & mask, index)` and a wrapping prefix sum, for sizes around the block sizes and up
//! to 1,000,000, keys with and without many duplicates, `key_bits` 32, 30 and 8.

use adasph_backends::test_backend;
use adasph_runtime::{Backend, BackendError, BackendSelector, BufferId, ElemType, HostData};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

const SIZES: [usize; 14] = [0, 1, 2, 3, 63, 64, 65, 255, 256, 257, 1000, 4097, 65537, 1_000_000];

fn gpu() -> Option<Box<dyn Backend>> {
    test_backend(BackendSelector::Gpu, 3)
}

fn mask(key_bits: u32) -> u32 {
    if key_bits >= 32 {
        u32::MAX
    } else {
        (1u32 << key_bits) - 1
    }
}

/// The CPU reference: std's stable sort of the indices by the masked key.
fn reference_sort(keys: &[u32], key_bits: u32) -> (Vec<u32>, Vec<u32>) {
    let m = mask(key_bits);
    let mut perm: Vec<u32> = (0..keys.len() as u32).collect();
    perm.sort_by_key(|&i| keys[i as usize] & m);
    (perm.iter().map(|&i| keys[i as usize]).collect(), perm)
}

fn upload_u32(b: &mut dyn Backend, data: Vec<u32>) -> BufferId {
    let id = b.alloc(ElemType::U32, data.len()).unwrap();
    b.upload(id, &HostData::U32(data)).unwrap();
    id
}

fn download_u32(b: &mut dyn Backend, id: BufferId) -> Vec<u32> {
    match b.download(id).unwrap() {
        HostData::U32(v) => v,
        other => panic!("a u32 buffer downloaded as {:?}", other.elem_type()),
    }
}

/// Sort `keys` on the GPU (buffers one element longer than `n`, to check that nothing past
/// `n` is touched) and compare with the reference exactly.
fn check_sort(b: &mut dyn Backend, keys: &[u32], key_bits: u32, what: &str) {
    let n = keys.len();
    let mut kdata = keys.to_vec();
    kdata.push(0xabcd_ef01);
    let k = upload_u32(b, kdata);
    let p = upload_u32(b, vec![0x5555_5555; n + 1]);
    b.sort_by_key(k, p, n, key_bits).unwrap();
    let (want_keys, want_perm) = reference_sort(keys, key_bits);
    let got_keys = download_u32(b, k);
    let got_perm = download_u32(b, p);
    assert_eq!(got_keys[n], 0xabcd_ef01, "{what}: key past n changed");
    assert_eq!(got_perm[n], 0x5555_5555, "{what}: perm past n changed");
    if got_perm[..n] != want_perm[..] {
        let first = (0..n).find(|&i| got_perm[i] != want_perm[i]).unwrap_or(0);
        panic!(
            "{what}: perm differs first at {first}: got {} want {}",
            got_perm[first], want_perm[first]
        );
    }
    assert!(got_keys[..n] == want_keys[..], "{what}: keys differ");
    b.free(k);
    b.free(p);
}

#[test]
fn gpu_sort_by_key_random_and_duplicate_keys() {
    let Some(mut b) = gpu() else { return };
    let mut rng = SmallRng::seed_from_u64(42);
    for key_bits in [32u32, 30, 8] {
        let m = mask(key_bits);
        for n in SIZES {
            let random: Vec<u32> = (0..n).map(|_| rng.random::<u32>() & m).collect();
            check_sort(b.as_mut(), &random, key_bits, &format!("random n={n} bits={key_bits}"));
            let dups: Vec<u32> = (0..n).map(|_| rng.random_range(0..7u32) * (m / 7)).collect();
            check_sort(
                b.as_mut(),
                &dups,
                key_bits,
                &format!("duplicates n={n} bits={key_bits}"),
            );
        }
    }
}

#[test]
fn gpu_sort_special_orders() {
    let Some(mut b) = gpu() else { return };
    let n = 5000u32;
    // Already sorted, reversed, all equal, and Morton-like codes with a 21-bit range.
    let cases: Vec<(Vec<u32>, u32, &str)> = vec![
        ((0..n).collect(), 32, "sorted"),
        ((0..n).rev().collect(), 32, "reversed"),
        (vec![17; n as usize], 32, "all equal"),
        (
            (0..n).map(|i| i.wrapping_mul(2_654_435_761) >> 11).collect(),
            21,
            "hashed 21-bit",
        ),
        ((0..n).map(|i| i % 3).collect(), 2, "2-bit keys"),
        ((0..n).map(|i| i % 2).collect(), 1, "1-bit keys"),
        ((0..n).map(|i| i.wrapping_mul(0x9e37_79b9)).collect(), 32, "full range"),
    ];
    for (keys, bits, what) in cases {
        check_sort(b.as_mut(), &keys, bits, what);
    }
}

#[test]
fn gpu_sort_ignores_bits_above_key_bits() {
    let Some(mut b) = gpu() else { return };
    let mut rng = SmallRng::seed_from_u64(9);
    // Bits at and above key_bits are ignored for ordering but kept in the keys.
    for (n, bits) in [(3000usize, 8u32), (1000, 5), (70_000, 12)] {
        let keys: Vec<u32> = (0..n).map(|_| rng.random()).collect();
        check_sort(b.as_mut(), &keys, bits, &format!("high bits set, key_bits {bits}"));
    }
}

#[test]
fn gpu_sort_with_zero_key_bits_is_the_identity() {
    let Some(mut b) = gpu() else { return };
    let keys: Vec<u32> = (0..300).map(|i| 1000 - i).collect();
    check_sort(b.as_mut(), &keys, 0, "key_bits 0");
}

#[test]
fn gpu_sort_a_prefix_of_longer_buffers() {
    let Some(mut b) = gpu() else { return };
    let mut rng = SmallRng::seed_from_u64(3);
    let len = 2000;
    let n = 1500;
    let keys: Vec<u32> = (0..len).map(|_| rng.random_range(0..1000)).collect();
    let k = upload_u32(b.as_mut(), keys.clone());
    let p = upload_u32(b.as_mut(), vec![7; len]);
    b.sort_by_key(k, p, n, 10).unwrap();
    let (wk, wp) = reference_sort(&keys[..n], 10);
    let gk = download_u32(b.as_mut(), k);
    let gp = download_u32(b.as_mut(), p);
    assert_eq!(&gk[..n], &wk[..]);
    assert_eq!(&gp[..n], &wp[..]);
    assert_eq!(&gk[n..], &keys[n..]);
    assert!(gp[n..].iter().all(|&x| x == 7));
}

fn check_scan(b: &mut dyn Backend, input: &[u32], extra: usize, what: &str) {
    let n = input.len();
    let i = upload_u32(b, input.to_vec());
    let o = upload_u32(b, vec![0xffff_fff0; n + extra]);
    let total = b.exclusive_scan(i, o, n).unwrap();
    let mut want = Vec::with_capacity(n + 1);
    let mut acc = 0u32;
    for &x in input {
        want.push(acc);
        acc = acc.wrapping_add(x);
    }
    assert_eq!(total, acc, "{what}: total");
    let got = download_u32(b, o);
    if got[..n] != want[..] {
        let first = (0..n).find(|&k| got[k] != want[k]).unwrap_or(0);
        panic!(
            "{what}: differs first at {first}: got {} want {}",
            got[first], want[first]
        );
    }
    if extra > 0 {
        assert_eq!(got[n], acc, "{what}: output[n]");
        assert!(
            got[n + 1..].iter().all(|&x| x == 0xffff_fff0),
            "{what}: past n + 1 changed"
        );
    }
    assert_eq!(download_u32(b, i), input, "{what}: input changed");
    b.free(i);
    b.free(o);
}

#[test]
fn gpu_exclusive_scan_against_cpu() {
    let Some(mut b) = gpu() else { return };
    let mut rng = SmallRng::seed_from_u64(7);
    for n in SIZES {
        let small: Vec<u32> = (0..n).map(|_| rng.random_range(0..100)).collect();
        check_scan(b.as_mut(), &small, 1, &format!("small values n={n}"));
        check_scan(b.as_mut(), &small, 0, &format!("no room for the total n={n}"));
        // Large values: the sum wraps around (u32 wrapping addition).
        let large: Vec<u32> = (0..n).map(|_| rng.random()).collect();
        check_scan(b.as_mut(), &large, 3, &format!("wrapping n={n}"));
    }
}

#[test]
fn gpu_exclusive_scan_in_place_and_of_a_prefix() {
    let Some(mut b) = gpu() else { return };
    let mut rng = SmallRng::seed_from_u64(8);
    for n in [1usize, 1000, 300_000] {
        let data: Vec<u32> = (0..n + 1).map(|_| rng.random_range(0..10)).collect();
        let id = upload_u32(b.as_mut(), data.clone());
        let total = b.exclusive_scan(id, id, n).unwrap();
        let got = download_u32(b.as_mut(), id);
        let mut acc = 0u32;
        for k in 0..n {
            assert_eq!(got[k], acc, "in place n={n} at {k}");
            acc += data[k];
        }
        assert_eq!(total, acc);
        assert_eq!(got[n], acc);
        b.free(id);
    }
}

#[test]
fn gpu_sort_and_scan_errors() {
    let Some(mut b) = gpu() else { return };
    let k = b.alloc(ElemType::U32, 10).unwrap();
    let p = b.alloc(ElemType::U32, 10).unwrap();
    let r = b.alloc(ElemType::Real, 10).unwrap();
    let short = b.alloc(ElemType::U32, 5).unwrap();
    assert!(matches!(
        b.sort_by_key(r, p, 10, 32),
        Err(BackendError::TypeMismatch { .. })
    ));
    assert!(matches!(
        b.sort_by_key(k, r, 10, 32),
        Err(BackendError::TypeMismatch { .. })
    ));
    assert!(matches!(
        b.sort_by_key(k, short, 10, 32),
        Err(BackendError::LengthMismatch { .. })
    ));
    assert!(matches!(
        b.sort_by_key(k, p, 11, 32),
        Err(BackendError::LengthMismatch { .. })
    ));
    assert!(b.sort_by_key(k, k, 10, 32).is_err());
    assert!(matches!(
        b.exclusive_scan(r, k, 10),
        Err(BackendError::TypeMismatch { .. })
    ));
    assert!(matches!(
        b.exclusive_scan(k, short, 10),
        Err(BackendError::LengthMismatch { .. })
    ));
    assert!(matches!(
        b.exclusive_scan(k, p, 11),
        Err(BackendError::LengthMismatch { .. })
    ));
    assert_eq!(
        b.exclusive_scan(BufferId(999), p, 1),
        Err(BackendError::UnknownBuffer(BufferId(999)))
    );
    // The device is still usable.
    b.upload(k, &HostData::U32((0..10).rev().collect())).unwrap();
    b.sort_by_key(k, p, 10, 4).unwrap();
    assert_eq!(download_u32(b.as_mut(), k), (0..10).collect::<Vec<u32>>());
    assert_eq!(download_u32(b.as_mut(), p), (0..10).rev().collect::<Vec<u32>>());
}

/// Prints sort and scan times for 1,000,000 elements (run with `--nocapture`); no assertion
/// on time, only on the results.
#[test]
fn gpu_sort_and_scan_timing_1m() {
    let Some(mut b) = gpu() else { return };
    let n = 1_000_000;
    let mut rng = SmallRng::seed_from_u64(1);
    let keys: Vec<u32> = (0..n).map(|_| rng.random()).collect();
    let k = upload_u32(b.as_mut(), keys.clone());
    let p = b.alloc(ElemType::U32, n).unwrap();
    let o = b.alloc(ElemType::U32, n + 1).unwrap();
    let counts: Vec<u32> = (0..n).map(|_| rng.random_range(0..64)).collect();
    let c = upload_u32(b.as_mut(), counts.clone());
    // Warm up: pipelines and scratch.
    b.sort_by_key(k, p, n, 32).unwrap();
    b.exclusive_scan(c, o, n).unwrap();
    let device = b.device_name();
    for key_bits in [32u32, 30, 24] {
        let reps = 3;
        let mut best = f64::INFINITY;
        for _ in 0..reps {
            b.upload(k, &HostData::U32(keys.clone())).unwrap();
            // Make sure the upload has landed before timing.
            let _ = b.exclusive_scan(c, o, 1).unwrap();
            let t = Instant::now();
            b.sort_by_key(k, p, n, key_bits).unwrap();
            // A readback waits for the sort.
            let _ = b.exclusive_scan(c, o, 1).unwrap();
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!(
            "adasph gpu sort_by_key: n = {n}, key_bits = {key_bits}: {:.1} ms (best of {reps}) on {device}",
            best * 1e3
        );
    }
    let (wk, wp) = reference_sort(&keys, 24);
    assert_eq!(download_u32(b.as_mut(), k), wk);
    assert_eq!(download_u32(b.as_mut(), p), wp);
    let mut best = f64::INFINITY;
    let mut total = 0;
    for _ in 0..5 {
        let t = Instant::now();
        total = b.exclusive_scan(c, o, n).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "adasph gpu exclusive_scan: n = {n}: {:.1} ms (best of 5, includes the total's readback) on {device}",
        best * 1e3
    );
    assert_eq!(total, counts.iter().sum::<u32>());
}
