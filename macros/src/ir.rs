//! The kernel IR: a typed, checked form of a kernel or helper body, emitted to Rust and WGSL.

use proc_macro2::Span;
use syn::Ident;

/// DSL types. `FlexInt` is an unsuffixed integer literal (or a local initialised from one)
/// whose type comes from context; `Unknown` is the result of a `#[func]` call, whose
/// signature this macro cannot see (rustc checks it in the generated code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ty {
    Real,
    Vec,
    U32,
    I32,
    Bool,
    FlexInt,
    Unknown,
}

impl Ty {
    pub fn name(self) -> &'static str {
        match self {
            Ty::Real => "Real",
            Ty::Vec => "Vec",
            Ty::U32 => "u32",
            Ty::I32 => "i32",
            Ty::Bool => "bool",
            Ty::FlexInt => "integer",
            Ty::Unknown => "unknown",
        }
    }
    pub fn is_known(self) -> bool {
        !matches!(self, Ty::FlexInt | Ty::Unknown)
    }
    pub fn is_int(self) -> bool {
        matches!(self, Ty::U32 | Ty::I32 | Ty::FlexInt)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Field,
    Out,
    InOut,
    Param,
    Array,
    Scatter,
    /// A value per neighbour pair of the kernel's own list, read at a `neighbors()` variable.
    Pair,
    /// A value per neighbour pair, written at a `neighbors()` variable.
    PairOut,
}

impl Kind {
    pub fn name(self) -> &'static str {
        match self {
            Kind::Field => "Field",
            Kind::Out => "Out",
            Kind::InOut => "InOut",
            Kind::Param => "Param",
            Kind::Array => "Array",
            Kind::Scatter => "Scatter",
            Kind::Pair => "Pair",
            Kind::PairOut => "PairOut",
        }
    }
}

pub struct Param {
    pub name: Ident,
    pub kind: Kind,
    pub ty: Ty,
    /// `Some(tag)` for a field of another particle set.
    pub set: Option<Ident>,
    pub read_at_i: bool,
    pub read_at_other: bool,
    pub written: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReduceOp {
    Sum,
    Max,
    Min,
}

pub struct LocalInfo {
    pub name: Ident,
    pub ty: Ty,
    pub mutable: bool,
    /// `Some(set index)` for a neighbour loop variable.
    pub neighbor_of: Option<usize>,
}

pub type LocalId = usize;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    BitAnd,
    BitOr,
    BitXor,
    Shl,
    Shr,
    And,
    Or,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

impl BinOp {
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Rem => "%",
            BinOp::BitAnd => "&",
            BinOp::BitOr => "|",
            BinOp::BitXor => "^",
            BinOp::Shl => "<<",
            BinOp::Shr => ">>",
            BinOp::And => "&&",
            BinOp::Or => "||",
            BinOp::Eq => "==",
            BinOp::Ne => "!=",
            BinOp::Lt => "<",
            BinOp::Le => "<=",
            BinOp::Gt => ">",
            BinOp::Ge => ">=",
        }
    }
    pub fn is_comparison(self) -> bool {
        matches!(
            self,
            BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge
        )
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnOp {
    Neg,
    Not,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Builtin {
    W,
    GradW,
    DwDh,
    Dot,
    Length,
    LengthSquared,
    Normalize,
    MinImage,
    VecZero,
    Sqrt,
    Abs,
    Min,
    Max,
    Clamp,
    Exp,
    Powf,
    Floor,
    Select,
    Sdf,
    SdfGrad,
    Component,
    ParticleCount,
    ToReal,
    ToU32,
    ToI32,
}

#[derive(Clone)]
pub enum Callee {
    Builtin(Builtin),
    /// A `#[func]` helper, by the path written at the call site.
    Func(syn::Path),
}

#[derive(Clone)]
pub enum ExprKind {
    LitFloat(f64),
    /// An integer literal; its type is the expression's `ty`.
    LitInt(u64),
    LitBool(bool),
    Local(LocalId),
    /// The particle index `i`.
    I,
    /// A `Param` read by name.
    ParamValue(usize),
    Pi,
    Dim,
    /// A buffer read: param index, index expression.
    Index(usize, Box<Expr>),
    /// A `Pair` read at the pair of neighbour loop variable `LocalId`.
    PairRead(usize, LocalId),
    Unary(UnOp, Box<Expr>),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    Call(Callee, Vec<Expr>),
    Cast(Box<Expr>, Ty),
    Paren(Box<Expr>),
}

#[derive(Clone)]
pub struct Expr {
    pub kind: ExprKind,
    pub ty: Ty,
    pub span: Span,
}

pub enum Place {
    Local(LocalId),
    /// An `Out`/`InOut` field at `i`.
    Field(usize),
    /// A `Scatter` array at a computed index.
    Scatter(usize, Expr),
    /// A `PairOut` at the pair of neighbour loop variable `LocalId`.
    Pair(usize, LocalId),
}

pub enum Stmt {
    Let {
        local: LocalId,
        init: Expr,
    },
    Assign {
        place: Place,
        op: Option<BinOp>,
        value: Expr,
        span: Span,
    },
    If {
        cond: Expr,
        then: Vec<Stmt>,
        els: Option<Vec<Stmt>>,
    },
    ForNeighbors {
        var: LocalId,
        set_index: usize,
        body: Vec<Stmt>,
    },
    ForRange {
        var: LocalId,
        start: Expr,
        end: Expr,
        body: Vec<Stmt>,
    },
    Break,
    Continue,
}

/// A parsed `#[kernel]`.
pub struct Kernel {
    pub name: Ident,
    pub params: Vec<Param>,
    pub reduce: Option<(ReduceOp, Ty)>,
    /// Neighbour sets iterated, in first-use order: `None` = own set.
    pub neighbor_sets: Vec<Option<Ident>>,
    pub uses_sdf: bool,
    /// Calls `min_image` (always with the kernel's `period` parameter).
    pub uses_min_image: bool,
    pub locals: Vec<LocalInfo>,
    pub body: Vec<Stmt>,
    pub tail: Option<Expr>,
    pub funcs: Vec<syn::Path>,
}

/// A parsed `#[func]`.
pub struct Func {
    pub name: Ident,
    pub vis: syn::Visibility,
    pub args: Vec<LocalId>,
    pub ret: Ty,
    pub locals: Vec<LocalInfo>,
    pub body: Vec<Stmt>,
    pub tail: Expr,
    pub funcs: Vec<syn::Path>,
    pub attrs: Vec<syn::Attribute>,
}
