//! GPU kernel launches of hand-written `KernelMeta`s (WGSL bodies following the naming
//! contract of `wgsl_module`), checked against formulas evaluated on the CPU: parameters of
//! every type (the uniform layout), reductions, neighbour sets, the SDF binding, the SPH
//! kernel library, pipeline caching, large and empty launches, and launch errors.

use adasph_backends::test_backend;
use adasph_runtime::{
    Backend, BackendError, BackendSelector, BufferId, CpuLaunch, ElemType, HostData, KernelMeta, Launch, LaunchArg,
    NeighborBuffers, ParamKind, ParamMeta, ParamValue, ReduceMeta, ReduceOp, ReduceValue, Reduced, SVec, Scalar,
    SdfPrimitive, SdfScene, SphKernelFn, SphKernelKind, WendlandC4,
};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn no_cpu<S: Scalar, const D: usize>(_: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    Reduced::None
}

const fn param(name: &'static str, kind: ParamKind, ty: ElemType) -> ParamMeta {
    ParamMeta {
        name,
        kind,
        ty,
        set: None,
        read_at_i: !matches!(kind, ParamKind::Out),
        read_at_other: false,
        written: matches!(kind, ParamKind::Out | ParamKind::InOut | ParamKind::Scatter),
    }
}

const fn in_set(p: ParamMeta, set: &'static str) -> ParamMeta {
    ParamMeta {
        set: Some(set),
        read_at_i: false,
        read_at_other: true,
        ..p
    }
}

macro_rules! kernel {
    ($name:ident, $params:expr, $body:expr) => {
        kernel!($name, $params, $body, None, &[], false);
    };
    ($name:ident, $params:expr, $body:expr, $reduce:expr) => {
        kernel!($name, $params, $body, $reduce, &[], false);
    };
    ($name:ident, $params:expr, $body:expr, $reduce:expr, $nb:expr, $sdf:expr) => {
        static $name: KernelMeta = KernelMeta {
            name: stringify!($name),
            source: concat!(file!(), ":", line!()),
            params: $params,
            reduce: $reduce,
            neighbor_sets: $nb,
            uses_sdf: $sdf,
            wgsl_body: $body,
            calls: &[],
            cpu_batched_loops: 0,
            cpu_f32_2: no_cpu::<f32, 2>,
            cpu_f32_3: no_cpu::<f32, 3>,
            cpu_f64_2: no_cpu::<f64, 2>,
            cpu_f64_3: no_cpu::<f64, 3>,
        };
    };
}

use ElemType::{I32, Real, U32, Vec as V};
use ParamKind::{Field, InOut, Out, Param};

kernel!(
    AFFINE,
    &[param("x", Field, Real), param("y", Out, Real), param("a", Param, Real)],
    "    f_y[i] = 2.0 * f_x[i] + params.p_a;\n"
);

kernel!(
    MIXED,
    &[
        param("x", Field, V),
        param("s", Field, Real),
        param("a", Param, Real),
        param("b", Param, V),
        param("c", Param, U32),
        param("d", Param, I32),
        param("y", Out, V),
        param("k", InOut, I32),
        param("e", Param, Real),
    ],
    "    f_y[i] = f_x[i] * params.p_a + params.p_b * f32(params.p_c) + f_s[i] * params.p_e;\n    \
     f_k[i] = f_k[i] * 2 + params.p_d;\n"
);

kernel!(
    ACCUMULATE,
    &[param("y", InOut, Real), param("a", Param, Real)],
    "    f_y[i] = f_y[i] + params.p_a;\n"
);

const REAL_FIELD: &[ParamMeta] = &[param("x", Field, Real)];
kernel!(
    SUM_REAL,
    REAL_FIELD,
    "    reduce_out[i] = f_x[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Sum,
        ty: Real
    })
);
kernel!(
    MAX_REAL,
    REAL_FIELD,
    "    reduce_out[i] = f_x[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Max,
        ty: Real
    })
);
kernel!(
    MIN_REAL,
    REAL_FIELD,
    "    reduce_out[i] = f_x[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Min,
        ty: Real
    })
);
const U32_FIELD: &[ParamMeta] = &[param("u", Field, U32)];
kernel!(
    MAX_U32,
    U32_FIELD,
    "    reduce_out[i] = f_u[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Max,
        ty: U32
    })
);
kernel!(
    MIN_U32,
    U32_FIELD,
    "    reduce_out[i] = f_u[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Min,
        ty: U32
    })
);
kernel!(
    SUM_U32,
    U32_FIELD,
    "    reduce_out[i] = f_u[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Sum,
        ty: U32
    })
);
const I32_FIELD: &[ParamMeta] = &[param("k", Field, I32)];
kernel!(
    MAX_I32,
    I32_FIELD,
    "    reduce_out[i] = f_k[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Max,
        ty: I32
    })
);
kernel!(
    MIN_I32,
    I32_FIELD,
    "    reduce_out[i] = f_k[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Min,
        ty: I32
    })
);
kernel!(
    SUM_I32,
    I32_FIELD,
    "    reduce_out[i] = f_k[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Sum,
        ty: I32
    })
);
const VEC_FIELD: &[ParamMeta] = &[param("v", Field, V)];
kernel!(
    SUM_VEC,
    VEC_FIELD,
    "    reduce_out[i] = f_v[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Sum,
        ty: V
    })
);
kernel!(
    MAX_SPEED,
    VEC_FIELD,
    "    reduce_out[i] = length(f_v[i]);\n",
    Some(ReduceMeta {
        op: ReduceOp::Max,
        ty: Real
    })
);
kernel!(
    MAX_VEC,
    VEC_FIELD,
    "    reduce_out[i] = f_v[i];\n",
    Some(ReduceMeta {
        op: ReduceOp::Max,
        ty: V
    })
);

kernel!(
    NEIGHBOR_SUM,
    &[
        ParamMeta {
            read_at_other: true,
            ..param("x", Field, Real)
        },
        param("s", Out, Real)
    ],
    "    var acc: f32 = 0.0;\n    \
     for (var k = nb_off_0[i]; k < nb_off_0[i + 1u]; k = k + 1u) {\n        \
     acc = acc + f_x[nb_list_0[k]];\n    }\n    \
     f_s[i] = acc;\n",
    None,
    &[None],
    false
);

kernel!(
    TWO_SETS,
    &[
        ParamMeta {
            read_at_other: true,
            ..param("x", Field, Real)
        },
        in_set(param("m", Field, Real), "boundary"),
        param("s", Out, Real)
    ],
    "    var acc: f32 = 0.0;\n    \
     for (var k = nb_off_0[i]; k < nb_off_0[i + 1u]; k = k + 1u) {\n        \
     acc = acc + f_x[nb_list_0[k]];\n    }\n    \
     for (var k = nb_off_1[i]; k < nb_off_1[i + 1u]; k = k + 1u) {\n        \
     acc = acc + 1000.0 * f_m[nb_list_1[k]];\n    }\n    \
     f_s[i] = acc;\n",
    None,
    &[None, Some("boundary")],
    false
);

kernel!(
    SDF_EVAL,
    &[param("x", Field, V), param("d", Out, Real), param("g", Out, V)],
    "    f_d[i] = sdf(f_x[i]);\n    f_g[i] = sdf_grad(f_x[i]);\n",
    None,
    &[],
    true
);

kernel!(
    SPH_W,
    &[param("r", Field, V), param("h", Param, Real), param("w", Out, Real)],
    "    f_w[i] = w(f_r[i], params.p_h);\n"
);

fn gpu(dim: u32) -> Option<Box<dyn Backend>> {
    test_backend(BackendSelector::Gpu, dim)
}

fn upload(b: &mut dyn Backend, data: HostData) -> BufferId {
    let id = b.alloc(data.elem_type(), data.len(b.dim())).unwrap();
    b.upload(id, &data).unwrap();
    id
}

fn reals(b: &mut dyn Backend, id: BufferId) -> Vec<f64> {
    match b.download(id).unwrap() {
        HostData::Real(v) | HostData::Vec(v) => v,
        other => panic!("expected reals, got {:?}", other.elem_type()),
    }
}

fn ints(b: &mut dyn Backend, id: BufferId) -> Vec<i32> {
    match b.download(id).unwrap() {
        HostData::I32(v) => v,
        other => panic!("expected i32, got {:?}", other.elem_type()),
    }
}

fn launch(
    b: &mut dyn Backend,
    k: &'static KernelMeta,
    n: usize,
    args: &[LaunchArg],
) -> Result<ReduceValue, BackendError> {
    b.launch(&Launch {
        kernel: k,
        n,
        args,
        neighbors: &[],
    })
}

fn buf(id: BufferId) -> LaunchArg {
    LaunchArg::Buffer(id)
}

fn real(x: f64) -> LaunchArg {
    LaunchArg::Value(ParamValue::Real(x))
}

fn close(got: f64, want: f64, scale: f64, what: &str) {
    assert!(
        (got - want).abs() <= 1e-5 * scale.max(want.abs()).max(1e-30),
        "{what}: got {got}, want {want}"
    );
}

#[test]
fn gpu_launch_affine_kernel() {
    let mut rng = SmallRng::seed_from_u64(1);
    for dim in [2, 3] {
        let Some(mut b) = gpu(dim) else { return };
        for n in [1usize, 63, 64, 65, 1000, 100_003] {
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-100.0..100.0)).collect();
            let xb = upload(b.as_mut(), HostData::Real(x.clone()));
            // y is longer than n: elements past n keep their value.
            let yb = b.alloc(Real, n + 10).unwrap();
            b.fill(yb, ParamValue::Real(-7.0)).unwrap();
            let a = 0.375;
            assert_eq!(
                launch(b.as_mut(), &AFFINE, n, &[buf(xb), buf(yb), real(a)]),
                Ok(ReduceValue::None)
            );
            let y = reals(b.as_mut(), yb);
            for k in 0..n {
                let want = 2.0 * (x[k] as f32 as f64) + a;
                close(y[k], want, 100.0, &format!("y[{k}] n={n} {dim}-D"));
            }
            assert!(y[n..].iter().all(|&v| v == -7.0));
            b.free(xb);
            b.free(yb);
        }
        assert_eq!(b.pipelines_built(), 1, "one pipeline per kernel");
    }
}

#[test]
fn gpu_launch_params_of_every_type() {
    let mut rng = SmallRng::seed_from_u64(2);
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        let d = dim as usize;
        let n = 777;
        let x: Vec<f64> = (0..n * d).map(|_| rng.random_range(-10.0..10.0)).collect();
        let s: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
        let k0: Vec<i32> = (0..n).map(|_| rng.random_range(-1000..1000)).collect();
        let xb = upload(b.as_mut(), HostData::Vec(x.clone()));
        let sb = upload(b.as_mut(), HostData::Real(s.clone()));
        let kb = upload(b.as_mut(), HostData::I32(k0.clone()));
        let yb = b.alloc(V, n).unwrap();
        let (a, bv, c, dd, e) = (1.5, [0.25, -0.5, 2.0], 3u32, -11i32, -0.125);
        let args = [
            buf(xb),
            buf(sb),
            real(a),
            LaunchArg::Value(ParamValue::Vec(bv)),
            LaunchArg::Value(ParamValue::U32(c)),
            LaunchArg::Value(ParamValue::I32(dd)),
            buf(yb),
            buf(kb),
            real(e),
        ];
        launch(b.as_mut(), &MIXED, n, &args).unwrap();
        let y = reals(b.as_mut(), yb);
        let k = ints(b.as_mut(), kb);
        for p in 0..n {
            for j in 0..d {
                let want = x[p * d + j] * a + bv[j] * f64::from(c) + s[p] * e;
                close(y[p * d + j], want, 40.0, &format!("y[{p}][{j}] {dim}-D"));
            }
            assert_eq!(k[p], k0[p] * 2 + dd, "k[{p}] {dim}-D");
        }
    }
}

#[test]
fn gpu_launch_many_in_one_batch_use_their_own_parameters() {
    let Some(mut b) = gpu(3) else { return };
    let n = 300;
    let yb = b.alloc(Real, n).unwrap();
    b.fill(yb, ParamValue::Real(0.0)).unwrap();
    // More launches than the uniform arena has slots and than a batch holds; every one
    // must see its own `a`.
    let launches = 1500;
    for k in 0..launches {
        launch(b.as_mut(), &ACCUMULATE, n, &[buf(yb), real(k as f64)]).unwrap();
    }
    let want = (launches * (launches - 1) / 2) as f64;
    assert!(reals(b.as_mut(), yb).iter().all(|&v| v == want), "want {want}");
}

#[test]
fn gpu_launch_over_more_workgroups_than_one_grid_row() {
    let Some(mut b) = gpu(2) else { return };
    // 65535 workgroups of 64 threads is the usual per-dimension limit: go past it.
    let n = 65_535 * 64 + 1000;
    let x: Vec<f64> = (0..n).map(|k| (k % 1000) as f64).collect();
    let xb = upload(b.as_mut(), HostData::Real(x));
    let yb = b.alloc(Real, n).unwrap();
    b.fill(yb, ParamValue::Real(-1.0)).unwrap();
    launch(b.as_mut(), &AFFINE, n, &[buf(xb), buf(yb), real(1.0)]).unwrap();
    let y = reals(b.as_mut(), yb);
    for (k, v) in y.iter().enumerate() {
        assert_eq!(*v, 2.0 * (k % 1000) as f64 + 1.0, "y[{k}]");
    }
    // A reduction over all of them.
    let s = launch(b.as_mut(), &MAX_REAL, n, &[buf(yb)]).unwrap();
    assert_eq!(s, ReduceValue::Real(1999.0));
}

#[test]
fn gpu_reductions_against_cpu() {
    let mut rng = SmallRng::seed_from_u64(3);
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        let d = dim as usize;
        for n in [1usize, 2, 63, 1000, 1025, 65_537, 1_100_000] {
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0e3..1.0e3)).collect();
            let xf: Vec<f64> = x.iter().map(|&v| v as f32 as f64).collect();
            let xb = upload(b.as_mut(), HostData::Real(x));
            let abs_sum: f64 = xf.iter().map(|v| v.abs()).sum();
            let sum = launch(b.as_mut(), &SUM_REAL, n, &[buf(xb)]).unwrap().as_real().unwrap();
            close(sum, xf.iter().sum(), abs_sum, &format!("sum n={n}"));
            let max = launch(b.as_mut(), &MAX_REAL, n, &[buf(xb)]).unwrap();
            assert_eq!(
                max,
                ReduceValue::Real(xf.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
                "n={n}"
            );
            let min = launch(b.as_mut(), &MIN_REAL, n, &[buf(xb)]).unwrap();
            assert_eq!(
                min,
                ReduceValue::Real(xf.iter().copied().fold(f64::INFINITY, f64::min)),
                "n={n}"
            );

            let u: Vec<u32> = (0..n).map(|_| rng.random::<u32>() >> rng.random_range(0..32)).collect();
            let ub = upload(b.as_mut(), HostData::U32(u.clone()));
            assert_eq!(
                launch(b.as_mut(), &MAX_U32, n, &[buf(ub)]).unwrap().as_u32(),
                u.iter().copied().max()
            );
            assert_eq!(
                launch(b.as_mut(), &MIN_U32, n, &[buf(ub)]).unwrap().as_u32(),
                u.iter().copied().min()
            );
            let wrapping = u.iter().fold(0u32, |a, &v| a.wrapping_add(v));
            assert_eq!(
                launch(b.as_mut(), &SUM_U32, n, &[buf(ub)]).unwrap(),
                ReduceValue::U32(wrapping)
            );

            let k: Vec<i32> = (0..n).map(|_| rng.random_range(-100_000..100_000)).collect();
            let kb = upload(b.as_mut(), HostData::I32(k.clone()));
            assert_eq!(
                launch(b.as_mut(), &MAX_I32, n, &[buf(kb)]).unwrap(),
                ReduceValue::I32(*k.iter().max().unwrap())
            );
            assert_eq!(
                launch(b.as_mut(), &MIN_I32, n, &[buf(kb)]).unwrap(),
                ReduceValue::I32(*k.iter().min().unwrap())
            );
            assert_eq!(
                launch(b.as_mut(), &SUM_I32, n, &[buf(kb)]).unwrap(),
                ReduceValue::I32(k.iter().sum())
            );

            let v: Vec<f64> = (0..n * d).map(|_| rng.random_range(-10.0..10.0)).collect();
            let vf: Vec<f64> = v.iter().map(|&c| c as f32 as f64).collect();
            let vb = upload(b.as_mut(), HostData::Vec(v));
            let ReduceValue::Vec(s) = launch(b.as_mut(), &SUM_VEC, n, &[buf(vb)]).unwrap() else {
                panic!("a Vec sum returns a Vec")
            };
            assert_eq!(s.len(), d);
            for j in 0..d {
                let want: f64 = (0..n).map(|p| vf[p * d + j]).sum();
                let scale: f64 = (0..n).map(|p| vf[p * d + j].abs()).sum();
                close(s[j], want, scale, &format!("vec sum [{j}] n={n}"));
            }
            let speed = launch(b.as_mut(), &MAX_SPEED, n, &[buf(vb)])
                .unwrap()
                .as_real()
                .unwrap();
            let want = (0..n)
                .map(|p| (0..d).map(|j| vf[p * d + j].powi(2)).sum::<f64>().sqrt())
                .fold(0.0, f64::max);
            close(speed, want, 1.0, &format!("max speed n={n}"));
            for id in [xb, ub, kb, vb] {
                b.free(id);
            }
        }
    }
}

#[test]
fn gpu_reductions_of_nothing_are_identities() {
    let Some(mut b) = gpu(3) else { return };
    let r = b.alloc(Real, 0).unwrap();
    let u = b.alloc(U32, 0).unwrap();
    let k = b.alloc(I32, 0).unwrap();
    let v = b.alloc(V, 0).unwrap();
    assert_eq!(launch(b.as_mut(), &SUM_REAL, 0, &[buf(r)]), Ok(ReduceValue::Real(0.0)));
    assert_eq!(
        launch(b.as_mut(), &MAX_REAL, 0, &[buf(r)]),
        Ok(ReduceValue::Real(f64::NEG_INFINITY))
    );
    assert_eq!(
        launch(b.as_mut(), &MIN_REAL, 0, &[buf(r)]),
        Ok(ReduceValue::Real(f64::INFINITY))
    );
    assert_eq!(launch(b.as_mut(), &MAX_U32, 0, &[buf(u)]), Ok(ReduceValue::U32(0)));
    assert_eq!(
        launch(b.as_mut(), &MIN_U32, 0, &[buf(u)]),
        Ok(ReduceValue::U32(u32::MAX))
    );
    assert_eq!(
        launch(b.as_mut(), &MAX_I32, 0, &[buf(k)]),
        Ok(ReduceValue::I32(i32::MIN))
    );
    assert_eq!(
        launch(b.as_mut(), &MIN_I32, 0, &[buf(k)]),
        Ok(ReduceValue::I32(i32::MAX))
    );
    assert_eq!(
        launch(b.as_mut(), &SUM_VEC, 0, &[buf(v)]),
        Ok(ReduceValue::Vec(vec![0.0; 3]))
    );
    // A non-reduction over nothing does nothing.
    let y = b.alloc(Real, 0).unwrap();
    assert_eq!(
        launch(b.as_mut(), &AFFINE, 0, &[buf(r), buf(y), real(1.0)]),
        Ok(ReduceValue::None)
    );
    // One element of extremes: max of {-inf} is -inf, min of {+inf} is +inf.
    let one = upload(b.as_mut(), HostData::Real(vec![f64::NEG_INFINITY]));
    assert_eq!(
        launch(b.as_mut(), &MAX_REAL, 1, &[buf(one)]),
        Ok(ReduceValue::Real(f64::NEG_INFINITY))
    );
    let big = upload(b.as_mut(), HostData::I32(vec![i32::MIN, i32::MIN + 1]));
    assert_eq!(
        launch(b.as_mut(), &MIN_I32, 2, &[buf(big)]),
        Ok(ReduceValue::I32(i32::MIN))
    );
}

/// A random CSR neighbour list over `n` particles with indices below `m`.
fn random_csr(rng: &mut SmallRng, n: usize, m: usize, max_per: u32) -> (Vec<u32>, Vec<u32>) {
    let mut off = vec![0u32];
    let mut list = Vec::new();
    for _ in 0..n {
        let c = rng.random_range(0..=max_per);
        for _ in 0..c {
            list.push(rng.random_range(0..m as u32));
        }
        off.push(list.len() as u32);
    }
    (off, list)
}

#[test]
fn gpu_launch_with_neighbor_lists() {
    let mut rng = SmallRng::seed_from_u64(4);
    for dim in [2, 3] {
        let Some(mut b) = gpu(dim) else { return };
        for n in [1usize, 100, 5000] {
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let xf: Vec<f64> = x.iter().map(|&v| v as f32 as f64).collect();
            let (off, list) = random_csr(&mut rng, n, n, 40);
            let xb = upload(b.as_mut(), HostData::Real(x));
            let ob = upload(b.as_mut(), HostData::U32(off.clone()));
            let lb = upload(b.as_mut(), HostData::U32(list.clone()));
            let sb = b.alloc(Real, n).unwrap();
            b.launch(&Launch {
                kernel: &NEIGHBOR_SUM,
                n,
                args: &[buf(xb), buf(sb)],
                neighbors: &[NeighborBuffers { offsets: ob, list: lb }],
            })
            .unwrap();
            let s = reals(b.as_mut(), sb);
            for i in 0..n {
                let js = &list[off[i] as usize..off[i + 1] as usize];
                let want: f64 = js.iter().map(|&j| xf[j as usize]).sum();
                let scale: f64 = js.iter().map(|&j| xf[j as usize].abs()).sum();
                close(s[i], want, scale, &format!("s[{i}] n={n}"));
            }

            // A second set (boundary samples, fewer than the particles), read at neighbours.
            let nb = n / 3 + 1;
            let m: Vec<f64> = (0..nb).map(|_| rng.random_range(0.0..1.0)).collect();
            let mf: Vec<f64> = m.iter().map(|&v| v as f32 as f64).collect();
            let (off2, list2) = random_csr(&mut rng, n, nb, 10);
            let mb = upload(b.as_mut(), HostData::Real(m));
            let ob2 = upload(b.as_mut(), HostData::U32(off2.clone()));
            let lb2 = upload(b.as_mut(), HostData::U32(list2.clone()));
            b.launch(&Launch {
                kernel: &TWO_SETS,
                n,
                args: &[buf(xb), buf(mb), buf(sb)],
                neighbors: &[
                    NeighborBuffers { offsets: ob, list: lb },
                    NeighborBuffers {
                        offsets: ob2,
                        list: lb2,
                    },
                ],
            })
            .unwrap();
            let s = reals(b.as_mut(), sb);
            for i in 0..n {
                let js = &list[off[i] as usize..off[i + 1] as usize];
                let ks = &list2[off2[i] as usize..off2[i + 1] as usize];
                let want = js.iter().map(|&j| xf[j as usize]).sum::<f64>()
                    + ks.iter().map(|&k| 1000.0 * mf[k as usize]).sum::<f64>();
                let scale = js.iter().map(|&j| xf[j as usize].abs()).sum::<f64>()
                    + ks.iter().map(|&k| 1000.0 * mf[k as usize]).sum::<f64>();
                close(s[i], want, scale, &format!("two sets s[{i}] n={n}"));
            }
        }
    }
}

fn check_sdf<const D: usize>(b: &mut dyn Backend, scene: &SdfScene, rng: &mut SmallRng) {
    let n = 2000;
    let p: Vec<f64> = (0..n * D).map(|_| rng.random_range(-3.0..3.0)).collect();
    let pf: Vec<f64> = p.iter().map(|&v| v as f32 as f64).collect();
    let xb = upload(b, HostData::Vec(p));
    let db = b.alloc(Real, n).unwrap();
    let gb = b.alloc(V, n).unwrap();
    b.launch(&Launch {
        kernel: &SDF_EVAL,
        n,
        args: &[buf(xb), buf(db), buf(gb)],
        neighbors: &[],
    })
    .unwrap();
    let d = reals(b, db);
    let g = reals(b, gb);
    for i in 0..n {
        let mut c = [0.0; D];
        c.copy_from_slice(&pf[i * D..i * D + D]);
        let want = scene.distance::<f64, D>(SVec(c));
        assert!(
            (d[i] - want).abs() <= 1e-4 * want.abs().max(1.0),
            "sdf at {c:?}: got {} want {want}",
            d[i]
        );
        if want.abs() > 1e-2 && !scene.primitives.is_empty() {
            let wg = scene.gradient::<f64, D>(SVec(c));
            for j in 0..D {
                assert!(
                    (g[i * D + j] - wg.0[j]).abs() <= 1e-3,
                    "sdf_grad at {c:?}: {:?} vs {:?}",
                    &g[i * D..i * D + D],
                    wg
                );
            }
        }
    }
}

#[test]
fn gpu_launch_with_sdf() {
    let mut rng = SmallRng::seed_from_u64(6);
    let scene = SdfScene {
        primitives: vec![
            SdfPrimitive::Box {
                center: [0.0, 0.0, 0.0],
                half_extents: [2.5, 2.0, 2.2],
                inverted: true,
            },
            SdfPrimitive::Sphere {
                center: [0.5, -0.25, 0.1],
                radius: 0.75,
                inverted: false,
            },
        ],
    };
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        // Before set_sdf: the empty scene.
        if dim == 2 {
            check_sdf::<2>(b.as_mut(), &SdfScene::default(), &mut rng);
        } else {
            check_sdf::<3>(b.as_mut(), &SdfScene::default(), &mut rng);
        }
        b.set_sdf(&scene).unwrap();
        if dim == 2 {
            check_sdf::<2>(b.as_mut(), &scene, &mut rng);
        } else {
            check_sdf::<3>(b.as_mut(), &scene, &mut rng);
        }
    }
}

fn check_w<const D: usize>(b: &mut dyn Backend, rng: &mut SmallRng) {
    let n = 3000;
    let h = 0.8;
    let r: Vec<f64> = (0..n * D).map(|_| rng.random_range(-0.6..0.6)).collect();
    let rf: Vec<f64> = r.iter().map(|&v| v as f32 as f64).collect();
    let rb = upload(b, HostData::Vec(r));
    let wb = b.alloc(Real, n).unwrap();
    launch(b, &SPH_W, n, &[buf(rb), real(h), buf(wb)]).unwrap();
    let w = reals(b, wb);
    let w0 = WendlandC4::w::<f64, D>(SVec([0.0; D]), h);
    for i in 0..n {
        let mut c = [0.0; D];
        c.copy_from_slice(&rf[i * D..i * D + D]);
        let want = WendlandC4::w::<f64, D>(SVec(c), h);
        assert!(
            (w[i] - want).abs() <= 1e-5 * w0,
            "W({c:?}, {h}): got {} want {want}",
            w[i]
        );
    }
}

#[test]
fn gpu_pipelines_are_cached_per_kernel_and_sph_function() {
    let mut rng = SmallRng::seed_from_u64(7);
    for dim in [2u32, 3] {
        let Some(mut b) = gpu(dim) else { return };
        assert_eq!(b.sph_kernel(), SphKernelKind::WendlandC4);
        if dim == 2 {
            check_w::<2>(b.as_mut(), &mut rng);
            check_w::<2>(b.as_mut(), &mut rng);
        } else {
            check_w::<3>(b.as_mut(), &mut rng);
            check_w::<3>(b.as_mut(), &mut rng);
        }
        assert_eq!(b.pipelines_built(), 1);
        let xb = upload(b.as_mut(), HostData::Real(vec![1.0, 2.0]));
        let yb = b.alloc(Real, 2).unwrap();
        launch(b.as_mut(), &AFFINE, 2, &[buf(xb), buf(yb), real(0.0)]).unwrap();
        launch(b.as_mut(), &AFFINE, 2, &[buf(xb), buf(yb), real(1.0)]).unwrap();
        assert_eq!(b.pipelines_built(), 2);
        // Internal kernels (fill, sort, scan, reductions) are not counted.
        b.fill(yb, ParamValue::Real(1.0)).unwrap();
        launch(b.as_mut(), &SUM_REAL, 2, &[buf(xb)]).unwrap();
        assert_eq!(b.pipelines_built(), 3);
        b.set_sph_kernel(SphKernelKind::CubicSpline);
        assert_eq!(b.sph_kernel(), SphKernelKind::CubicSpline);
        launch(b.as_mut(), &AFFINE, 2, &[buf(xb), buf(yb), real(1.0)]).unwrap();
        assert_eq!(b.pipelines_built(), 4);
        b.set_sph_kernel(SphKernelKind::WendlandC4);
        launch(b.as_mut(), &AFFINE, 2, &[buf(xb), buf(yb), real(1.0)]).unwrap();
        assert_eq!(b.pipelines_built(), 4);
        assert_eq!(reals(b.as_mut(), yb), vec![3.0, 5.0]);
    }
}

fn bad_launch(r: Result<ReduceValue, BackendError>, kernel: &str, needle: &str) {
    match r {
        Err(BackendError::BadLaunch { kernel: k, message }) => {
            assert_eq!(k, kernel);
            assert!(message.contains(needle), "`{message}` should mention `{needle}`");
        }
        other => panic!("expected a BadLaunch error mentioning `{needle}`, got {other:?}"),
    }
}

#[test]
fn gpu_launch_errors_are_errors_not_panics() {
    let Some(mut b) = gpu(3) else { return };
    let x = upload(b.as_mut(), HostData::Real(vec![1.0; 10]));
    let y = b.alloc(Real, 10).unwrap();
    let short = b.alloc(Real, 5).unwrap();
    let u = b.alloc(U32, 10).unwrap();
    let v = b.alloc(V, 10).unwrap();
    let k = "AFFINE";
    // Argument count.
    bad_launch(launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(y)]), k, "2 arguments");
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(y), real(1.0), real(2.0)]),
        k,
        "4 arguments",
    );
    // Buffer of the wrong element type.
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(u), buf(y), real(1.0)]),
        k,
        "`x: Field<Real>`",
    );
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(v), real(1.0)]),
        k,
        "`y: Out<Real>`",
    );
    // Too short for the launch.
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(short), buf(y), real(1.0)]),
        k,
        "5 elements",
    );
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(short), real(1.0)]),
        k,
        "`y",
    );
    // Values and buffers swapped, values of the wrong type.
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[real(1.0), buf(y), real(1.0)]),
        k,
        "needs a buffer",
    );
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(y), buf(x)]),
        k,
        "uniform value",
    );
    bad_launch(
        launch(
            b.as_mut(),
            &AFFINE,
            10,
            &[buf(x), buf(y), LaunchArg::Value(ParamValue::U32(1))],
        ),
        k,
        "`a: Param<Real>`",
    );
    // Unknown buffer.
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(BufferId(4242)), buf(y), real(1.0)]),
        k,
        "unknown buffer",
    );
    // A written buffer bound twice.
    bad_launch(
        launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(x), real(1.0)]),
        k,
        "bound to both",
    );
    // Neighbour sets: count, type, length.
    let off = upload(b.as_mut(), HostData::U32(vec![0; 11]));
    let off_short = upload(b.as_mut(), HostData::U32(vec![0; 10]));
    let list = b.alloc(U32, 0).unwrap();
    let nl = |b: &mut dyn Backend, nbs: &[NeighborBuffers]| {
        b.launch(&Launch {
            kernel: &NEIGHBOR_SUM,
            n: 10,
            args: &[buf(x), buf(y)],
            neighbors: nbs,
        })
    };
    bad_launch(nl(b.as_mut(), &[]), "NEIGHBOR_SUM", "0 neighbour lists");
    bad_launch(
        nl(
            b.as_mut(),
            &[NeighborBuffers {
                offsets: off_short,
                list,
            }],
        ),
        "NEIGHBOR_SUM",
        "10 elements, 11 needed",
    );
    bad_launch(
        nl(b.as_mut(), &[NeighborBuffers { offsets: x, list }]),
        "NEIGHBOR_SUM",
        "u32 expected",
    );
    nl(b.as_mut(), &[NeighborBuffers { offsets: off, list }]).unwrap();
    assert_eq!(reals(b.as_mut(), y), vec![0.0; 10], "no neighbours: zero sums");
    // A reduction that has no meaning.
    bad_launch(
        launch(b.as_mut(), &MAX_VEC, 10, &[buf(v)]),
        "MAX_VEC",
        "Max reduction of Vec",
    );
    // Kernel WGSL that does not compile is an error naming the kernel.
    kernel!(
        BROKEN,
        &[param("y", Out, Real)],
        "    f_y[i] = no_such_function(1.0);\n"
    );
    bad_launch(launch(b.as_mut(), &BROKEN, 10, &[buf(y)]), "BROKEN", "rejected");
    // The backend still works after all of this.
    launch(b.as_mut(), &AFFINE, 10, &[buf(x), buf(y), real(0.5)]).unwrap();
    assert_eq!(reals(b.as_mut(), y), vec![2.5; 10]);
}
