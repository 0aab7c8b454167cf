//! The DSL's built-in functions: names, arity and result types.

use crate::ir::{Builtin, Ty};

pub const ALL: &[(&str, Builtin)] = &[
    ("w", Builtin::W),
    ("grad_w", Builtin::GradW),
    ("dw_dh", Builtin::DwDh),
    ("dot", Builtin::Dot),
    ("length", Builtin::Length),
    ("length_squared", Builtin::LengthSquared),
    ("normalize", Builtin::Normalize),
    ("min_image", Builtin::MinImage),
    ("vec_zero", Builtin::VecZero),
    ("sqrt", Builtin::Sqrt),
    ("abs", Builtin::Abs),
    ("min", Builtin::Min),
    ("max", Builtin::Max),
    ("clamp", Builtin::Clamp),
    ("exp", Builtin::Exp),
    ("powf", Builtin::Powf),
    ("floor", Builtin::Floor),
    ("select", Builtin::Select),
    ("sdf", Builtin::Sdf),
    ("sdf_grad", Builtin::SdfGrad),
    ("component", Builtin::Component),
    ("particle_count", Builtin::ParticleCount),
    ("to_real", Builtin::ToReal),
    ("to_u32", Builtin::ToU32),
    ("to_i32", Builtin::ToI32),
];

pub fn lookup(name: &str) -> Option<Builtin> {
    ALL.iter().find(|(n, _)| *n == name).map(|(_, b)| *b)
}

/// Names that look like built-ins of other shading languages or of Rust; calling them is
/// reported as an unknown built-in instead of being taken for a `#[func]` helper.
pub const NOT_BUILTINS: &[&str] = &[
    "sin",
    "cos",
    "tan",
    "log",
    "ln",
    "pow",
    "cross",
    "mix",
    "lerp",
    "atan2",
    "acos",
    "asin",
    "sign",
    "round",
    "ceil",
    "fract",
    "distance",
    "reflect",
    "println",
    "print",
    "neighbours",
    "neighbors",
    "neighbors_in",
];

pub fn name(b: Builtin) -> &'static str {
    ALL.iter().find(|(_, x)| *x == b).map(|(n, _)| *n).unwrap_or("?")
}

/// Number of arguments.
pub fn arity(b: Builtin) -> usize {
    use Builtin::*;
    match b {
        VecZero | ParticleCount => 0,
        Length | LengthSquared | Normalize | Sqrt | Abs | Exp | Floor | Sdf | SdfGrad | ToReal | ToU32 | ToI32 => 1,
        W | GradW | DwDh | Dot | MinImage | Min | Max | Powf | Component => 2,
        Clamp | Select => 3,
    }
}

/// The expected argument types (`None`: any numeric type, all such arguments alike).
pub fn arg_types(b: Builtin) -> &'static [Option<Ty>] {
    use Builtin::*;
    const VR: &[Option<Ty>] = &[Some(Ty::Vec), Some(Ty::Real)];
    const VV: &[Option<Ty>] = &[Some(Ty::Vec), Some(Ty::Vec)];
    const V: &[Option<Ty>] = &[Some(Ty::Vec)];
    const R: &[Option<Ty>] = &[Some(Ty::Real)];
    const RR: &[Option<Ty>] = &[Some(Ty::Real), Some(Ty::Real)];
    const N: &[Option<Ty>] = &[None];
    const NN: &[Option<Ty>] = &[None, None];
    const NNN: &[Option<Ty>] = &[None, None, None];
    const BNN: &[Option<Ty>] = &[Some(Ty::Bool), None, None];
    const VU: &[Option<Ty>] = &[Some(Ty::Vec), Some(Ty::U32)];
    match b {
        W | GradW | DwDh => VR,
        Dot | MinImage => VV,
        Length | LengthSquared | Normalize | Sdf | SdfGrad => V,
        Sqrt | Exp | Floor => R,
        Powf => RR,
        Abs | ToReal | ToU32 | ToI32 => N,
        Min | Max => NN,
        Clamp => NNN,
        Select => BNN,
        Component => VU,
        VecZero | ParticleCount => &[],
    }
}

/// The result type given the (coerced) argument types.
pub fn result_type(b: Builtin, args: &[Ty]) -> Ty {
    use Builtin::*;
    match b {
        W | DwDh | Dot | Length | LengthSquared | Sqrt | Exp | Floor | Powf | Sdf | Component | ToReal => Ty::Real,
        GradW | Normalize | MinImage | VecZero | SdfGrad => Ty::Vec,
        ParticleCount | ToU32 => Ty::U32,
        ToI32 => Ty::I32,
        Abs | Min | Max | Clamp => args.first().copied().unwrap_or(Ty::Unknown),
        Select => args.get(1).copied().unwrap_or(Ty::Unknown),
    }
}

/// Whether a numeric-generic built-in accepts this type.
pub fn accepts_numeric(b: Builtin, t: Ty) -> bool {
    use Builtin::*;
    match b {
        Abs => matches!(t, Ty::Real | Ty::I32 | Ty::FlexInt | Ty::Unknown),
        Min | Max | Clamp => matches!(t, Ty::Real | Ty::U32 | Ty::I32 | Ty::FlexInt | Ty::Unknown),
        Select => t != Ty::Bool,
        ToReal => matches!(t, Ty::U32 | Ty::I32 | Ty::FlexInt | Ty::Unknown),
        ToU32 => matches!(t, Ty::Real | Ty::I32 | Ty::U32 | Ty::FlexInt | Ty::Unknown),
        ToI32 => matches!(t, Ty::Real | Ty::U32 | Ty::I32 | Ty::FlexInt | Ty::Unknown),
        _ => true,
    }
}
