//! IR -> WGSL text. The body uses the naming contract of `adasph_runtime::wgsl_module`:
//! locals `v_<name>`, buffers `f_<name>`, uniforms `params.p_<name>`, outputs held in
//! `o_<name>` and stored once at the end, neighbour set k in `nb_off_<k>` / `nb_list_<k>`.

use crate::ir::*;
use std::fmt::Write;

pub struct WgslEmitter<'a> {
    params: &'a [Param],
    locals: &'a [LocalInfo],
    out: String,
    indent: usize,
}

pub fn wgsl_type(t: Ty) -> Option<&'static str> {
    match t {
        Ty::Real => Some("f32"),
        Ty::Vec => Some("Vec"),
        Ty::U32 => Some("u32"),
        Ty::I32 => Some("i32"),
        Ty::Bool => Some("bool"),
        Ty::FlexInt | Ty::Unknown => None,
    }
}

fn zero_of(t: Ty) -> &'static str {
    match t {
        Ty::Real => "0.0",
        Ty::Vec => "vec_zero()",
        Ty::U32 => "0u",
        Ty::I32 => "0i",
        _ => "0",
    }
}

/// A float literal WGSL parses as such (always with a `.` or an exponent).
pub fn float_literal(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

impl<'a> WgslEmitter<'a> {
    pub fn new(params: &'a [Param], locals: &'a [LocalInfo], indent: usize) -> Self {
        WgslEmitter {
            params,
            locals,
            out: String::new(),
            indent,
        }
    }

    pub fn finish(self) -> String {
        self.out
    }

    pub fn local_name(&self, id: LocalId) -> String {
        let name = self.locals[id].name.to_string();
        let unique = self.locals.iter().filter(|l| l.name == name).count() == 1;
        if unique {
            format!("v_{name}")
        } else {
            format!("v_{name}_{id}")
        }
    }

    pub fn line(&mut self, s: &str) {
        for _ in 0..self.indent {
            self.out.push_str("    ");
        }
        self.out.push_str(s);
        self.out.push('\n');
    }

    /// Kernel entry-point body: outputs as locals, the statements, the stores.
    pub fn kernel_body(&mut self, k: &Kernel) {
        for p in k.params.iter() {
            let ty = wgsl_type(p.ty).expect("element type");
            match p.kind {
                Kind::Out => self.line(&format!("var o_{}: {ty} = {};", p.name, zero_of(p.ty))),
                Kind::InOut => self.line(&format!("var o_{}: {ty} = f_{}[i];", p.name, p.name)),
                _ => {}
            }
        }
        self.stmts(&k.body);
        for p in k.params.iter() {
            if matches!(p.kind, Kind::Out | Kind::InOut) {
                self.line(&format!("f_{}[i] = o_{};", p.name, p.name));
            }
        }
        if let Some(t) = &k.tail {
            let e = self.expr(t);
            self.line(&format!("reduce_out[i] = {e};"));
        }
    }

    pub fn stmts(&mut self, stmts: &[Stmt]) {
        for s in stmts {
            self.stmt(s);
        }
    }

    fn stmt(&mut self, s: &Stmt) {
        match s {
            Stmt::Let { local, init } => {
                let info = &self.locals[*local];
                let kw = if info.mutable { "var" } else { "let" };
                let name = self.local_name(*local);
                let e = self.expr(init);
                match wgsl_type(info.ty) {
                    Some(t) => self.line(&format!("{kw} {name}: {t} = {e};")),
                    None => self.line(&format!("{kw} {name} = {e};")),
                }
            }
            Stmt::Assign { place, op, value, .. } => {
                let target = match place {
                    Place::Local(id) => self.local_name(*id),
                    Place::Field(k) => format!("o_{}", self.params[*k].name),
                    Place::Scatter(k, idx) => format!("f_{}[{}]", self.params[*k].name, self.expr(idx)),
                    // The loop counter `nb_{var}` is the pair's list position.
                    Place::Pair(k, var) => format!("f_{}[nb_{var}]", self.params[*k].name),
                };
                let v = self.expr(value);
                let op = op.map(|o| o.symbol()).unwrap_or("");
                self.line(&format!("{target} {op}= {v};"));
            }
            Stmt::If { cond, then, els } => {
                let c = self.expr(cond);
                self.line(&format!("if ({c}) {{"));
                self.indent += 1;
                self.stmts(then);
                self.indent -= 1;
                match els {
                    None => self.line("}"),
                    Some(e) => {
                        self.line("} else {");
                        self.indent += 1;
                        self.stmts(e);
                        self.indent -= 1;
                        self.line("}");
                    }
                }
            }
            Stmt::ForNeighbors { var, set_index, body } => {
                let k = set_index;
                let c = format!("nb_{var}");
                self.line(&format!(
                    "for (var {c}: u32 = nb_off_{k}[i]; {c} < nb_off_{k}[i + 1u]; {c} = {c} + 1u) {{"
                ));
                self.indent += 1;
                let name = self.local_name(*var);
                self.line(&format!("let {name}: u32 = nb_list_{k}[{c}];"));
                self.stmts(body);
                self.indent -= 1;
                self.line("}");
            }
            Stmt::ForRange { var, start, end, body } => {
                let ty = wgsl_type(self.locals[*var].ty).unwrap_or("u32");
                let one = if ty == "i32" { "1i" } else { "1u" };
                let name = self.local_name(*var);
                let s = self.expr(start);
                let e = self.expr(end);
                self.line("{");
                self.indent += 1;
                self.line(&format!("let end_{var}: {ty} = {e};"));
                self.line(&format!(
                    "for (var {name}: {ty} = {s}; {name} < end_{var}; {name} = {name} + {one}) {{"
                ));
                self.indent += 1;
                self.stmts(body);
                self.indent -= 1;
                self.line("}");
                self.indent -= 1;
                self.line("}");
            }
            Stmt::Break => self.line("break;"),
            Stmt::Continue => self.line("continue;"),
        }
    }

    pub fn expr(&self, e: &Expr) -> String {
        match &e.kind {
            ExprKind::LitFloat(v) => float_literal(*v),
            ExprKind::LitInt(v) => match e.ty {
                Ty::U32 => format!("{v}u"),
                Ty::I32 => format!("{v}i"),
                Ty::Real => float_literal(*v as f64),
                _ => format!("{v}"),
            },
            ExprKind::LitBool(b) => b.to_string(),
            ExprKind::Local(id) => self.local_name(*id),
            ExprKind::I => "i".to_string(),
            ExprKind::ParamValue(k) => format!("params.p_{}", self.params[*k].name),
            ExprKind::Pi => "PI".to_string(),
            ExprKind::Dim => "DIM".to_string(),
            ExprKind::Index(k, idx) => {
                let p = &self.params[*k];
                match p.kind {
                    Kind::Out | Kind::InOut => format!("o_{}", p.name),
                    _ => format!("f_{}[{}]", p.name, self.expr(idx)),
                }
            }
            ExprKind::PairRead(k, var) => format!("f_{}[nb_{var}]", self.params[*k].name),
            ExprKind::Unary(op, inner) => {
                let s = self.expr(inner);
                match op {
                    UnOp::Neg => format!("(-{s})"),
                    UnOp::Not if inner.ty == Ty::Bool => format!("(!{s})"),
                    UnOp::Not => format!("(~{s})"),
                }
            }
            ExprKind::Binary(op, l, r) => format!("({} {} {})", self.expr(l), op.symbol(), self.expr(r)),
            ExprKind::Paren(inner) => self.expr(inner),
            ExprKind::Cast(inner, to) => format!("{}({})", wgsl_type(*to).expect("cast target"), self.expr(inner)),
            ExprKind::Call(callee, args) => {
                let a: Vec<String> = args.iter().map(|x| self.expr(x)).collect();
                match callee {
                    Callee::Func(path) => {
                        let name = &path.segments.last().expect("a path has a segment").ident;
                        format!("fn_{name}({})", a.join(", "))
                    }
                    Callee::Builtin(b) => {
                        let name = match b {
                            Builtin::W => "w",
                            Builtin::GradW => "grad_w",
                            Builtin::DwDh => "dw_dh",
                            Builtin::Dot => "dot",
                            Builtin::Length => "length",
                            Builtin::LengthSquared => "length_squared",
                            Builtin::Normalize => "normalize_safe",
                            Builtin::MinImage => "min_image",
                            Builtin::VecZero => "vec_zero",
                            Builtin::Sqrt => "sqrt",
                            Builtin::Abs => "abs",
                            Builtin::Min => "min",
                            Builtin::Max => "max",
                            Builtin::Clamp => "clamp",
                            Builtin::Exp => "exp",
                            Builtin::Powf => "pow",
                            Builtin::Floor => "floor",
                            Builtin::Sdf => "sdf",
                            Builtin::SdfGrad => "sdf_grad",
                            Builtin::Component => "component",
                            Builtin::ToReal => "f32",
                            Builtin::ToU32 => "u32",
                            Builtin::ToI32 => "i32",
                            Builtin::Select => return format!("select({}, {}, {})", a[2], a[1], a[0]),
                            Builtin::ParticleCount => return "params.n".to_string(),
                        };
                        format!("{name}({})", a.join(", "))
                    }
                }
            }
        }
    }
}

/// The WGSL of a `#[func]`.
pub fn func_wgsl(f: &Func) -> String {
    let mut em = WgslEmitter::new(&[], &f.locals, 1);
    let args: Vec<String> = f
        .args
        .iter()
        .map(|id| {
            format!(
                "{}: {}",
                em.local_name(*id),
                wgsl_type(f.locals[*id].ty).expect("arg type")
            )
        })
        .collect();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "fn fn_{}({}) -> {} {{",
        f.name,
        args.join(", "),
        wgsl_type(f.ret).expect("ret")
    );
    em.stmts(&f.body);
    let t = em.expr(&f.tail);
    em.line(&format!("return {t};"));
    s.push_str(&em.finish());
    s.push('}');
    s
}
