//! GPU backend (2-D and 3-D): allocation, upload/download round trips of every element type,
//! fill, gather, memory accounting and the errors of each, through the `Backend` trait.
//! Every test returns early when no adapter exists (unless `ADASPH_REQUIRE_GPU=1`).

use adasph_backends::{GpuBackend, test_backend};
use adasph_runtime::{Backend, BackendError, BackendSelector, BufferId, ElemType, HostData, ParamValue};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn gpu(dim: u32) -> Option<Box<dyn Backend>> {
    test_backend(BackendSelector::Gpu, dim)
}

/// Bytes per element on the device.
fn device_bytes(ty: ElemType, dim: u32) -> usize {
    match (ty, dim) {
        (ElemType::Vec, 2) => 8,
        (ElemType::Vec, _) => 16,
        _ => 4,
    }
}

fn f32_round(v: &[f64]) -> Vec<f64> {
    v.iter().map(|&x| x as f32 as f64).collect()
}

fn random_reals(rng: &mut SmallRng, n: usize) -> Vec<f64> {
    let mut v: Vec<f64> = (0..n)
        .map(|_| rng.random_range(-1.0e3..1.0e3) * 10f64.powi(rng.random_range(-8..4)))
        .collect();
    v.extend([1.0 / 3.0, 0.1, 1.0e-30, -1.0e30, 0.0, -0.0, 16_777_217.0]);
    v
}

/// Random data of `ty` with `n` elements (dimension `dim`).
fn random_data(rng: &mut SmallRng, ty: ElemType, n: usize, dim: u32) -> HostData {
    match ty {
        ElemType::Real => HostData::Real((0..n).map(|_| rng.random_range(-1.0e3..1.0e3)).collect()),
        ElemType::Vec => HostData::Vec((0..n * dim as usize).map(|_| rng.random_range(-1.0e3..1.0e3)).collect()),
        ElemType::U32 => HostData::U32((0..n).map(|_| rng.random()).collect()),
        ElemType::I32 => HostData::I32((0..n).map(|_| rng.random()).collect()),
    }
}

/// What data becomes after a trip through f32.
fn stored(d: &HostData) -> HostData {
    match d {
        HostData::Real(v) => HostData::Real(f32_round(v)),
        HostData::Vec(v) => HostData::Vec(f32_round(v)),
        other => other.clone(),
    }
}

const TYPES: [ElemType; 4] = [ElemType::Real, ElemType::Vec, ElemType::U32, ElemType::I32];

#[test]
fn gpu_device_name_selector_and_dimensions() {
    let Some(b) = gpu(2) else { return };
    assert_eq!(b.selector(), BackendSelector::Gpu);
    assert_eq!(b.dim(), 2);
    let name = b.device_name();
    assert!(!name.is_empty());
    assert!(
        name.contains("Vulkan") || name.contains("Metal") || name.contains("Dx12") || name.contains("Gl"),
        "{name}"
    );
    assert_eq!(b.memory_bytes(), 0);
    assert_eq!(b.pipelines_built(), 0);
    let Some(b3) = gpu(3) else { return };
    assert_eq!(b3.dim(), 3);
    for bad in [0, 1, 4] {
        assert_eq!(GpuBackend::new(bad).err(), Some(BackendError::BadDimension(bad)));
    }
}

#[test]
fn gpu_round_trips_every_type() {
    let mut rng = SmallRng::seed_from_u64(11);
    for dim in [2, 3] {
        let Some(mut b) = gpu(dim) else { return };
        for ty in TYPES {
            for n in [0usize, 1, 3, 64, 1000, 70_001] {
                let data = match (ty, n) {
                    (ElemType::Real, 1000) => HostData::Real(random_reals(&mut rng, 993)),
                    _ => random_data(&mut rng, ty, n, dim),
                };
                let len = data.len(dim);
                let id = b.alloc(ty, len).unwrap();
                assert_eq!(b.buffer_len(id).unwrap(), len);
                assert_eq!(b.buffer_type(id).unwrap(), ty);
                b.upload(id, &data).unwrap();
                let back = b.download(id).unwrap();
                assert_eq!(back, stored(&data), "{ty:?} n = {len} {dim}-D");
                assert_eq!(back.len(dim), len);
                b.free(id);
            }
        }
        assert_eq!(b.memory_bytes(), 0);
    }
}

#[test]
fn gpu_round_trip_extremes_of_u32_and_i32() {
    let Some(mut b) = gpu(3) else { return };
    let u = HostData::U32(vec![0, 1, u32::MAX, u32::MAX - 1, 1 << 31, 0x8000_0001]);
    let i = HostData::I32(vec![0, -1, i32::MIN, i32::MAX, -7, 123_456_789]);
    for d in [u, i] {
        let id = b.alloc(d.elem_type(), d.len(3)).unwrap();
        b.upload(id, &d).unwrap();
        assert_eq!(b.download(id).unwrap(), d);
    }
}

#[test]
fn gpu_memory_bytes_counts_live_buffers() {
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        let mut ids = Vec::new();
        let mut expect = 0usize;
        for (ty, n) in [
            (ElemType::Real, 100),
            (ElemType::Vec, 100),
            (ElemType::U32, 7),
            (ElemType::I32, 0),
        ] {
            ids.push(b.alloc(ty, n).unwrap());
            // Every binding has at least 16 bytes.
            expect += (n * device_bytes(ty, dim)).max(16);
        }
        assert_eq!(b.memory_bytes(), expect, "{dim}-D");
        b.free(ids[1]);
        expect -= (100 * device_bytes(ElemType::Vec, dim)).max(16);
        assert_eq!(b.memory_bytes(), expect);
        assert_eq!(b.buffer_len(ids[1]), Err(BackendError::UnknownBuffer(ids[1])));
        // Freeing twice or an unknown buffer is a no-op.
        b.free(ids[1]);
        b.free(BufferId(9999));
        assert_eq!(b.memory_bytes(), expect);
    }
}

#[test]
fn gpu_fill_every_type() {
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        let d = dim as usize;
        for n in [0usize, 1, 65, 10_000] {
            let r = b.alloc(ElemType::Real, n).unwrap();
            b.fill(r, ParamValue::Real(0.1)).unwrap();
            assert_eq!(b.download(r).unwrap(), HostData::Real(vec![0.1f32 as f64; n]));
            let v = b.alloc(ElemType::Vec, n).unwrap();
            b.fill(v, ParamValue::Vec([1.5, -2.25, 1.0 / 3.0])).unwrap();
            let one = [1.5, -2.25, (1.0f64 / 3.0) as f32 as f64];
            let want: Vec<f64> = (0..n).flat_map(|_| one[..d].to_vec()).collect();
            assert_eq!(b.download(v).unwrap(), HostData::Vec(want));
            let u = b.alloc(ElemType::U32, n).unwrap();
            b.fill(u, ParamValue::U32(0xdead_beef)).unwrap();
            assert_eq!(b.download(u).unwrap(), HostData::U32(vec![0xdead_beef; n]));
            let i = b.alloc(ElemType::I32, n).unwrap();
            b.fill(i, ParamValue::I32(-42)).unwrap();
            assert_eq!(b.download(i).unwrap(), HostData::I32(vec![-42; n]));
            // A fill after an upload overwrites it; an upload after a fill likewise.
            if n > 0 {
                b.upload(u, &HostData::U32((0..n as u32).collect())).unwrap();
                b.fill(u, ParamValue::U32(7)).unwrap();
                assert_eq!(b.download(u).unwrap(), HostData::U32(vec![7; n]));
                b.fill(i, ParamValue::I32(3)).unwrap();
                b.upload(i, &HostData::I32((0..n as i32).collect())).unwrap();
                assert_eq!(b.download(i).unwrap(), HostData::I32((0..n as i32).collect()));
            }
            for id in [r, v, u, i] {
                b.free(id);
            }
        }
    }
}

#[test]
fn gpu_gather_every_type() {
    let mut rng = SmallRng::seed_from_u64(5);
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        let d = dim as usize;
        for ty in TYPES {
            for (len, n) in [(1usize, 1usize), (100, 100), (1000, 640), (5000, 7000)] {
                let data = random_data(&mut rng, ty, len, dim);
                let src = b.alloc(ty, len).unwrap();
                b.upload(src, &data).unwrap();
                // Indices with repeats, in any order.
                let perm: Vec<u32> = (0..n).map(|_| rng.random_range(0..len as u32)).collect();
                let p = b.alloc(ElemType::U32, n + 3).unwrap();
                let mut pdata = perm.clone();
                pdata.extend([0, 0, 0]);
                b.upload(p, &HostData::U32(pdata)).unwrap();
                let dst = b.alloc(ty, n + 5).unwrap();
                b.fill(
                    dst,
                    match ty {
                        ElemType::Real => ParamValue::Real(-1.0),
                        ElemType::Vec => ParamValue::Vec([-1.0; 3]),
                        ElemType::U32 => ParamValue::U32(77),
                        ElemType::I32 => ParamValue::I32(-77),
                    },
                )
                .unwrap();
                b.gather(src, p, dst, n).unwrap();
                let s = stored(&data);
                let got = b.download(dst).unwrap();
                let pick = |k: usize| perm[k] as usize;
                let want = match &s {
                    HostData::Real(v) => {
                        HostData::Real((0..n).map(|k| v[pick(k)]).chain(std::iter::repeat_n(-1.0, 5)).collect())
                    }
                    HostData::Vec(v) => HostData::Vec(
                        (0..n)
                            .flat_map(|k| v[pick(k) * d..pick(k) * d + d].to_vec())
                            .chain(std::iter::repeat_n(-1.0, 5 * d))
                            .collect(),
                    ),
                    HostData::U32(v) => {
                        HostData::U32((0..n).map(|k| v[pick(k)]).chain(std::iter::repeat_n(77, 5)).collect())
                    }
                    HostData::I32(v) => {
                        HostData::I32((0..n).map(|k| v[pick(k)]).chain(std::iter::repeat_n(-77, 5)).collect())
                    }
                };
                assert_eq!(got, want, "{ty:?} len {len} n {n} {dim}-D");
                for id in [src, p, dst] {
                    b.free(id);
                }
            }
        }
    }
}

#[test]
fn gpu_gather_zero_elements_changes_nothing() {
    let Some(mut b) = gpu(2) else { return };
    let src = b.alloc(ElemType::Real, 4).unwrap();
    let p = b.alloc(ElemType::U32, 0).unwrap();
    let dst = b.alloc(ElemType::Real, 4).unwrap();
    b.upload(src, &HostData::Real(vec![1.0, 2.0, 3.0, 4.0])).unwrap();
    b.fill(dst, ParamValue::Real(9.0)).unwrap();
    b.gather(src, p, dst, 0).unwrap();
    assert_eq!(b.download(dst).unwrap(), HostData::Real(vec![9.0; 4]));
}

#[test]
fn gpu_buffer_errors() {
    let Some(mut b) = gpu(3) else { return };
    let r = b.alloc(ElemType::Real, 4).unwrap();
    let v = b.alloc(ElemType::Vec, 2).unwrap();
    let u = b.alloc(ElemType::U32, 4).unwrap();
    // Upload: type and length.
    assert_eq!(
        b.upload(r, &HostData::U32(vec![1, 2, 3, 4])),
        Err(BackendError::TypeMismatch {
            buffer: r,
            have: ElemType::Real,
            want: ElemType::U32
        })
    );
    assert_eq!(
        b.upload(r, &HostData::Real(vec![1.0; 5])),
        Err(BackendError::LengthMismatch {
            buffer: r,
            have: 4,
            want: 5
        })
    );
    assert!(matches!(
        b.upload(v, &HostData::Vec(vec![1.0; 7])),
        Err(BackendError::LengthMismatch { .. })
    ));
    assert!(matches!(
        b.upload(v, &HostData::Real(vec![1.0; 6])),
        Err(BackendError::TypeMismatch { .. })
    ));
    // Unknown buffers.
    let gone = BufferId(12345);
    assert_eq!(b.download(gone), Err(BackendError::UnknownBuffer(gone)));
    assert_eq!(
        b.upload(gone, &HostData::U32(vec![])),
        Err(BackendError::UnknownBuffer(gone))
    );
    assert_eq!(b.fill(gone, ParamValue::U32(1)), Err(BackendError::UnknownBuffer(gone)));
    assert_eq!(b.buffer_type(gone), Err(BackendError::UnknownBuffer(gone)));
    // Fill with a value of another type.
    assert!(matches!(
        b.fill(u, ParamValue::Real(1.0)),
        Err(BackendError::TypeMismatch { .. })
    ));
    // Gather: permutation type, lengths, element types, aliasing.
    let r2 = b.alloc(ElemType::Real, 4).unwrap();
    assert!(matches!(b.gather(r, r2, r2, 4), Err(BackendError::TypeMismatch { .. })));
    assert!(matches!(b.gather(r, u, v, 2), Err(BackendError::TypeMismatch { .. })));
    assert!(matches!(
        b.gather(r, u, r2, 5),
        Err(BackendError::LengthMismatch { .. })
    ));
    assert!(b.gather(r, u, r, 4).is_err());
    // Nothing above broke the device: a round trip still works.
    b.upload(r, &HostData::Real(vec![1.0, 2.0, 3.0, 4.0])).unwrap();
    b.upload(u, &HostData::U32(vec![3, 2, 1, 0])).unwrap();
    b.gather(r, u, r2, 4).unwrap();
    assert_eq!(b.download(r2).unwrap(), HostData::Real(vec![4.0, 3.0, 2.0, 1.0]));
}
