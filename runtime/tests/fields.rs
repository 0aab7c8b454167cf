//! Field planning from kernel metadata: union, conflicts, validation, memory report.

use adasph_runtime::fields::{FieldError, FieldPlan, INITIAL_CONDITIONS};
use adasph_runtime::{CpuLaunch, ElemType, KernelMeta, ParamKind, ParamMeta, Reduced, Scalar};

fn no_cpu<S: Scalar, const D: usize>(_: &CpuLaunch<'_, S, D>) -> Reduced<S, D> {
    Reduced::None
}

const fn p(name: &'static str, kind: ParamKind, ty: ElemType, at_i: bool, at_other: bool) -> ParamMeta {
    ParamMeta {
        name,
        kind,
        ty,
        set: None,
        read_at_i: at_i,
        read_at_other: at_other,
        written: matches!(kind, ParamKind::Out | ParamKind::InOut | ParamKind::Scatter),
    }
}
/// A field read at `i` and at neighbours.
const fn fij(name: &'static str, ty: ElemType) -> ParamMeta {
    p(name, ParamKind::Field, ty, true, true)
}
/// A field read at `i` only.
const fn fi(name: &'static str, ty: ElemType) -> ParamMeta {
    p(name, ParamKind::Field, ty, true, false)
}
const fn out(name: &'static str, ty: ElemType) -> ParamMeta {
    p(name, ParamKind::Out, ty, false, false)
}
const fn inout(name: &'static str, ty: ElemType) -> ParamMeta {
    p(name, ParamKind::InOut, ty, true, false)
}
const fn param(name: &'static str, ty: ElemType) -> ParamMeta {
    p(name, ParamKind::Param, ty, true, false)
}
/// A field of the second set `tag`, read at neighbours.
const fn foreign(name: &'static str, ty: ElemType, tag: &'static str) -> ParamMeta {
    ParamMeta {
        set: Some(tag),
        ..p(name, ParamKind::Field, ty, false, true)
    }
}

macro_rules! kernel {
    ($stat:ident, $name:literal, [$($p:expr),* $(,)?], [$($n:expr),*]) => {
        static $stat: KernelMeta = KernelMeta {
            name: $name,
            source: concat!(file!(), ":", line!()),
            params: &[$($p),*],
            reduce: None,
            neighbor_sets: &[$($n),*],
            uses_sdf: false,
            wgsl_body: "",
            calls: &[],
            cpu_batched_loops: 0,
            cpu_f32_2: no_cpu::<f32, 2>,
            cpu_f32_3: no_cpu::<f32, 3>,
            cpu_f64_2: no_cpu::<f64, 2>,
            cpu_f64_3: no_cpu::<f64, 3>,
        };
    };
}

use ElemType::{I32, Real, U32, Vec};

kernel!(
    DENSITY,
    "density",
    [fij("x", Vec), fij("m", Real), fij("h", Real), out("rho", Real)],
    [None]
);
kernel!(EOS, "eos", [fi("rho", Real), param("k", Real), out("p", Real)], []);
kernel!(
    PRESSURE_ACCEL,
    "pressure_accel",
    [
        fij("x", Vec),
        fij("m", Real),
        fij("h", Real),
        fij("rho", Real),
        fij("p", Real),
        inout("a", Vec)
    ],
    [None]
);
kernel!(GRAVITY, "gravity", [param("g", Vec), out("a", Vec)], []);
kernel!(
    INTEGRATE,
    "integrate",
    [inout("v", Vec), inout("x", Vec), fi("a", Vec), param("dt", Real)],
    []
);
kernel!(
    CELL_INDEX,
    "cell_index",
    [
        fi("x", Vec),
        out("cell", U32),
        p("cell_start", ParamKind::Array, U32, false, true),
        p("sorted", ParamKind::Scatter, U32, false, false),
        param("cell_size", Real)
    ],
    []
);
kernel!(
    BOUNDARY_DENSITY,
    "boundary_density",
    [
        fij("x", Vec),
        foreign("x", Vec, "boundary"),
        foreign("psi", Real, "boundary"),
        foreign("w", Real, "other"),
        inout("rho", Real)
    ],
    [Some("boundary")]
);
kernel!(MASS_AS_U32, "mass_as_u32", [fi("m", U32)], []);
kernel!(DIAG, "diagnostics", [fi("x", Vec), out("debug_flag", I32)], []);
kernel!(NEEDS_T, "needs_t", [fi("temperature", Real), out("heat", Real)], []);
kernel!(
    BINDS_ONLY,
    "binds_only",
    [p("unused", ParamKind::Field, Real, false, false)],
    []
);

fn names(plan: &FieldPlan) -> std::vec::Vec<(&str, ElemType)> {
    plan.fields().collect()
}

fn fluid() -> FieldPlan {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("density", &[&DENSITY]).unwrap();
    plan.add_module("wcsph", &[&EOS, &PRESSURE_ACCEL]).unwrap();
    plan.add_module("gravity", &[&GRAVITY]).unwrap();
    plan.add_module("integrate", &[&INTEGRATE]).unwrap();
    plan
}

#[test]
fn union_over_kernels_and_modules() {
    let plan = fluid();
    assert_eq!(plan.set_name(), "fluid");
    assert_eq!(
        names(&plan),
        [
            ("a", Vec),
            ("h", Real),
            ("m", Real),
            ("p", Real),
            ("rho", Real),
            ("v", Vec),
            ("x", Vec)
        ]
    );
    assert_eq!(plan.len(), 7);
    assert_eq!(plan.modules(), ["density", "wcsph", "gravity", "integrate"]);

    let rho = plan.field("rho").unwrap();
    assert_eq!(rho.readers, ["eos", "pressure_accel"]);
    assert_eq!(rho.writers, ["density"]);
    assert_eq!(rho.modules, ["density", "wcsph"]);
    assert_eq!(rho.declared_by, "density");

    // InOut reads and writes; Out only writes.
    let a = plan.field("a").unwrap();
    assert_eq!(a.readers, ["pressure_accel", "integrate"]);
    assert_eq!(a.writers, ["pressure_accel", "gravity"]);
    assert_eq!(a.modules, ["wcsph", "gravity", "integrate"]);

    let x = plan.field("x").unwrap();
    assert_eq!(x.readers, ["density", "pressure_accel", "integrate"]);
    assert_eq!(x.writers, ["integrate"]);
    assert!(!x.initialised);
}

#[test]
fn adding_the_same_module_twice_merges_without_duplicates() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("density", &[&DENSITY]).unwrap();
    plan.add_module("density", &[&DENSITY, &EOS]).unwrap();
    assert_eq!(plan.modules(), ["density"]);
    assert_eq!(plan.field("rho").unwrap().readers, ["eos"]);
    assert_eq!(plan.field("rho").unwrap().writers, ["density"]);
    assert_eq!(plan.field("rho").unwrap().modules, ["density"]);
    assert_eq!(plan.field("m").unwrap().readers, ["density"]);
}

#[test]
fn arrays_scatter_params_and_other_sets_are_not_fields() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("neighbours", &[&CELL_INDEX]).unwrap();
    assert_eq!(names(&plan), [("cell", U32), ("x", Vec)]);

    let mut plan = FieldPlan::new("fluid");
    plan.add_module("boundary", &[&BOUNDARY_DENSITY]).unwrap();
    // `x` of the boundary set and `psi`, `w` of other sets are not fields of `fluid`;
    // `x` appears once, as the fluid's own position.
    assert_eq!(names(&plan), [("rho", Real), ("x", Vec)]);
    assert_eq!(plan.field("x").unwrap().readers, ["boundary_density"]);
}

#[test]
fn foreign_fields_belong_to_the_set_the_tag_names() {
    let mut boundary = FieldPlan::new("walls");
    boundary
        .add_foreign("boundary", &[&BOUNDARY_DENSITY], "boundary")
        .unwrap();
    assert_eq!(names(&boundary), [("psi", Real), ("x", Vec)]);
    assert_eq!(boundary.field("psi").unwrap().readers, ["boundary_density"]);
    assert_eq!(boundary.modules(), ["boundary"]);

    // Nobody writes the boundary's fields: the scene must initialise them.
    let err = boundary.validate().unwrap_err();
    assert_eq!(
        err,
        FieldError::NeverWritten {
            set: "walls".into(),
            field: "psi".into(),
            kernel: "boundary_density"
        }
    );
    boundary.initialise("x", Vec).unwrap();
    boundary.initialise("psi", Real).unwrap();
    boundary.validate().unwrap();

    let mut other = FieldPlan::new("rigid");
    other.add_foreign("boundary", &[&BOUNDARY_DENSITY], "other").unwrap();
    assert_eq!(names(&other), [("w", Real)]);
}

#[test]
fn type_conflict_names_both_kernels_and_types() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("density", &[&DENSITY]).unwrap();
    let before = plan.clone();
    let err = plan.add_module("bad", &[&EOS, &MASS_AS_U32]).unwrap_err();
    assert_eq!(
        err,
        FieldError::TypeConflict {
            set: "fluid".into(),
            field: "m".into(),
            first_kernel: "density".into(),
            first_type: Real,
            kernel: "mass_as_u32".into(),
            ty: U32,
        }
    );
    assert_eq!(
        err.to_string(),
        "particle set `fluid`: field `m` is Real in `density` but u32 in `mass_as_u32`"
    );
    // A failed call changes nothing (not even the `eos` fields before the conflict).
    assert_eq!(plan, before);

    // Within one call as well.
    let mut plan = FieldPlan::new("fluid");
    let err = plan.add_module("bad", &[&MASS_AS_U32, &DENSITY]).unwrap_err();
    assert!(matches!(
        err,
        FieldError::TypeConflict { ref first_kernel, first_type: U32, ref kernel, ty: Real, .. }
            if first_kernel == "mass_as_u32" && kernel == "density"
    ));
    assert!(plan.is_empty());
    assert!(plan.modules().is_empty());
}

#[test]
fn initialise_conflicts_with_a_kernel_type() {
    let mut plan = fluid();
    let err = plan.initialise("x", Real).unwrap_err();
    assert_eq!(
        err,
        FieldError::TypeConflict {
            set: "fluid".into(),
            field: "x".into(),
            first_kernel: "density".into(),
            first_type: Vec,
            kernel: INITIAL_CONDITIONS.into(),
            ty: Real,
        }
    );
    let mut plan = FieldPlan::new("fluid");
    plan.initialise("m", Real).unwrap();
    let err = plan.add_module("bad", &[&MASS_AS_U32]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "particle set `fluid`: field `m` is Real in `the scene's initial conditions` but u32 in `mass_as_u32`"
    );
}

#[test]
fn never_written_names_field_and_first_reader() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("wcsph", &[&EOS, &PRESSURE_ACCEL]).unwrap();
    // h, m, rho, x are read and never written (p is written by eos, a is InOut).
    let unwritten: std::vec::Vec<&str> = plan.unwritten().map(|f| f.name.as_str()).collect();
    assert_eq!(unwritten, ["h", "m", "rho", "x"]);
    plan.initialise("x", Vec).unwrap();
    plan.initialise("m", Real).unwrap();
    plan.initialise("h", Real).unwrap();
    let err = plan.validate().unwrap_err();
    assert_eq!(
        err,
        FieldError::NeverWritten {
            set: "fluid".into(),
            field: "rho".into(),
            kernel: "eos"
        }
    );

    let mut plan = FieldPlan::new("fluid");
    plan.add_module("wcsph", &[&PRESSURE_ACCEL]).unwrap();
    plan.initialise("x", Vec).unwrap();
    plan.initialise("m", Real).unwrap();
    plan.initialise("h", Real).unwrap();
    plan.initialise("p", Real).unwrap();
    assert_eq!(
        plan.validate().unwrap_err().to_string(),
        "particle set `fluid`: field `rho` is read by kernel `pressure_accel` but no enabled kernel writes it and the scene does not initialise it"
    );

    // Enabling the module that writes it fixes it.
    plan.add_module("density", &[&DENSITY]).unwrap();
    plan.validate().unwrap();
}

#[test]
fn initialised_fields_pass_and_are_planned() {
    let mut plan = fluid();
    assert!(plan.validate().unwrap_err().to_string().contains("field `h`"));
    plan.initialise("m", Real).unwrap();
    plan.initialise("h", Real).unwrap();
    plan.validate().unwrap();
    assert!(plan.field("m").unwrap().initialised);
    // An initial condition no kernel uses is still allocated (output reads it).
    plan.initialise("colour", Real).unwrap();
    assert!(plan.contains("colour"));
    assert_eq!(plan.field("colour").unwrap().declared_by, INITIAL_CONDITIONS);
    assert!(plan.field("colour").unwrap().modules.is_empty());
    plan.validate().unwrap();
}

#[test]
fn written_but_never_read_fields_are_planned() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("diagnostics", &[&DIAG]).unwrap();
    plan.initialise("x", Vec).unwrap();
    assert_eq!(names(&plan), [("debug_flag", I32), ("x", Vec)]);
    let flag = plan.field("debug_flag").unwrap();
    assert!(flag.readers.is_empty());
    assert_eq!(flag.writers, ["diagnostics"]);
    plan.validate().unwrap();
}

#[test]
fn bound_but_unaccessed_fields_are_planned_not_read() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("m", &[&BINDS_ONLY]).unwrap();
    assert_eq!(names(&plan), [("unused", Real)]);
    assert_eq!(plan.field("unused").unwrap().bound_by, ["binds_only"]);
    plan.validate().unwrap();
}

#[test]
fn a_module_not_added_contributes_nothing() {
    let plan = fluid();
    assert!(!plan.contains("temperature"));
    assert!(!plan.contains("heat"));
    assert!(!plan.contains("cell"));
    let mut with_heat = fluid();
    with_heat.add_module("heat", &[&NEEDS_T]).unwrap();
    assert!(with_heat.contains("temperature") && with_heat.contains("heat"));
    assert_eq!(with_heat.len(), plan.len() + 2);
    let report = plan.memory_report(100, 4, 3);
    assert!(report.module("heat").is_none());
    assert!(report.field("temperature").is_none());
}

#[test]
fn memory_report_counts_bytes_for_f32_f64_2d_3d() {
    let mut plan = fluid();
    plan.add_module("neighbours", &[&CELL_INDEX]).unwrap();
    // Fields: a, v, x (Vec); h, m, p, rho (Real); cell (u32).
    for (scalar, dim, particles) in [(4usize, 2u32, 1000usize), (4, 3, 1000), (8, 2, 37), (8, 3, 37)] {
        let vec = scalar * dim as usize;
        let per_particle = 3 * vec + 4 * scalar + 4;
        let r = plan.memory_report(particles, scalar, dim);
        assert_eq!(r.bytes_per_particle, per_particle, "{scalar} {dim}");
        assert_eq!(r.total_bytes, per_particle * particles);
        assert_eq!(r.particles, particles);
        assert_eq!(r.fields.len(), 8);
        assert_eq!(r.field("x").unwrap().bytes_per_particle, vec);
        assert_eq!(r.field("x").unwrap().total_bytes, vec * particles);
        assert_eq!(r.field("rho").unwrap().bytes_per_particle, scalar);
        assert_eq!(r.field("cell").unwrap().bytes_per_particle, 4);
        assert_eq!(r.field("cell").unwrap().modules, ["neighbours"]);

        // Per module: a field counts toward every module that uses it.
        let density = r.module("density").unwrap();
        assert_eq!(density.fields, ["h", "m", "rho", "x"]);
        assert_eq!(density.bytes_per_particle, vec + 3 * scalar);
        assert_eq!(density.total_bytes, (vec + 3 * scalar) * particles);
        assert_eq!(density.shared_fields, ["h", "m", "rho", "x"]);
        let wcsph = r.module("wcsph").unwrap();
        assert_eq!(wcsph.fields, ["a", "h", "m", "p", "rho", "x"]);
        assert_eq!(wcsph.bytes_per_particle, 2 * vec + 4 * scalar);
        assert_eq!(wcsph.shared_fields, ["a", "h", "m", "rho", "x"]);
        let gravity = r.module("gravity").unwrap();
        assert_eq!(gravity.bytes_per_particle, vec);
        let integrate = r.module("integrate").unwrap();
        assert_eq!(integrate.fields, ["a", "v", "x"]);
        assert_eq!(integrate.shared_fields, ["a", "x"]);
        let neighbours = r.module("neighbours").unwrap();
        assert_eq!(neighbours.bytes_per_particle, vec + 4);
        // The module sums exceed the total because shared fields count in each module.
        let module_sum: usize = r.modules.iter().map(|m| m.bytes_per_particle).sum();
        assert!(module_sum > r.bytes_per_particle);
    }
}

#[test]
fn memory_report_display_is_an_aligned_table() {
    let mut plan = FieldPlan::new("fluid");
    plan.add_module("density", &[&DENSITY]).unwrap();
    plan.add_module("wcsph", &[&EOS]).unwrap();
    plan.initialise("x", Vec).unwrap();
    plan.initialise("m", Real).unwrap();
    plan.initialise("h", Real).unwrap();
    let text = plan.memory_report(1000, 8, 3).to_string();
    let expected = "\
memory of particle set `fluid`: 1000 particles, f64, 3-D
  field  type  bytes/particle  total bytes  modules
  h      Real               8         8000  density, initial conditions
  m      Real               8         8000  density, initial conditions
  p      Real               8         8000  wcsph
  rho    Real               8         8000  density, wcsph (shared)
  x      Vec               24        24000  density, initial conditions
  module   fields  bytes/particle  total bytes  shared fields
  density       4              48        48000  rho
  wcsph         2              16        16000  rho
  total: 5 fields, 56 bytes/particle, 56000 bytes
";
    assert_eq!(text, expected, "\n{text}");
}
