//! CPU backend (f32 and f64, 2-D and 3-D): allocation, upload/download round trips, fill,
//! gather, memory accounting and the errors of each, through the `Backend` trait.

use adasph_backends::create_backend;
use adasph_runtime::{Backend, BackendError, BackendSelector, ElemType, HostData, ParamValue, SdfScene, SphKernelKind};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

const CPU_SELECTORS: [(BackendSelector, u32); 4] = [
    (BackendSelector::Cpu, 2),
    (BackendSelector::Cpu, 3),
    (BackendSelector::CpuF64, 2),
    (BackendSelector::CpuF64, 3),
];

fn backends() -> Vec<(BackendSelector, u32, Box<dyn Backend>)> {
    CPU_SELECTORS
        .iter()
        .map(|&(sel, dim)| (sel, dim, create_backend(sel, dim).expect("CPU backend")))
        .collect()
}

/// What a value becomes after a trip through the backend's scalar.
fn stored(sel: BackendSelector, v: f64) -> f64 {
    match sel {
        BackendSelector::CpuF64 => v,
        _ => v as f32 as f64,
    }
}

fn random_reals(rng: &mut SmallRng, n: usize) -> Vec<f64> {
    let mut v: Vec<f64> = (0..n)
        .map(|_| rng.random_range(-1.0e3..1.0e3) * 10f64.powi(rng.random_range(-8..4)))
        .collect();
    // Values that f32 cannot hold exactly, and extremes of its range.
    v.extend([1.0 / 3.0, 0.1, 1.0e-30, -1.0e30, 0.0, -0.0, 16_777_217.0]);
    v
}

#[test]
fn selector_dim_and_name() {
    for (sel, dim, b) in backends() {
        assert_eq!(b.selector(), sel);
        assert_eq!(b.dim(), dim);
        let name = b.device_name();
        assert!(name.starts_with("CPU (rayon, "), "{name}");
        let scalar = if sel == BackendSelector::CpuF64 { "f64" } else { "f32" };
        assert!(name.ends_with(&format!("threads, {scalar})")), "{name}");
        assert_eq!(b.memory_bytes(), 0);
        assert_eq!(b.pipelines_built(), 0);
    }
    assert_eq!(
        create_backend(BackendSelector::Cpu, 4).err(),
        Some(BackendError::BadDimension(4))
    );
    assert_eq!(
        create_backend(BackendSelector::CpuF64, 1).err(),
        Some(BackendError::BadDimension(1))
    );
}

#[test]
fn sph_kernel_and_sdf_settings() {
    for (_, _, mut b) in backends() {
        assert_eq!(b.sph_kernel(), SphKernelKind::WendlandC4);
        b.set_sph_kernel(SphKernelKind::CubicSpline);
        assert_eq!(b.sph_kernel(), SphKernelKind::CubicSpline);
        b.set_sph_kernel(SphKernelKind::WendlandC4);
        assert_eq!(b.sph_kernel(), SphKernelKind::WendlandC4);
        assert_eq!(b.set_sdf(&SdfScene::default()), Ok(()));
    }
}

#[test]
fn real_round_trip() {
    let mut rng = SmallRng::seed_from_u64(1);
    for (sel, _, mut b) in backends() {
        for n in [0usize, 1, 17, 100_003] {
            let data = random_reals(&mut rng, n);
            let id = b.alloc(ElemType::Real, data.len()).unwrap();
            assert_eq!(b.download(id).unwrap(), HostData::Real(vec![0.0; data.len()]));
            b.upload(id, &HostData::Real(data.clone())).unwrap();
            let want: Vec<f64> = data.iter().map(|&v| stored(sel, v)).collect();
            let HostData::Real(got) = b.download(id).unwrap() else {
                panic!("not a Real column");
            };
            assert_eq!(got.len(), want.len());
            for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.to_bits(), w.to_bits(), "{sel} element {k}: {g} != {w}");
            }
        }
        // f32 rounding is visible where f32 cannot represent the value, f64 is exact.
        let id = b.alloc(ElemType::Real, 1).unwrap();
        b.upload(id, &HostData::Real(vec![0.1])).unwrap();
        let back = b.download(id).unwrap().as_real().unwrap()[0];
        if sel == BackendSelector::CpuF64 {
            assert_eq!(back, 0.1);
        } else {
            assert_ne!(back, 0.1);
            assert!((back - 0.1).abs() < 1e-8);
        }
    }
}

#[test]
fn vec_round_trip() {
    let mut rng = SmallRng::seed_from_u64(2);
    for (sel, dim, mut b) in backends() {
        for n in [0usize, 1, 5, 40_000] {
            let data: Vec<f64> = (0..n * dim as usize).map(|_| rng.random_range(-5.0..5.0)).collect();
            let id = b.alloc(ElemType::Vec, n).unwrap();
            assert_eq!(b.buffer_len(id).unwrap(), n);
            b.upload(id, &HostData::Vec(data.clone())).unwrap();
            let HostData::Vec(got) = b.download(id).unwrap() else {
                panic!("not a Vec column");
            };
            let want: Vec<f64> = data.iter().map(|&v| stored(sel, v)).collect();
            assert_eq!(got, want, "{sel} {dim}-D n={n}");
        }
    }
}

#[test]
fn integer_round_trips() {
    let mut rng = SmallRng::seed_from_u64(3);
    for (_, _, mut b) in backends() {
        let mut u: Vec<u32> = (0..10_000).map(|_| rng.random()).collect();
        u.extend([0, 1, u32::MAX, u32::MAX - 1]);
        let mut s: Vec<i32> = (0..10_000).map(|_| rng.random()).collect();
        s.extend([0, -1, i32::MIN, i32::MAX]);
        let iu = b.alloc(ElemType::U32, u.len()).unwrap();
        let is = b.alloc(ElemType::I32, s.len()).unwrap();
        b.upload(iu, &HostData::U32(u.clone())).unwrap();
        b.upload(is, &HostData::I32(s.clone())).unwrap();
        assert_eq!(b.download(iu).unwrap(), HostData::U32(u));
        assert_eq!(b.download(is).unwrap(), HostData::I32(s));
        assert_eq!(b.buffer_type(iu).unwrap(), ElemType::U32);
        assert_eq!(b.buffer_type(is).unwrap(), ElemType::I32);
    }
}

#[test]
fn upload_download_errors() {
    for (_, dim, mut b) in backends() {
        let d = dim as usize;
        let r = b.alloc(ElemType::Real, 4).unwrap();
        let v = b.alloc(ElemType::Vec, 4).unwrap();
        let u = b.alloc(ElemType::U32, 4).unwrap();
        b.upload(r, &HostData::Real(vec![1.0, 2.0, 3.0, 4.0])).unwrap();
        let before = b.download(r).unwrap();

        assert_eq!(
            b.upload(r, &HostData::U32(vec![1; 4])),
            Err(BackendError::TypeMismatch {
                buffer: r,
                have: ElemType::Real,
                want: ElemType::U32
            })
        );
        // A Real column is not a Vec column even when the flat length would fit.
        assert!(matches!(
            b.upload(r, &HostData::Vec(vec![0.0; 4 * d])),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert_eq!(
            b.upload(r, &HostData::Real(vec![0.0; 3])),
            Err(BackendError::LengthMismatch {
                buffer: r,
                have: 3,
                want: 4
            })
        );
        assert!(matches!(
            b.upload(r, &HostData::Real(vec![0.0; 5])),
            Err(BackendError::LengthMismatch { .. })
        ));
        // Vec data whose flat length is not a multiple of the dimension.
        assert!(matches!(
            b.upload(v, &HostData::Vec(vec![0.0; 4 * d + 1])),
            Err(BackendError::LengthMismatch { .. })
        ));
        assert!(matches!(
            b.upload(v, &HostData::Vec(vec![0.0; 4 * d - 1])),
            Err(BackendError::LengthMismatch { .. })
        ));
        assert!(matches!(
            b.upload(u, &HostData::I32(vec![0; 4])),
            Err(BackendError::TypeMismatch { .. })
        ));
        // Nothing was written by the failed uploads.
        assert_eq!(b.download(r).unwrap(), before);

        b.free(r);
        assert_eq!(b.download(r), Err(BackendError::UnknownBuffer(r)));
        assert_eq!(
            b.upload(r, &HostData::Real(vec![0.0; 4])),
            Err(BackendError::UnknownBuffer(r))
        );
        assert_eq!(b.buffer_len(r), Err(BackendError::UnknownBuffer(r)));
        assert_eq!(b.buffer_type(r), Err(BackendError::UnknownBuffer(r)));
        assert_eq!(b.fill(r, ParamValue::Real(1.0)), Err(BackendError::UnknownBuffer(r)));
        // Freeing twice is harmless.
        b.free(r);
        // Ids are not reused.
        let again = b.alloc(ElemType::Real, 4).unwrap();
        assert_ne!(again, r);
    }
}

#[test]
fn memory_accounting() {
    for (sel, dim, mut b) in backends() {
        let s = if sel == BackendSelector::CpuF64 { 8 } else { 4 };
        let d = dim as usize;
        let r = b.alloc(ElemType::Real, 100).unwrap();
        let v = b.alloc(ElemType::Vec, 50).unwrap();
        let u = b.alloc(ElemType::U32, 10).unwrap();
        let i = b.alloc(ElemType::I32, 7).unwrap();
        assert_eq!(b.memory_bytes(), 100 * s + 50 * s * d + 40 + 28);
        b.free(v);
        assert_eq!(b.memory_bytes(), 100 * s + 40 + 28);
        b.free(r);
        b.free(u);
        b.free(i);
        assert_eq!(b.memory_bytes(), 0);
        let z = b.alloc(ElemType::Vec, 0).unwrap();
        assert_eq!(b.memory_bytes(), 0);
        assert_eq!(b.buffer_len(z).unwrap(), 0);
    }
}

#[test]
fn fill_every_type() {
    for (sel, dim, mut b) in backends() {
        let d = dim as usize;
        let r = b.alloc(ElemType::Real, 1000).unwrap();
        let v = b.alloc(ElemType::Vec, 1000).unwrap();
        let u = b.alloc(ElemType::U32, 1000).unwrap();
        let i = b.alloc(ElemType::I32, 1000).unwrap();
        b.fill(r, ParamValue::Real(0.1)).unwrap();
        b.fill(v, ParamValue::Vec([1.5, -2.25, 0.1])).unwrap();
        b.fill(u, ParamValue::U32(u32::MAX)).unwrap();
        b.fill(i, ParamValue::I32(-7)).unwrap();
        assert_eq!(b.download(r).unwrap(), HostData::Real(vec![stored(sel, 0.1); 1000]));
        let want_v: Vec<f64> = (0..1000)
            .flat_map(|_| [1.5, -2.25, stored(sel, 0.1)].into_iter().take(d))
            .collect();
        assert_eq!(b.download(v).unwrap(), HostData::Vec(want_v));
        assert_eq!(b.download(u).unwrap(), HostData::U32(vec![u32::MAX; 1000]));
        assert_eq!(b.download(i).unwrap(), HostData::I32(vec![-7; 1000]));

        assert_eq!(
            b.fill(r, ParamValue::U32(3)),
            Err(BackendError::TypeMismatch {
                buffer: r,
                have: ElemType::Real,
                want: ElemType::U32
            })
        );
        assert!(matches!(
            b.fill(v, ParamValue::Real(3.0)),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert!(matches!(
            b.fill(i, ParamValue::U32(3)),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert_eq!(b.download(r).unwrap(), HostData::Real(vec![stored(sel, 0.1); 1000]));
    }
}

/// `dst[k] = src[perm[k]]` on the host, leaving `dst[n..]` alone.
fn gather_ref<T: Copy>(src: &[T], perm: &[u32], dst: &[T], n: usize, width: usize) -> Vec<T> {
    let mut out = dst.to_vec();
    for k in 0..n {
        let p = perm[k] as usize;
        out[k * width..(k + 1) * width].copy_from_slice(&src[p * width..(p + 1) * width]);
    }
    out
}

#[test]
fn gather_every_type() {
    let mut rng = SmallRng::seed_from_u64(4);
    for (sel, dim, mut b) in backends() {
        let d = dim as usize;
        for (m, len, n) in [(10usize, 8usize, 8usize), (1000, 1200, 900), (50_000, 70_000, 65_537)] {
            // A permutation with repeats, into a source of length m.
            let perm: Vec<u32> = (0..len).map(|_| rng.random_range(0..m as u32)).collect();
            let p = b.alloc(ElemType::U32, len).unwrap();
            b.upload(p, &HostData::U32(perm.clone())).unwrap();

            let src_r: Vec<f64> = (0..m).map(|_| stored(sel, rng.random())).collect();
            let dst_r: Vec<f64> = (0..len).map(|_| stored(sel, rng.random())).collect();
            let (s, t) = (
                b.alloc(ElemType::Real, m).unwrap(),
                b.alloc(ElemType::Real, len).unwrap(),
            );
            b.upload(s, &HostData::Real(src_r.clone())).unwrap();
            b.upload(t, &HostData::Real(dst_r.clone())).unwrap();
            b.gather(s, p, t, n).unwrap();
            assert_eq!(
                b.download(t).unwrap(),
                HostData::Real(gather_ref(&src_r, &perm, &dst_r, n, 1))
            );

            let src_v: Vec<f64> = (0..m * d).map(|_| stored(sel, rng.random())).collect();
            let dst_v: Vec<f64> = (0..len * d).map(|_| stored(sel, rng.random())).collect();
            let (s, t) = (b.alloc(ElemType::Vec, m).unwrap(), b.alloc(ElemType::Vec, len).unwrap());
            b.upload(s, &HostData::Vec(src_v.clone())).unwrap();
            b.upload(t, &HostData::Vec(dst_v.clone())).unwrap();
            b.gather(s, p, t, n).unwrap();
            assert_eq!(
                b.download(t).unwrap(),
                HostData::Vec(gather_ref(&src_v, &perm, &dst_v, n, d))
            );

            let src_u: Vec<u32> = (0..m).map(|_| rng.random()).collect();
            let dst_u: Vec<u32> = (0..len).map(|_| rng.random()).collect();
            let (s, t) = (b.alloc(ElemType::U32, m).unwrap(), b.alloc(ElemType::U32, len).unwrap());
            b.upload(s, &HostData::U32(src_u.clone())).unwrap();
            b.upload(t, &HostData::U32(dst_u.clone())).unwrap();
            b.gather(s, p, t, n).unwrap();
            assert_eq!(
                b.download(t).unwrap(),
                HostData::U32(gather_ref(&src_u, &perm, &dst_u, n, 1))
            );

            let src_i: Vec<i32> = (0..m).map(|_| rng.random()).collect();
            let dst_i: Vec<i32> = (0..len).map(|_| rng.random()).collect();
            let (s, t) = (b.alloc(ElemType::I32, m).unwrap(), b.alloc(ElemType::I32, len).unwrap());
            b.upload(s, &HostData::I32(src_i.clone())).unwrap();
            b.upload(t, &HostData::I32(dst_i.clone())).unwrap();
            b.gather(s, p, t, n).unwrap();
            assert_eq!(
                b.download(t).unwrap(),
                HostData::I32(gather_ref(&src_i, &perm, &dst_i, n, 1))
            );
        }
    }
}

#[test]
fn gather_needs_a_separate_destination() {
    for (_, _, mut b) in backends() {
        let data: Vec<u32> = (0..1000).map(|k| k * 3 + 1).collect();
        let perm: Vec<u32> = (0..1000).rev().collect();
        let x = b.alloc(ElemType::U32, 1000).unwrap();
        let p = b.alloc(ElemType::U32, 1000).unwrap();
        b.upload(x, &HostData::U32(data.clone())).unwrap();
        b.upload(p, &HostData::U32(perm.clone())).unwrap();
        // As on the GPU: the destination may be neither the source nor the permutation.
        assert!(matches!(b.gather(x, p, x, 1000), Err(BackendError::Unsupported(_))));
        assert!(matches!(b.gather(x, x, x, 1000), Err(BackendError::Unsupported(_))));
        assert!(matches!(b.gather(p, p, p, 1000), Err(BackendError::Unsupported(_))));
        let y = b.alloc(ElemType::U32, 1000).unwrap();
        assert!(matches!(b.gather(y, x, x, 1000), Err(BackendError::Unsupported(_))));
        assert_eq!(b.download(x).unwrap(), HostData::U32(data.clone()));
        assert_eq!(b.download(p).unwrap(), HostData::U32(perm.clone()));
        // The permutation may be gathered into another buffer by itself.
        b.gather(p, p, y, 1000).unwrap();
        assert_eq!(b.download(y).unwrap(), HostData::U32((0..1000).collect()));
    }
}

#[test]
fn gather_errors() {
    for (_, _, mut b) in backends() {
        let src = b.alloc(ElemType::Real, 10).unwrap();
        let dst = b.alloc(ElemType::Real, 10).unwrap();
        let dst_u = b.alloc(ElemType::U32, 10).unwrap();
        let perm = b.alloc(ElemType::U32, 10).unwrap();
        let perm_i = b.alloc(ElemType::I32, 10).unwrap();
        b.upload(src, &HostData::Real((0..10).map(f64::from).collect()))
            .unwrap();
        b.fill(dst, ParamValue::Real(-1.0)).unwrap();
        let mut p: Vec<u32> = (0..10).collect();
        p[6] = 10; // out of range of src
        b.upload(perm, &HostData::U32(p)).unwrap();

        assert_eq!(
            b.gather(src, perm, dst, 10),
            Err(BackendError::LengthMismatch {
                buffer: src,
                have: 10,
                want: 11
            })
        );
        // The bad index is beyond n: fine.
        b.gather(src, perm, dst, 6).unwrap();
        let got = b.download(dst).unwrap();
        let want: Vec<f64> = (0..10).map(|k| if k < 6 { k as f64 } else { -1.0 }).collect();
        assert_eq!(got, HostData::Real(want.clone()));

        assert!(matches!(
            b.gather(src, perm, dst_u, 5),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert!(matches!(
            b.gather(src, perm_i, dst, 5),
            Err(BackendError::TypeMismatch { .. })
        ));
        assert!(matches!(
            b.gather(src, perm, dst, 11),
            Err(BackendError::LengthMismatch { .. })
        ));
        let freed = b.alloc(ElemType::U32, 10).unwrap();
        b.free(freed);
        assert_eq!(b.gather(src, freed, dst, 5), Err(BackendError::UnknownBuffer(freed)));
        assert_eq!(b.download(dst).unwrap(), HostData::Real(want));
    }
}
