//! Particle sets and name-bound kernel launches, against a recording mock backend that
//! keeps buffers in host memory and runs a kernel's `cpu_f64_3` through `CpuLaunch`.

use adasph_runtime::cpu_launch::{CpuArg, NeighborCsr, OutCol, ScatterU32, as_atomic_u32};
use adasph_runtime::fields::FieldPlan;
use adasph_runtime::launch_builder::{BindError, KernelLaunch};
use adasph_runtime::particle_set::{ParticleSet, RuntimeError};
use adasph_runtime::{
    Backend, BackendError, BackendSelector, BufferId, CpuLaunch, ElemType, HostData, KernelMeta, Launch, LaunchArg,
    NeighborBuffers, ParamKind, ParamMeta, ParamValue, ReduceMeta, ReduceOp, ReduceValue, Reduced, SVec, Scalar,
    SdfScene, SphKernelKind,
};

// ---------------------------------------------------------------------------------------
// The mock backend.

/// A launch as the backend saw it.
#[derive(Clone, Debug, PartialEq)]
struct Recorded {
    kernel: &'static str,
    n: usize,
    args: Vec<LaunchArg>,
    neighbors: Vec<NeighborBuffers>,
}

struct Mock {
    dim: u32,
    sph: SphKernelKind,
    sdf: SdfScene,
    bufs: Vec<Option<HostData>>,
    allocs: Vec<(BufferId, ElemType, usize)>,
    freed: Vec<BufferId>,
    gathers: Vec<(BufferId, BufferId, BufferId, usize)>,
    launches: Vec<Recorded>,
}

impl Mock {
    fn new(dim: u32) -> Self {
        Mock {
            dim,
            sph: SphKernelKind::default(),
            sdf: SdfScene::default(),
            bufs: Vec::new(),
            allocs: Vec::new(),
            freed: Vec::new(),
            gathers: Vec::new(),
            launches: Vec::new(),
        }
    }
    fn get(&self, id: BufferId) -> Result<&HostData, BackendError> {
        self.bufs
            .get(id.0 as usize)
            .and_then(Option::as_ref)
            .ok_or(BackendError::UnknownBuffer(id))
    }
    fn live(&self) -> usize {
        self.bufs.iter().filter(|b| b.is_some()).count()
    }
    /// Values per element.
    fn width(&self, ty: ElemType) -> usize {
        if ty == ElemType::Vec { self.dim as usize } else { 1 }
    }
    fn reals(&self, id: BufferId) -> Vec<f64> {
        self.get(id).unwrap().as_real().unwrap().to_vec()
    }
}

fn zeroed(ty: ElemType, values: usize) -> HostData {
    match ty {
        ElemType::Real => HostData::Real(vec![0.0; values]),
        ElemType::Vec => HostData::Vec(vec![0.0; values]),
        ElemType::U32 => HostData::U32(vec![0; values]),
        ElemType::I32 => HostData::I32(vec![0; values]),
    }
}

/// An owned copy of one bound column, in the CPU kernel's types.
enum Col {
    Real(Vec<f64>),
    Vec(Vec<SVec<f64, 3>>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    Value(ParamValue),
}

/// The CPU kernel's view of one column.
fn cpu_arg(c: &mut Col, kind: ParamKind) -> CpuArg<'_, f64, 3> {
    if let Col::Value(v) = &*c {
        return match *v {
            ParamValue::Real(x) => CpuArg::ParamReal(x),
            ParamValue::Vec(x) => CpuArg::ParamVec(SVec::from_f64(&x)),
            ParamValue::U32(x) => CpuArg::ParamU32(x),
            ParamValue::I32(x) => CpuArg::ParamI32(x),
        };
    }
    if kind == ParamKind::Scatter {
        return match c {
            Col::U32(v) => CpuArg::U32Scatter(ScatterU32(as_atomic_u32(v))),
            _ => panic!("mock: only u32 scatter columns are supported"),
        };
    }
    if matches!(kind, ParamKind::Out | ParamKind::InOut) {
        return match c {
            Col::Real(v) => CpuArg::RealOut(OutCol::new(v)),
            Col::Vec(v) => CpuArg::VecOut(OutCol::new(v)),
            Col::U32(v) => CpuArg::U32Out(OutCol::new(v)),
            Col::I32(v) => CpuArg::I32Out(OutCol::new(v)),
            Col::Value(_) => unreachable!("handled above"),
        };
    }
    match c {
        Col::Real(v) => CpuArg::Real(v),
        Col::Vec(v) => CpuArg::Vec(v),
        Col::U32(v) => CpuArg::U32(v),
        Col::I32(v) => CpuArg::I32(v),
        Col::Value(_) => unreachable!("handled above"),
    }
}

impl Backend for Mock {
    fn selector(&self) -> BackendSelector {
        BackendSelector::CpuF64
    }
    fn dim(&self) -> u32 {
        self.dim
    }
    fn device_name(&self) -> String {
        "mock".into()
    }
    fn set_sph_kernel(&mut self, kind: SphKernelKind) {
        self.sph = kind;
    }
    fn sph_kernel(&self) -> SphKernelKind {
        self.sph
    }
    fn set_sdf(&mut self, scene: &SdfScene) -> Result<(), BackendError> {
        self.sdf = scene.clone();
        Ok(())
    }
    fn alloc(&mut self, ty: ElemType, len: usize) -> Result<BufferId, BackendError> {
        let id = BufferId(self.bufs.len() as u32);
        self.bufs.push(Some(zeroed(ty, len * self.width(ty))));
        self.allocs.push((id, ty, len));
        Ok(id)
    }
    fn free(&mut self, id: BufferId) {
        if let Some(b) = self.bufs.get_mut(id.0 as usize) {
            *b = None;
        }
        self.freed.push(id);
    }
    fn buffer_len(&self, id: BufferId) -> Result<usize, BackendError> {
        Ok(self.get(id)?.len(self.dim))
    }
    fn buffer_type(&self, id: BufferId) -> Result<ElemType, BackendError> {
        Ok(self.get(id)?.elem_type())
    }
    fn upload(&mut self, id: BufferId, data: &HostData) -> Result<(), BackendError> {
        let have = self.get(id)?;
        if have.elem_type() != data.elem_type() {
            return Err(BackendError::TypeMismatch {
                buffer: id,
                have: have.elem_type(),
                want: data.elem_type(),
            });
        }
        if have.len(self.dim) != data.len(self.dim) {
            return Err(BackendError::LengthMismatch {
                buffer: id,
                have: have.len(self.dim),
                want: data.len(self.dim),
            });
        }
        self.bufs[id.0 as usize] = Some(data.clone());
        Ok(())
    }
    fn download(&mut self, id: BufferId) -> Result<HostData, BackendError> {
        self.get(id).cloned()
    }
    fn fill(&mut self, id: BufferId, value: ParamValue) -> Result<(), BackendError> {
        let dim = self.dim as usize;
        let buf = self.bufs.get_mut(id.0 as usize).and_then(Option::as_mut);
        match (buf, value) {
            (Some(HostData::Real(v)), ParamValue::Real(x)) => v.fill(x),
            (Some(HostData::Vec(v)), ParamValue::Vec(x)) => {
                for (k, c) in v.iter_mut().enumerate() {
                    *c = x[k % dim];
                }
            }
            (Some(HostData::U32(v)), ParamValue::U32(x)) => v.fill(x),
            (Some(HostData::I32(v)), ParamValue::I32(x)) => v.fill(x),
            (Some(b), _) => {
                return Err(BackendError::TypeMismatch {
                    buffer: id,
                    have: b.elem_type(),
                    want: value.elem_type(),
                });
            }
            (None, _) => return Err(BackendError::UnknownBuffer(id)),
        }
        Ok(())
    }
    fn gather(&mut self, src: BufferId, perm: BufferId, dst: BufferId, n: usize) -> Result<(), BackendError> {
        self.gathers.push((src, perm, dst, n));
        let perm = self.get(perm)?.as_u32().unwrap().to_vec();
        let s = self.get(src)?.clone();
        let w = self.width(s.elem_type());
        let out = self.bufs[dst.0 as usize]
            .as_mut()
            .ok_or(BackendError::UnknownBuffer(dst))?;
        fn pick<T: Copy>(out: &mut [T], src: &[T], perm: &[u32], n: usize, w: usize) {
            for k in 0..n {
                let p = perm[k] as usize;
                out[k * w..(k + 1) * w].copy_from_slice(&src[p * w..(p + 1) * w]);
            }
        }
        match (out, &s) {
            (HostData::Real(o), HostData::Real(s)) | (HostData::Vec(o), HostData::Vec(s)) => pick(o, s, &perm, n, w),
            (HostData::U32(o), HostData::U32(s)) => pick(o, s, &perm, n, w),
            (HostData::I32(o), HostData::I32(s)) => pick(o, s, &perm, n, w),
            (o, s) => {
                return Err(BackendError::TypeMismatch {
                    buffer: dst,
                    have: o.elem_type(),
                    want: s.elem_type(),
                });
            }
        }
        Ok(())
    }

    /// Record the launch; in 3-D also run `cpu_f64_3` on copies of the bound columns and
    /// store the written columns back.
    fn launch(&mut self, launch: &Launch<'_>) -> Result<ReduceValue, BackendError> {
        self.launches.push(Recorded {
            kernel: launch.kernel.name,
            n: launch.n,
            args: launch.args.to_vec(),
            neighbors: launch.neighbors.to_vec(),
        });
        if self.dim != 3 {
            return Ok(ReduceValue::None);
        }
        let k = launch.kernel;
        let mut cols: Vec<Col> = Vec::new();
        for arg in launch.args {
            cols.push(match arg {
                LaunchArg::Value(v) => Col::Value(*v),
                LaunchArg::Buffer(id) => match self.get(*id)? {
                    HostData::Real(v) => Col::Real(v.clone()),
                    HostData::Vec(v) => Col::Vec(v.chunks(3).map(SVec::from_f64).collect()),
                    HostData::U32(v) => Col::U32(v.clone()),
                    HostData::I32(v) => Col::I32(v.clone()),
                },
            });
        }
        let lists: Vec<(Vec<u32>, Vec<u32>)> = launch
            .neighbors
            .iter()
            .map(|nb| {
                let o = self.get(nb.offsets).unwrap().as_u32().unwrap().to_vec();
                let l = self.get(nb.list).unwrap().as_u32().unwrap().to_vec();
                (o, l)
            })
            .collect();
        let reduced = {
            let mut args = Vec::new();
            for (p, c) in k.params.iter().zip(cols.iter_mut()) {
                args.push(cpu_arg(c, p.kind));
            }
            let cpu = CpuLaunch::<f64, 3> {
                n: launch.n,
                args,
                neighbors: lists.iter().map(|(o, l)| NeighborCsr::new(o, l, launch.n)).collect(),
                sph_kernel: self.sph,
                sdf: &self.sdf,
                periodic: false,
                copy: adasph_runtime::cpu_launch::KernelCopy::best(),
            };
            (k.cpu_f64_3)(&cpu)
        };
        for ((p, c), arg) in k.params.iter().zip(cols).zip(launch.args) {
            if let (true, LaunchArg::Buffer(id)) = (p.kind.writes(), arg) {
                let data = match c {
                    Col::Real(v) => HostData::Real(v),
                    Col::Vec(v) => HostData::Vec(v.iter().flat_map(|x| x.0).collect()),
                    Col::U32(v) => HostData::U32(v),
                    Col::I32(v) => HostData::I32(v),
                    Col::Value(_) => unreachable!("a buffer argument holds a column"),
                };
                self.bufs[id.0 as usize] = Some(data);
            }
        }
        Ok(match reduced {
            Reduced::None => ReduceValue::None,
            Reduced::Real(x) => ReduceValue::Real(x),
            Reduced::Vec(v) => ReduceValue::Vec(v.0.to_vec()),
            Reduced::U32(x) => ReduceValue::U32(x),
            Reduced::I32(x) => ReduceValue::I32(x),
        })
    }

    fn sort_by_key(&mut self, _keys: BufferId, _perm: BufferId, _n: usize, _bits: u32) -> Result<(), BackendError> {
        Err(BackendError::Unsupported("sort_by_key in the mock".into()))
    }
    fn exclusive_scan(&mut self, _input: BufferId, _output: BufferId, _n: usize) -> Result<u32, BackendError> {
        Err(BackendError::Unsupported("exclusive_scan in the mock".into()))
    }
    fn memory_bytes(&self) -> usize {
        self.bufs
            .iter()
            .flatten()
            .map(|b| match b {
                HostData::Real(v) | HostData::Vec(v) => v.len() * 8,
                HostData::U32(v) => v.len() * 4,
                HostData::I32(v) => v.len() * 4,
            })
            .sum()
    }
    fn pipelines_built(&self) -> usize {
        0
    }
}

// ---------------------------------------------------------------------------------------
// Hand-written kernel metadata (what `#[kernel]` will emit).

fn no_cpu<S: Scalar, const D: usize>(_: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    Reduced::None
}

/// `rho[i] = sum_j m[j]` over the neighbours; parameters `x, m, rho`.
fn density_cpu<S: Scalar, const D: usize>(l: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let m = l.real(1);
    let nb = l.neighbor_list(0);
    l.for_each_out((l.real_out(2),), |i| {
        let mut s = S::ZERO;
        for j in nb.of(i) {
            s += m[j as usize];
        }
        (s,)
    });
    Reduced::None
}

/// `v[i] += dt * a[i]`, `x[i] += dt * v[i]`, `step[i] = k0`; params `dt, a, v, x, k0, step`.
fn advect_cpu<S: Scalar, const D: usize>(l: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let dt = l.param_real(0);
    let a = l.vec(1);
    let (v, x) = (l.vec_out(2), l.vec_out(3));
    let k0 = l.param_u32(4);
    l.for_each_out((v, x, l.u32_out(5)), |i| {
        let vi = v.get(i) + a[i as usize] * dt;
        (vi, x.get(i) + vi * dt, k0)
    });
    Reduced::None
}

/// `max_i |v_i|`.
fn max_speed_cpu<S: Scalar, const D: usize>(l: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    let v = l.vec(0);
    Reduced::Real(l.reduce(S::ZERO, |a, b| a.max(b), |i| v[i as usize].length()))
}

const fn p(name: &'static str, kind: ParamKind, ty: ElemType) -> ParamMeta {
    ParamMeta {
        name,
        kind,
        ty,
        set: None,
        read_at_i: !matches!(kind, ParamKind::Out | ParamKind::Scatter),
        read_at_other: false,
        written: matches!(kind, ParamKind::Out | ParamKind::InOut | ParamKind::Scatter),
    }
}
const fn on(tag: &'static str, meta: ParamMeta) -> ParamMeta {
    ParamMeta {
        set: Some(tag),
        read_at_i: false,
        read_at_other: true,
        ..meta
    }
}

macro_rules! kernel {
    ($stat:ident, $name:literal, [$($p:expr),* $(,)?], [$($n:expr),*], $reduce:expr, $cpu:ident) => {
        static $stat: KernelMeta = KernelMeta {
            name: $name,
            source: concat!(file!(), ":", line!()),
            params: &[$($p),*],
            reduce: $reduce,
            neighbor_sets: &[$($n),*],
            uses_sdf: false,
            wgsl_body: "",
            calls: &[],
            cpu_batched_loops: 0,
            cpu_f32_2: $cpu::<f32, 2>,
            cpu_f32_3: $cpu::<f32, 3>,
            cpu_f64_2: $cpu::<f64, 2>,
            cpu_f64_3: $cpu::<f64, 3>,
        };
    };
}

use ElemType::{I32, Real, U32, Vec as V};
use ParamKind::{Array, Field, InOut, Out, Param, Scatter};

kernel!(
    DENSITY,
    "density",
    [p("x", Field, V), p("m", Field, Real), p("rho", Out, Real)],
    [None],
    None,
    density_cpu
);
kernel!(
    ADVECT,
    "advect",
    [
        p("dt", Param, Real),
        p("a", Field, V),
        p("v", InOut, V),
        p("x", InOut, V),
        p("k0", Param, U32),
        p("step", Out, U32)
    ],
    [],
    None,
    advect_cpu
);
kernel!(
    MAX_SPEED,
    "max_speed",
    [p("v", Field, V)],
    [],
    Some(ReduceMeta {
        op: ReduceOp::Max,
        ty: Real
    }),
    max_speed_cpu
);
// Every binding kind: own fields, a second set's fields, an array, a scatter target, values.
kernel!(
    EVERYTHING,
    "everything",
    [
        p("x", Field, V),
        on("boundary", p("x", Field, V)),
        p("g", Param, V),
        p("cell_start", Array, U32),
        on("boundary", p("psi", Field, Real)),
        p("order", Scatter, U32),
        p("rho", Out, Real),
        p("s", Param, I32),
        p("h", Param, Real)
    ],
    [None, Some("boundary")],
    None,
    no_cpu
);

// ---------------------------------------------------------------------------------------

fn fluid_plan() -> FieldPlan {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("density", &[&DENSITY]).unwrap();
    plan.add_module("advect", &[&ADVECT, &MAX_SPEED]).unwrap();
    plan.initialise("m", Real).unwrap();
    plan.initialise("a", V).unwrap();
    plan.validate().unwrap();
    plan
}

fn boundary_plan() -> FieldPlan {
    let mut plan = FieldPlan::new("walls");
    plan.add_foreign("boundary", &[&EVERYTHING], "boundary").unwrap();
    plan.initialise("x", V).unwrap();
    plan.initialise("psi", Real).unwrap();
    plan
}

fn everything_plan() -> FieldPlan {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("everything", &[&EVERYTHING]).unwrap();
    plan.initialise("x", V).unwrap();
    plan
}

fn u32_buffer(b: &mut Mock, v: &[u32]) -> BufferId {
    let id = b.alloc(U32, v.len()).unwrap();
    b.upload(id, &HostData::U32(v.to_vec())).unwrap();
    id
}

#[test]
fn allocate_creates_exactly_the_planned_fields() {
    let mut b = Mock::new(3);
    let plan = fluid_plan();
    let set = ParticleSet::allocate(&mut b, &plan, 5).unwrap();
    assert_eq!(set.name(), "fluid");
    assert_eq!(set.len(), 5);
    let names: Vec<&str> = set.field_names().collect();
    assert_eq!(names, ["a", "m", "rho", "step", "v", "x"]);
    // One allocation per field, each of the plan's type and the set's length.
    let mut allocated: Vec<(ElemType, usize)> = b.allocs.iter().map(|(_, t, l)| (*t, *l)).collect();
    allocated.sort_by_key(|(t, _)| t.dsl_name());
    assert_eq!(b.allocs.len(), 6);
    assert_eq!(allocated, [(Real, 5), (Real, 5), (V, 5), (V, 5), (V, 5), (U32, 5)]);
    for (name, ty) in plan.fields() {
        let id = set.buffer(name).unwrap();
        assert_eq!(set.field_type(name), Some(ty));
        assert_eq!(b.buffer_type(id).unwrap(), ty);
        assert_eq!(b.buffer_len(id).unwrap(), 5);
    }
    assert_eq!(set.buffer("p"), None);
    assert_eq!(set.field_type("p"), None);
    // Zero-filled.
    assert_eq!(set.download(&mut b, "rho").unwrap(), HostData::Real(vec![0.0; 5]));
    assert_eq!(set.download(&mut b, "v").unwrap(), HostData::Vec(vec![0.0; 15]));
    // 2-D: the same field count.
    let mut b2 = Mock::new(2);
    let set2 = ParticleSet::allocate(&mut b2, &plan, 7).unwrap();
    assert_eq!(b2.allocs.len(), 6);
    assert_eq!(b2.buffer_len(set2.buffer("x").unwrap()).unwrap(), 7);

    set.free(&mut b);
    assert_eq!(b.live(), 0);
    assert_eq!(b.freed.len(), 6);
}

#[test]
fn upload_and_download_check_name_type_and_length() {
    let mut b = Mock::new(2);
    let set = ParticleSet::allocate(&mut b, &fluid_plan(), 3).unwrap();
    let x = HostData::Vec(vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    set.upload(&mut b, "x", &x).unwrap();
    assert_eq!(set.download(&mut b, "x").unwrap(), x);
    set.fill(&mut b, "m", ParamValue::Real(2.5)).unwrap();
    assert_eq!(set.download(&mut b, "m").unwrap(), HostData::Real(vec![2.5; 3]));

    let err = set.upload(&mut b, "p", &HostData::Real(vec![0.0; 3])).unwrap_err();
    assert_eq!(err.to_string(), "particle set `fluid` has no field `p`");
    let err = set.upload(&mut b, "m", &HostData::U32(vec![0; 3])).unwrap_err();
    assert_eq!(
        err.to_string(),
        "particle set `fluid`: field `m` holds Real, u32 data was given"
    );
    let err = set.upload(&mut b, "m", &HostData::Real(vec![0.0; 4])).unwrap_err();
    assert_eq!(
        err,
        RuntimeError::FieldLength {
            set: "fluid".into(),
            field: "m".into(),
            have: 4,
            want: 3
        }
    );
    let err = set.upload(&mut b, "x", &HostData::Vec(vec![0.0; 5])).unwrap_err();
    assert!(
        matches!(err, RuntimeError::RaggedVec { values: 5, dim: 2, .. }),
        "{err}"
    );
    let err = set.fill(&mut b, "x", ParamValue::Real(1.0)).unwrap_err();
    assert!(
        matches!(
            err,
            RuntimeError::FieldType {
                have: V,
                given: Real,
                ..
            }
        ),
        "{err}"
    );
    assert!(matches!(
        set.download(&mut b, "nope").unwrap_err(),
        RuntimeError::NoSuchField { .. }
    ));
    // Nothing was changed by the failed calls.
    assert_eq!(set.download(&mut b, "x").unwrap(), x);
}

#[test]
fn gather_all_reorders_every_field_and_reuses_scratch() {
    let mut b = Mock::new(2);
    let mut set = ParticleSet::allocate(&mut b, &fluid_plan(), 4).unwrap();
    set.upload(
        &mut b,
        "x",
        &HostData::Vec(vec![0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]),
    )
    .unwrap();
    set.upload(
        &mut b,
        "v",
        &HostData::Vec(vec![10.0, 11.0, 20.0, 21.0, 30.0, 31.0, 40.0, 41.0]),
    )
    .unwrap();
    set.upload(&mut b, "m", &HostData::Real(vec![1.0, 2.0, 3.0, 4.0]))
        .unwrap();
    set.upload(&mut b, "rho", &HostData::Real(vec![-1.0, -2.0, -3.0, -4.0]))
        .unwrap();
    set.upload(&mut b, "step", &HostData::U32(vec![7, 8, 9, 10])).unwrap();
    let perm = u32_buffer(&mut b, &[2, 0, 3, 1]);
    let allocs_before = b.allocs.len();

    set.gather_all(&mut b, perm).unwrap();
    assert_eq!(
        set.download(&mut b, "m").unwrap(),
        HostData::Real(vec![3.0, 1.0, 4.0, 2.0])
    );
    assert_eq!(
        set.download(&mut b, "rho").unwrap(),
        HostData::Real(vec![-3.0, -1.0, -4.0, -2.0])
    );
    assert_eq!(set.download(&mut b, "step").unwrap(), HostData::U32(vec![9, 7, 10, 8]));
    assert_eq!(
        set.download(&mut b, "x").unwrap(),
        HostData::Vec(vec![2.0, 2.5, 0.0, 0.5, 3.0, 3.5, 1.0, 1.5])
    );
    assert_eq!(
        set.download(&mut b, "v").unwrap(),
        HostData::Vec(vec![30.0, 31.0, 10.0, 11.0, 40.0, 41.0, 20.0, 21.0])
    );
    // One scratch per element type (Vec, Real, u32), one gather per field.
    assert_eq!(b.allocs.len() - allocs_before, 3);
    assert_eq!(b.gathers.len(), 6);
    assert!(b.gathers.iter().all(|g| g.1 == perm && g.3 == 4));

    // A second reorder reuses the scratch columns: no new allocation.
    set.gather_all(&mut b, perm).unwrap();
    assert_eq!(b.allocs.len() - allocs_before, 3);
    assert_eq!(
        set.download(&mut b, "m").unwrap(),
        HostData::Real(vec![4.0, 3.0, 2.0, 1.0])
    );
    assert_eq!(set.download(&mut b, "step").unwrap(), HostData::U32(vec![10, 9, 8, 7]));

    // Ids stay distinct after swapping.
    let mut ids: Vec<BufferId> = set.fields().map(|(_, _, id)| id).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 6);

    // A wrong permutation is an error, not a panic.
    let short = u32_buffer(&mut b, &[0, 1]);
    assert!(matches!(
        set.gather_all(&mut b, short).unwrap_err(),
        RuntimeError::BadPermutation { want: 4, .. }
    ));
    let real = b.alloc(Real, 4).unwrap();
    assert!(matches!(
        set.gather_all(&mut b, real).unwrap_err(),
        RuntimeError::BadPermutation { .. }
    ));

    set.free(&mut b);
    // Fields and scratch are freed; perm, short, real remain.
    assert_eq!(b.live(), 3);
}

#[test]
fn launch_binds_fields_values_in_param_order_and_runs() {
    let mut b = Mock::new(3);
    let set = ParticleSet::allocate(&mut b, &fluid_plan(), 3).unwrap();
    set.upload(&mut b, "m", &HostData::Real(vec![1.0, 10.0, 100.0]))
        .unwrap();
    set.upload(
        &mut b,
        "a",
        &HostData::Vec(vec![1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0]),
    )
    .unwrap();
    let x0 = vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0];
    set.upload(&mut b, "x", &HostData::Vec(x0.clone())).unwrap();

    // Neighbours: 0 -> {0, 1}, 1 -> {0, 1, 2}, 2 -> {1, 2}.
    let nb = NeighborBuffers {
        offsets: u32_buffer(&mut b, &[0, 2, 5, 7]),
        list: u32_buffer(&mut b, &[0, 1, 0, 1, 2, 1, 2]),
    };
    let r = KernelLaunch::new(&DENSITY, &set)
        .neighbors(None, nb)
        .run(&mut b)
        .unwrap();
    assert_eq!(r, ReduceValue::None);
    assert_eq!(
        b.launches[0],
        Recorded {
            kernel: "density",
            n: 3,
            args: vec![
                LaunchArg::Buffer(set.buffer("x").unwrap()),
                LaunchArg::Buffer(set.buffer("m").unwrap()),
                LaunchArg::Buffer(set.buffer("rho").unwrap()),
            ],
            neighbors: vec![nb],
        }
    );
    assert_eq!(b.reals(set.buffer("rho").unwrap()), [11.0, 111.0, 110.0]);

    // Values are given in any order and arrive in parameter order.
    KernelLaunch::new(&ADVECT, &set)
        .u32("k0", 42)
        .real("dt", 0.5)
        .run(&mut b)
        .unwrap();
    assert_eq!(
        b.launches[1].args,
        [
            LaunchArg::Value(ParamValue::Real(0.5)),
            LaunchArg::Buffer(set.buffer("a").unwrap()),
            LaunchArg::Buffer(set.buffer("v").unwrap()),
            LaunchArg::Buffer(set.buffer("x").unwrap()),
            LaunchArg::Value(ParamValue::U32(42)),
            LaunchArg::Buffer(set.buffer("step").unwrap()),
        ]
    );
    assert!(b.launches[1].neighbors.is_empty());
    assert_eq!(
        b.reals(set.buffer("v").unwrap()),
        [0.5, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.5]
    );
    assert_eq!(
        b.reals(set.buffer("x").unwrap()),
        [0.25, 0.0, 0.0, 1.0, 1.5, 1.0, 2.0, 2.0, 2.75]
    );
    assert_eq!(set.download(&mut b, "step").unwrap(), HostData::U32(vec![42; 3]));

    // A reduction returns the backend's value; `.count` limits the particles.
    let speed = KernelLaunch::new(&MAX_SPEED, &set).run(&mut b).unwrap();
    assert_eq!(speed, ReduceValue::Real(1.5));
    let speed = KernelLaunch::new(&MAX_SPEED, &set).count(2).run(&mut b).unwrap();
    assert_eq!(speed, ReduceValue::Real(1.0));
    assert_eq!(b.launches[3].n, 2);

    // The same launch can be resolved and run again; `.buffer` overrides a field.
    let other_m = b.alloc(Real, 3).unwrap();
    b.upload(other_m, &HostData::Real(vec![2.0, 3.0, 4.0])).unwrap();
    let density = KernelLaunch::new(&DENSITY, &set)
        .neighbors(None, nb)
        .buffer("m", other_m);
    let resolved = density.resolve(&b).unwrap();
    assert_eq!(resolved.args[1], LaunchArg::Buffer(other_m));
    density.run(&mut b).unwrap();
    assert_eq!(b.reals(set.buffer("rho").unwrap()), [5.0, 9.0, 7.0]);
}

#[test]
fn launch_binds_other_sets_arrays_scatter_and_neighbour_lists_in_order() {
    let mut b = Mock::new(2);
    let fluid = ParticleSet::allocate(&mut b, &everything_plan(), 4).unwrap();
    let walls = ParticleSet::allocate(&mut b, &boundary_plan(), 9).unwrap();
    assert_eq!(walls.field_names().collect::<Vec<_>>(), ["psi", "x"]);
    let cell_start = u32_buffer(&mut b, &[0, 2, 4]);
    let order = b.alloc(U32, 16).unwrap();
    let own = NeighborBuffers {
        offsets: u32_buffer(&mut b, &[0, 1, 2, 3, 4]),
        list: u32_buffer(&mut b, &[0, 1, 2, 3]),
    };
    let bnd = NeighborBuffers {
        offsets: u32_buffer(&mut b, &[0, 0, 1, 1, 2]),
        list: u32_buffer(&mut b, &[8, 3]),
    };
    let launch = KernelLaunch::new(&EVERYTHING, &fluid)
        .neighbors(Some("boundary"), bnd)
        .buffer("order", order)
        .real("h", 0.1)
        .other_set("boundary", &walls)
        .param("s", ParamValue::I32(-3))
        .buffer("cell_start", cell_start)
        .vec("g", [0.0, -9.81, 0.0])
        .neighbors(None, own);
    launch.run(&mut b).unwrap();
    let rec = b.launches.last().unwrap();
    assert_eq!(rec.kernel, "everything");
    assert_eq!(rec.n, 4);
    assert_eq!(
        rec.args,
        [
            LaunchArg::Buffer(fluid.buffer("x").unwrap()),
            LaunchArg::Buffer(walls.buffer("x").unwrap()),
            LaunchArg::Value(ParamValue::Vec([0.0, -9.81, 0.0])),
            LaunchArg::Buffer(cell_start),
            LaunchArg::Buffer(walls.buffer("psi").unwrap()),
            LaunchArg::Buffer(order),
            LaunchArg::Buffer(fluid.buffer("rho").unwrap()),
            LaunchArg::Value(ParamValue::I32(-3)),
            LaunchArg::Value(ParamValue::Real(0.1)),
        ]
    );
    // Neighbour lists in `neighbor_sets` order, whatever order they were given in.
    assert_eq!(rec.neighbors, [own, bnd]);
    assert_ne!(fluid.buffer("x"), walls.buffer("x"));
}

/// The builder for `EVERYTHING` with every binding given, minus the ones `skip` names.
fn everything_launch<'s>(
    fluid: &'s ParticleSet,
    walls: &'s ParticleSet,
    bufs: (BufferId, BufferId, NeighborBuffers, NeighborBuffers),
    skip: &str,
) -> KernelLaunch<'s> {
    let (cell_start, order, own, bnd) = bufs;
    let mut l = KernelLaunch::new(&EVERYTHING, fluid);
    if skip != "set" {
        l = l.other_set("boundary", walls);
    }
    if skip != "cell_start" {
        l = l.buffer("cell_start", cell_start);
    }
    if skip != "order" {
        l = l.buffer("order", order);
    }
    if skip != "g" {
        l = l.vec("g", [0.0, -1.0, 0.0]);
    }
    if skip != "s" {
        l = l.param("s", ParamValue::I32(1));
    }
    if skip != "h" {
        l = l.real("h", 0.1);
    }
    if skip != "own" {
        l = l.neighbors(None, own);
    }
    if skip != "bnd" {
        l = l.neighbors(Some("boundary"), bnd);
    }
    l
}

fn bind_err(r: Result<ReduceValue, RuntimeError>) -> BindError {
    match r {
        Err(RuntimeError::Bind(e)) => e,
        other => panic!("expected a binding error, got {other:?}"),
    }
}

#[test]
fn every_missing_binding_is_an_error_naming_kernel_and_parameter() {
    let mut b = Mock::new(2);
    let fluid = ParticleSet::allocate(&mut b, &everything_plan(), 4).unwrap();
    let walls = ParticleSet::allocate(&mut b, &boundary_plan(), 9).unwrap();
    let bufs = (
        u32_buffer(&mut b, &[0, 2, 4]),
        b.alloc(U32, 16).unwrap(),
        NeighborBuffers {
            offsets: u32_buffer(&mut b, &[0, 1, 2, 3, 4]),
            list: u32_buffer(&mut b, &[0, 1, 2, 3]),
        },
        NeighborBuffers {
            offsets: u32_buffer(&mut b, &[0, 0, 1, 1, 2]),
            list: u32_buffer(&mut b, &[8, 3]),
        },
    );
    // Complete: runs.
    everything_launch(&fluid, &walls, bufs, "").run(&mut b).unwrap();
    let launches = b.launches.len();

    let cases = [
        (
            "set",
            "kernel `everything`: parameter `x` reads set `boundary`, which was not given (`.other_set(\"boundary\", ..)`)",
        ),
        (
            "cell_start",
            "kernel `everything`: buffer for Array parameter `cell_start` was not given (`.buffer(\"cell_start\", ..)`)",
        ),
        (
            "order",
            "kernel `everything`: buffer for Scatter parameter `order` was not given (`.buffer(\"order\", ..)`)",
        ),
        ("g", "kernel `everything`: parameter `g` was not given"),
        ("s", "kernel `everything`: parameter `s` was not given"),
        ("h", "kernel `everything`: parameter `h` was not given"),
        (
            "own",
            "kernel `everything`: the neighbour list of its own set (`neighbors()`) was not given",
        ),
        (
            "bnd",
            "kernel `everything`: the neighbour list of set `boundary` was not given",
        ),
    ];
    for (skip, message) in cases {
        let err = everything_launch(&fluid, &walls, bufs, skip).run(&mut b).unwrap_err();
        assert_eq!(err.to_string(), message, "skipping {skip}");
    }

    // A field the set does not have.
    let mut small = FieldPlan::new("fluid");
    small.initialise("x", V).unwrap();
    let no_rho = ParticleSet::allocate(&mut b, &small, 4).unwrap();
    let err = bind_err(everything_launch(&no_rho, &walls, bufs, "").run(&mut b));
    assert_eq!(
        err,
        BindError::MissingField {
            kernel: "everything",
            set: "fluid".into(),
            field: "rho"
        }
    );
    assert_eq!(err.to_string(), "kernel `everything`: set `fluid` has no field `rho`");
    // ... or a second set that lacks one.
    let mut walls_plan = FieldPlan::new("walls");
    walls_plan.initialise("x", V).unwrap();
    let walls_no_psi = ParticleSet::allocate(&mut b, &walls_plan, 9).unwrap();
    let err = everything_launch(&fluid, &walls_no_psi, bufs, "")
        .run(&mut b)
        .unwrap_err();
    assert_eq!(err.to_string(), "kernel `everything`: set `walls` has no field `psi`");

    // Missing parameter of a simpler kernel, the brief's example.
    let plan = fluid_plan();
    let set = ParticleSet::allocate(&mut b, &plan, 4).unwrap();
    let err = KernelLaunch::new(&ADVECT, &set).u32("k0", 1).run(&mut b).unwrap_err();
    assert_eq!(err.to_string(), "kernel `advect`: parameter `dt` was not given");

    // Nothing incomplete reached the backend.
    assert_eq!(b.launches.len(), launches);
}

#[test]
fn wrong_types_unknown_names_and_short_buffers_are_errors() {
    let mut b = Mock::new(2);
    let set = ParticleSet::allocate(&mut b, &fluid_plan(), 4).unwrap();
    let run = |l: KernelLaunch<'_>, b: &mut Mock| bind_err(l.run(b));

    // A value of the wrong type.
    let err = run(KernelLaunch::new(&ADVECT, &set).u32("k0", 1).u32("dt", 1), &mut b);
    assert_eq!(
        err,
        BindError::ValueType {
            kernel: "advect",
            param: "dt",
            want: Real,
            given: U32
        }
    );
    assert_eq!(
        err.to_string(),
        "kernel `advect`: parameter `dt` is Real, a u32 value was given"
    );
    let err = run(KernelLaunch::new(&ADVECT, &set).real("k0", 1.0).real("dt", 0.1), &mut b);
    assert!(matches!(
        err,
        BindError::ValueType {
            param: "k0",
            want: U32,
            given: Real,
            ..
        }
    ));

    // A buffer of the wrong type overriding a field.
    let u = b.alloc(U32, 4).unwrap();
    let err = run(
        KernelLaunch::new(&ADVECT, &set)
            .real("dt", 0.1)
            .u32("k0", 1)
            .buffer("a", u),
        &mut b,
    );
    assert_eq!(
        err.to_string(),
        format!("kernel `advect`: parameter `a` is Vec, but buffer {u:?} holds u32")
    );

    // A name the kernel does not have, and a binding of the wrong kind.
    let err = run(
        KernelLaunch::new(&ADVECT, &set)
            .real("dt", 0.1)
            .u32("k0", 1)
            .real("td", 0.1),
        &mut b,
    );
    assert_eq!(err.to_string(), "kernel `advect` has no parameter `td`");
    let err = run(
        KernelLaunch::new(&ADVECT, &set)
            .real("dt", 0.1)
            .u32("k0", 1)
            .real("x", 1.0),
        &mut b,
    );
    assert!(
        matches!(
            err,
            BindError::WrongBinding {
                param: "x",
                kind: InOut,
                ..
            }
        ),
        "{err}"
    );
    let err = run(KernelLaunch::new(&ADVECT, &set).buffer("dt", u).u32("k0", 1), &mut b);
    assert!(
        matches!(
            err,
            BindError::WrongBinding {
                param: "dt",
                kind: Param,
                ..
            }
        ),
        "{err}"
    );

    // A neighbour list the kernel does not iterate.
    let nb = NeighborBuffers {
        offsets: u32_buffer(&mut b, &[0, 0, 0, 0, 0]),
        list: u32_buffer(&mut b, &[0]),
    };
    let err = run(KernelLaunch::new(&MAX_SPEED, &set).neighbors(None, nb), &mut b);
    assert_eq!(
        err.to_string(),
        "kernel `max_speed` does not iterate the neighbours of its own set (`neighbors()`), but a neighbour list was given for it"
    );
    let err = run(
        KernelLaunch::new(&DENSITY, &set)
            .neighbors(None, nb)
            .neighbors(Some("walls"), nb),
        &mut b,
    );
    assert!(matches!(err, BindError::UnexpectedNeighbors { set: Some(ref s), .. } if s == "walls"));

    // Neighbour offsets too short for the count, or not u32.
    let short = NeighborBuffers {
        offsets: u32_buffer(&mut b, &[0, 0, 0]),
        list: nb.list,
    };
    let err = run(KernelLaunch::new(&DENSITY, &set).neighbors(None, short), &mut b);
    assert!(
        matches!(
            err,
            BindError::BadNeighbors {
                part: "offsets",
                min_len: 5,
                ..
            }
        ),
        "{err}"
    );
    let reals = NeighborBuffers {
        offsets: nb.offsets,
        list: b.alloc(Real, 1).unwrap(),
    };
    let err = run(KernelLaunch::new(&DENSITY, &set).neighbors(None, reals), &mut b);
    assert!(matches!(err, BindError::BadNeighbors { part: "list", .. }), "{err}");

    // A count beyond the set's columns.
    let err = run(
        KernelLaunch::new(&ADVECT, &set).real("dt", 0.1).u32("k0", 1).count(5),
        &mut b,
    );
    assert_eq!(
        err.to_string(),
        "kernel `advect` runs over 5 particles, but parameter `a` is bound to field `a` of set `fluid`, which has 4 elements"
    );

    // An unknown buffer id is the backend's error, passed through.
    let err = KernelLaunch::new(&ADVECT, &set)
        .real("dt", 0.1)
        .u32("k0", 1)
        .buffer("a", BufferId(9999))
        .run(&mut b)
        .unwrap_err();
    assert_eq!(err, RuntimeError::Backend(BackendError::UnknownBuffer(BufferId(9999))));
    assert!(b.launches.is_empty());
}
