//! IR -> the CPU implementation: a generic Rust function over the scalar `__S`, the
//! dimension `__D` and the SPH kernel function `__K`, run by `CpuLaunch::for_each_out`.

use crate::ir::*;
use proc_macro2::{Literal, Span, TokenStream};
use quote::{format_ident, quote, quote_spanned};

pub struct RustEmitter<'a> {
    pub rt: &'a TokenStream,
    pub params: &'a [Param],
    pub locals: &'a [LocalInfo],
    /// The `neighbors()` loop variables: their loops check every list entry against the
    /// fields read at it once, so those reads are unchecked (`ForNeighbors` below).
    pub neighbor_vars: Vec<LocalId>,
    /// Range loop variables whose loop checked its whole range against the arrays and
    /// fields read at it (`ForRange` below): those reads are unchecked.
    pub checked_range_vars: Vec<LocalId>,
    /// Reads of the own set's fields at `i` are locals read once before the loop (a batched
    /// neighbour loop, pair_batch.rs: a bounds check in it would stop its vectorisation).
    pub own_reads_hoisted: bool,
}

/// Calls `f` on every expression of `stmts`, nested ones included.
pub(crate) fn visit_stmts(stmts: &[Stmt], f: &mut impl FnMut(&Expr)) {
    for s in stmts {
        match s {
            Stmt::Let { init, .. } => visit_expr(init, f),
            Stmt::Assign { place, value, .. } => {
                if let Place::Scatter(_, idx) = place {
                    visit_expr(idx, f);
                }
                visit_expr(value, f);
            }
            Stmt::If { cond, then, els } => {
                visit_expr(cond, f);
                visit_stmts(then, f);
                if let Some(e) = els {
                    visit_stmts(e, f);
                }
            }
            Stmt::ForNeighbors { body, .. } => visit_stmts(body, f),
            Stmt::ForRange { start, end, body, .. } => {
                visit_expr(start, f);
                visit_expr(end, f);
                visit_stmts(body, f);
            }
            Stmt::Break | Stmt::Continue => {}
        }
    }
}

fn visit_expr(e: &Expr, f: &mut impl FnMut(&Expr)) {
    f(e);
    match &e.kind {
        ExprKind::Index(_, idx) => visit_expr(idx, f),
        ExprKind::Unary(_, a) | ExprKind::Cast(a, _) | ExprKind::Paren(a) => visit_expr(a, f),
        ExprKind::Binary(_, a, b) => {
            visit_expr(a, f);
            visit_expr(b, f);
        }
        ExprKind::Call(_, args) => args.iter().for_each(|a| visit_expr(a, f)),
        _ => {}
    }
}

/// Sets `found` where `stmts` hold a loop.
fn visit_loops(stmts: &[Stmt], found: &mut bool) {
    for s in stmts {
        match s {
            Stmt::ForNeighbors { .. } | Stmt::ForRange { .. } => *found = true,
            Stmt::If { then, els, .. } => {
                visit_loops(then, found);
                if let Some(e) = els {
                    visit_loops(e, found);
                }
            }
            _ => {}
        }
    }
}

/// Every `neighbors()` loop variable of `stmts`.
pub fn neighbor_vars(stmts: &[Stmt]) -> Vec<LocalId> {
    let mut vars = Vec::new();
    fn walk(stmts: &[Stmt], vars: &mut Vec<LocalId>) {
        for s in stmts {
            match s {
                Stmt::ForNeighbors { var, body, .. } => {
                    vars.push(*var);
                    walk(body, vars);
                }
                Stmt::ForRange { body, .. } => walk(body, vars),
                Stmt::If { then, els, .. } => {
                    walk(then, vars);
                    if let Some(e) = els {
                        walk(e, vars);
                    }
                }
                _ => {}
            }
        }
    }
    walk(stmts, &mut vars);
    vars
}

pub(crate) fn out_ident(p: &Param) -> syn::Ident {
    format_ident!("__out_{}", p.name)
}
pub(crate) fn col_ident(p: &Param) -> syn::Ident {
    format_ident!("__col_{}", p.name)
}
/// The value of field `p` at `i`, read before a batched neighbour loop.
pub(crate) fn own_read_ident(p: &Param) -> syn::Ident {
    format_ident!("__own_{}", p.name)
}
/// The list position of neighbour loop variable `var` (a `usize`).
pub(crate) fn pair_ident(var: LocalId) -> syn::Ident {
    format_ident!("__pair{}", var)
}

/// A candidate loop of the neighbour search's rows pass (runtime/src/candidate_compaction.rs):
/// the loop variable j, then `let r = p - x[j]` (or `min_image(p - x[j], period)`),
/// `list[min(slot, spill)] = j` and `slot += select(dot(r, r) < bound, 1u32, 0u32)`, with
/// `p`, `bound` and `spill` locals the loop does not write.
struct CandidateLoop {
    point: LocalId,
    array: usize,
    wraps: bool,
    scatter: usize,
    slot: LocalId,
    spill: LocalId,
    bound: LocalId,
}

impl RustEmitter<'_> {
    pub fn ty(&self, t: Ty) -> Option<TokenStream> {
        let rt = self.rt;
        Some(match t {
            Ty::Real => quote!(__S),
            Ty::Vec => quote!(#rt::SVec<__S, __D>),
            Ty::U32 => quote!(u32),
            Ty::I32 => quote!(i32),
            Ty::Bool => quote!(bool),
            Ty::FlexInt | Ty::Unknown => return None,
        })
    }

    pub(crate) fn zero(&self, t: Ty) -> TokenStream {
        let rt = self.rt;
        match t {
            Ty::Real => quote!(<__S as #rt::Scalar>::ZERO),
            Ty::Vec => quote!(#rt::SVec::<__S, __D>::zero()),
            Ty::U32 => quote!(0u32),
            Ty::I32 => quote!(0i32),
            _ => quote!(0),
        }
    }

    /// The arrays and fields an innermost `u32` range loop reads at its variable `var`
    /// (none for a loop holding another loop: each copy would copy the inner one again).
    fn read_at_range_var(&self, var: LocalId, body: &[Stmt]) -> Vec<usize> {
        let mut nested = false;
        visit_loops(body, &mut nested);
        if nested || self.locals[var].ty != Ty::U32 || self.params.is_empty() {
            return Vec::new();
        }
        let mut read = Vec::new();
        visit_stmts(body, &mut |e| {
            if let ExprKind::Index(k, idx) = &e.kind
                && matches!(self.params[*k].kind, Kind::Field | Kind::Array)
                && matches!(idx.kind, ExprKind::Local(v) if v == var)
            {
                read.push(*k);
            }
        });
        read.sort_unstable();
        read.dedup();
        read
    }

    fn candidate_loop(&self, var: LocalId, body: &[Stmt]) -> Option<CandidateLoop> {
        let is_local = |e: &Expr, id: LocalId| matches!(e.kind, ExprKind::Local(v) if v == id);
        let local_of = |e: &Expr| match e.kind {
            ExprKind::Local(v) => Some(v),
            _ => None,
        };
        let [
            Stmt::Let { local: r, init },
            Stmt::Assign {
                place: Place::Scatter(scatter, at),
                op: None,
                value: stored,
                ..
            },
            Stmt::Assign {
                place: Place::Local(slot),
                op: Some(BinOp::Add),
                value: step,
                ..
            },
        ] = body
        else {
            return None;
        };
        let (difference, wraps) = match &init.kind {
            ExprKind::Call(Callee::Builtin(Builtin::MinImage), args) => (&args[0], true),
            _ => (init, false),
        };
        let ExprKind::Binary(BinOp::Sub, p, xj) = &difference.kind else {
            return None;
        };
        let ExprKind::Index(array, index) = &xj.kind else {
            return None;
        };
        let ExprKind::Call(Callee::Builtin(Builtin::Min), bounded) = &at.kind else {
            return None;
        };
        let ExprKind::Call(Callee::Builtin(Builtin::Select), choice) = &step.kind else {
            return None;
        };
        let ExprKind::Binary(BinOp::Lt, d2, bound) = &choice[0].kind else {
            return None;
        };
        let ExprKind::Call(Callee::Builtin(Builtin::Dot), rr) = &d2.kind else {
            return None;
        };
        let (point, spill, bound) = (local_of(p)?, local_of(&bounded[1])?, local_of(bound)?);
        let shape = matches!(self.params[*array].kind, Kind::Array | Kind::Field)
            && self.params[*array].ty == Ty::Vec
            && self.params[*scatter].ty == Ty::U32
            && is_local(index, var)
            && is_local(stored, var)
            && is_local(&bounded[0], *slot)
            && rr.iter().all(|e| is_local(e, *r))
            && matches!(choice[1].kind, ExprKind::LitInt(1))
            && matches!(choice[2].kind, ExprKind::LitInt(0))
            && self.locals[point].ty == Ty::Vec
            && self.locals[bound].ty == Ty::Real
            && [point, spill, bound].iter().all(|&l| l != var && l != *r && l != *slot);
        shape.then_some(CandidateLoop {
            point,
            array: *array,
            wraps,
            scatter: *scatter,
            slot: *slot,
            spill,
            bound,
        })
    }

    pub fn stmts(&self, stmts: &[Stmt]) -> TokenStream {
        let items = stmts.iter().map(|s| self.stmt(s));
        quote!(#(#items)*)
    }

    pub(crate) fn local(&self, id: LocalId) -> syn::Ident {
        self.locals[id].name.clone()
    }

    /// The variable a local or output assignment writes, and its type.
    pub(crate) fn assign_target(&self, place: &Place) -> (TokenStream, Ty) {
        match place {
            Place::Local(id) => {
                let n = self.local(*id);
                (quote!(#n), self.locals[*id].ty)
            }
            Place::Field(k) => {
                let n = out_ident(&self.params[*k]);
                (quote!(#n), self.params[*k].ty)
            }
            Place::Scatter(..) | Place::Pair(..) => unreachable!("stores, not assignments to a variable"),
        }
    }

    pub(crate) fn stmt(&self, s: &Stmt) -> TokenStream {
        let rt = self.rt;
        match s {
            Stmt::Let { local, init } => {
                let info = &self.locals[*local];
                let name = self.local(*local);
                let m = info.mutable.then(|| quote!(mut));
                let e = self.expr(init);
                match self.ty(info.ty) {
                    Some(t) => quote_spanned!(init.span=> let #m #name: #t = #e;),
                    None => quote_spanned!(init.span=> let #m #name = #e;),
                }
            }
            Stmt::Assign { place, op, value, span } => {
                let v = self.expr(value);
                match place {
                    Place::Scatter(k, idx) => {
                        let name = &self.params[*k].name;
                        let i = self.expr(idx);
                        quote_spanned!(*span=> #name.store(#i, #v);)
                    }
                    Place::Pair(k, var) => {
                        let col = col_ident(&self.params[*k]);
                        let pair = pair_ident(*var);
                        quote_spanned!(*span=> #col.write_pair(#pair, #v);)
                    }
                    Place::Local(_) | Place::Field(_) => {
                        let (target, ty) = self.assign_target(place);
                        match op {
                            None => quote_spanned!(*span=> #target = #v;),
                            Some(op) => {
                                let combined = self.binary(*op, target.clone(), ty, v, value.ty, *span);
                                quote_spanned!(*span=> #target = #combined;)
                            }
                        }
                    }
                }
            }
            Stmt::If { cond, then, els } => {
                let c = self.expr(cond);
                let t = self.stmts(then);
                match els {
                    None => quote!(if #c { #t }),
                    Some(e) => {
                        let e = self.stmts(e);
                        quote!(if #c { #t } else { #e })
                    }
                }
            }
            Stmt::ForNeighbors { var, set_index, body } => {
                // The pair index runs along the list: `Pair`/`PairOut` columns are parallel to it.
                let name = self.local(*var);
                let pair = pair_ident(*var);
                let nb = format_ident!("__nb{}", set_index);
                let b = self.stmts(body);
                // The fields read at the neighbour and the pair columns read at its pair: a
                // check of the list's largest entry (`NeighborCsr::top`) and of the particle's
                // range against their lengths makes the reads in the loop unchecked (a third
                // of the instructions of a solver's pair loop).
                let (mut fields, mut pairs) = (Vec::new(), Vec::new());
                visit_stmts(body, &mut |e| match &e.kind {
                    ExprKind::Index(k, idx)
                        if self.params[*k].kind == Kind::Field
                            && matches!(idx.kind, ExprKind::Local(v) if v == *var) =>
                    {
                        fields.push(*k)
                    }
                    ExprKind::PairRead(k, v) if v == var => pairs.push(*k),
                    _ => {}
                });
                fields.sort_unstable();
                fields.dedup();
                pairs.sort_unstable();
                pairs.dedup();
                let fields = fields.iter().map(|k| &self.params[*k].name);
                let pairs = pairs.iter().map(|k| &self.params[*k].name);
                // A loop with costly pair terms runs in batches (pair_batch.rs), the same bits.
                let run = match self.batched_neighbor_loop(*var, body) {
                    Some(batched) => batched,
                    None => quote!(for (#pair, #name) in (__lo..__hi).zip(__list[__lo..__hi].iter().copied()) { #b }),
                };
                quote!({
                    let (__lo, __hi) = #nb.range(i);
                    let __list = #nb.list();
                    #( #rt::cpu_launch::neighbors_within(#nb.top(), #fields.len()); )*
                    #( #rt::cpu_launch::pairs_within(__hi, #pairs.len()); )*
                    #run
                })
            }
            Stmt::ForRange { var, start, end, body } => {
                let name = self.local(*var);
                let s = self.expr(start);
                let e = self.expr(end);
                let checked = self.stmts(body);
                let read = self.read_at_range_var(*var, body);
                if read.is_empty() {
                    return quote!(for #name in (#s)..(#e) { #checked });
                }
                // An innermost loop reading arrays at its variable runs unchecked when its
                // whole range lies within them (the candidate loops of the neighbour search:
                // a bounds check per candidate), else as written, so a read past an array
                // fails where it did.
                let mut inner = RustEmitter {
                    checked_range_vars: self.checked_range_vars.clone(),
                    neighbor_vars: self.neighbor_vars.clone(),
                    ..*self
                };
                inner.checked_range_vars.push(*var);
                let unchecked = inner.stmts(body);
                if let Some(c) = self.candidate_loop(*var, body) {
                    // The rows pass of the neighbour search: eight or sixteen candidates at a
                    // time on the x86-64-v3 and v4 copies (runtime/src/candidate_compaction.rs),
                    // the same bits.
                    let (x, list) = (&self.params[c.array].name, &self.params[c.scatter].name);
                    let (point, bound) = (self.local(c.point), self.local(c.bound));
                    let (slot, spill) = (self.local(c.slot), self.local(c.spill));
                    let unwrapped = if c.wraps { quote!(!__PERIODIC) } else { quote!(true) };
                    return quote!({
                        let (__start, __end): (u32, u32) = ((#s), (#e));
                        if __start >= __end || (__end as usize) <= #x.len() {
                            let __vector = if #unwrapped {
                                // SAFETY: a launch runs the x86-64-v3 and v4 copies only on a CPU
                                // with their features, as the body copies' dispatch does.
                                unsafe { #rt::candidate_compaction::append_within(__copy, #x, #point, #bound, (__start, __end), #slot, #spill, &#list) }
                            } else {
                                None
                            };
                            match __vector {
                                Some(__slot) => #slot = __slot,
                                None => for #name in __start..__end { #unchecked },
                            }
                        } else {
                            for #name in __start..__end { #checked }
                        }
                    });
                }
                let arrays = read.iter().map(|k| &self.params[*k].name);
                quote!({
                    let (__start, __end): (u32, u32) = ((#s), (#e));
                    if __start >= __end || (#( (__end as usize) <= #arrays.len() )&&*) {
                        for #name in __start..__end { #unchecked }
                    } else {
                        for #name in __start..__end { #checked }
                    }
                })
            }
            Stmt::Break => quote!(break;),
            Stmt::Continue => quote!(continue;),
        }
    }

    pub(crate) fn binary(&self, op: BinOp, l: TokenStream, lt: Ty, r: TokenStream, rt_: Ty, span: Span) -> TokenStream {
        let rt = self.rt;
        let int = matches!(lt, Ty::U32 | Ty::I32) && (rt_.is_int() || matches!(op, BinOp::Shl | BinOp::Shr));
        if int {
            // WGSL integer semantics: wrapping arithmetic, x / 0 = x, x % 0 = 0, shifts mod 32.
            let f = match op {
                BinOp::Add => Some(quote!(dsl_add)),
                BinOp::Sub => Some(quote!(dsl_sub)),
                BinOp::Mul => Some(quote!(dsl_mul)),
                BinOp::Div => Some(quote!(dsl_div)),
                BinOp::Rem => Some(quote!(dsl_rem)),
                BinOp::Shl => Some(quote!(dsl_shl)),
                BinOp::Shr => Some(quote!(dsl_shr)),
                _ => None,
            };
            if let Some(f) = f {
                return quote_spanned!(span=> #rt::dsl::DslInt::#f(#l, #r));
            }
        }
        let o = match op {
            BinOp::Add => quote!(+),
            BinOp::Sub => quote!(-),
            BinOp::Mul => quote!(*),
            BinOp::Div => quote!(/),
            BinOp::Rem => quote!(%),
            BinOp::BitAnd => quote!(&),
            BinOp::BitOr => quote!(|),
            BinOp::BitXor => quote!(^),
            BinOp::Shl => quote!(<<),
            BinOp::Shr => quote!(>>),
            BinOp::And => quote!(&&),
            BinOp::Or => quote!(||),
            BinOp::Eq => quote!(==),
            BinOp::Ne => quote!(!=),
            BinOp::Lt => quote!(<),
            BinOp::Le => quote!(<=),
            BinOp::Gt => quote!(>),
            BinOp::Ge => quote!(>=),
        };
        quote_spanned!(span=> (#l #o #r))
    }

    pub fn expr(&self, e: &Expr) -> TokenStream {
        let rt = self.rt;
        let span = e.span;
        match &e.kind {
            ExprKind::LitFloat(v) => {
                let lit = Literal::f64_suffixed(*v);
                quote_spanned!(span=> <__S as #rt::Scalar>::from_f64(#lit))
            }
            ExprKind::LitInt(v) => match e.ty {
                Ty::U32 => {
                    let lit = Literal::u32_suffixed(*v as u32);
                    quote_spanned!(span=> #lit)
                }
                Ty::I32 => {
                    let lit = Literal::i64_unsuffixed(*v as i64);
                    quote_spanned!(span=> (#lit as i32))
                }
                Ty::Real => {
                    let lit = Literal::f64_suffixed(*v as f64);
                    quote_spanned!(span=> <__S as #rt::Scalar>::from_f64(#lit))
                }
                _ => {
                    let lit = Literal::u64_unsuffixed(*v);
                    quote_spanned!(span=> #lit)
                }
            },
            ExprKind::LitBool(b) => quote_spanned!(span=> #b),
            ExprKind::Local(id) => {
                let n = self.local(*id);
                quote_spanned!(span=> #n)
            }
            ExprKind::I => quote_spanned!(span=> i),
            ExprKind::ParamValue(k) => {
                let n = &self.params[*k].name;
                quote_spanned!(span=> #n)
            }
            ExprKind::Pi => quote_spanned!(span=> <__S as #rt::Scalar>::PI),
            ExprKind::Dim => quote_spanned!(span=> (__D as u32)),
            ExprKind::Index(k, idx) => {
                let p = &self.params[*k];
                match p.kind {
                    Kind::Out | Kind::InOut => {
                        let n = out_ident(p);
                        quote_spanned!(span=> #n)
                    }
                    Kind::Field if matches!(idx.kind, ExprKind::Local(v) if self.neighbor_vars.contains(&v)) => {
                        let n = &p.name;
                        let i = self.expr(idx);
                        // SAFETY: the neighbour loop checked every entry of its range against
                        // this field's length (`neighbors_within`).
                        quote_spanned!(span=> (*unsafe { #n.get_unchecked((#i) as usize) }))
                    }
                    Kind::Field if self.own_reads_hoisted && p.set.is_none() && matches!(idx.kind, ExprKind::I) => {
                        let n = own_read_ident(p);
                        quote_spanned!(span=> #n)
                    }
                    Kind::Field | Kind::Array if matches!(idx.kind, ExprKind::Local(v) if self.checked_range_vars.contains(&v)) =>
                    {
                        let n = &p.name;
                        let i = self.expr(idx);
                        // SAFETY: the range loop of this variable runs this branch only when
                        // its end is within this array's length.
                        quote_spanned!(span=> (*unsafe { #n.get_unchecked((#i) as usize) }))
                    }
                    _ => {
                        let n = &p.name;
                        let i = self.expr(idx);
                        quote_spanned!(span=> #n[(#i) as usize])
                    }
                }
            }
            ExprKind::PairRead(k, var) => {
                let n = &self.params[*k].name;
                let pair = pair_ident(*var);
                // SAFETY: the pair lies in the loop's range, checked against this column's
                // length (`pairs_within`).
                quote_spanned!(span=> (*unsafe { #n.get_unchecked(#pair) }))
            }
            ExprKind::Unary(op, inner) => {
                let s = self.expr(inner);
                match op {
                    UnOp::Neg if inner.ty == Ty::I32 => quote_spanned!(span=> (#s).wrapping_neg()),
                    UnOp::Neg => quote_spanned!(span=> (-(#s))),
                    UnOp::Not => quote_spanned!(span=> (!(#s))),
                }
            }
            ExprKind::Binary(op, l, r) => {
                let a = self.expr(l);
                let b = self.expr(r);
                self.binary(*op, a, l.ty, b, r.ty, span)
            }
            ExprKind::Paren(inner) => {
                let s = self.expr(inner);
                quote_spanned!(span=> (#s))
            }
            ExprKind::Cast(inner, to) => self.cast(inner, *to, span),
            ExprKind::Call(callee, args) => {
                let a: Vec<TokenStream> = args.iter().map(|x| self.expr(x)).collect();
                match callee {
                    Callee::Func(path) => quote_spanned!(span=> #path::<__S, __D, __K>(#(#a),*)),
                    Callee::Builtin(b) => self.builtin(*b, args, &a, span),
                }
            }
        }
    }

    fn cast(&self, inner: &Expr, to: Ty, span: Span) -> TokenStream {
        let rt = self.rt;
        let s = self.expr(inner);
        match to {
            Ty::Real => quote_spanned!(span=> #rt::dsl::DslCast::dsl_to_real::<__S>(#s)),
            Ty::U32 => quote_spanned!(span=> #rt::dsl::DslCast::dsl_to_u32(#s)),
            Ty::I32 => quote_spanned!(span=> #rt::dsl::DslCast::dsl_to_i32(#s)),
            _ => s,
        }
    }

    fn builtin(&self, b: Builtin, args: &[Expr], a: &[TokenStream], span: Span) -> TokenStream {
        let rt = self.rt;
        let scalar = quote!(<__S as #rt::Scalar>);
        let kern = quote!(<__K as #rt::SphKernelFn>);
        match b {
            Builtin::W => {
                let (r, h) = (&a[0], &a[1]);
                quote_spanned!(span=> #kern::w::<__S, __D>(#r, #h))
            }
            Builtin::GradW => {
                let (r, h) = (&a[0], &a[1]);
                quote_spanned!(span=> #kern::grad_w::<__S, __D>(#r, #h))
            }
            Builtin::DwDh => {
                let (r, h) = (&a[0], &a[1]);
                quote_spanned!(span=> #kern::dw_dh::<__S, __D>(#r, #h))
            }
            Builtin::Dot => {
                let (x, y) = (&a[0], &a[1]);
                quote_spanned!(span=> #rt::SVec::dot(#x, #y))
            }
            Builtin::Length => {
                let x = &a[0];
                quote_spanned!(span=> #rt::SVec::length(#x))
            }
            Builtin::LengthSquared => {
                let x = &a[0];
                quote_spanned!(span=> #rt::SVec::length_squared(#x))
            }
            Builtin::Normalize => {
                let x = &a[0];
                quote_spanned!(span=> #rt::SVec::normalize(#x))
            }
            Builtin::MinImage => {
                // `__PERIODIC` is false for a launch whose `period` is zero: no wrap at all.
                let (r, period) = (&a[0], &a[1]);
                quote_spanned!(span=> { let __r = #r; if __PERIODIC { #rt::SVec::min_image(__r, #period) } else { __r } })
            }
            Builtin::VecZero => quote_spanned!(span=> #rt::SVec::<__S, __D>::zero()),
            Builtin::Sqrt => {
                let x = &a[0];
                quote_spanned!(span=> #scalar::sqrt(#x))
            }
            Builtin::Exp => {
                let x = &a[0];
                quote_spanned!(span=> #scalar::exp(#x))
            }
            Builtin::Floor => {
                let x = &a[0];
                quote_spanned!(span=> #scalar::floor(#x))
            }
            Builtin::Powf => {
                let (x, y) = (&a[0], &a[1]);
                quote_spanned!(span=> #scalar::powf(#x, #y))
            }
            Builtin::Abs => {
                let x = &a[0];
                quote_spanned!(span=> #rt::dsl::DslNum::dsl_abs(#x))
            }
            Builtin::Min => {
                let (x, y) = (&a[0], &a[1]);
                quote_spanned!(span=> #rt::dsl::DslNum::dsl_min(#x, #y))
            }
            Builtin::Max => {
                let (x, y) = (&a[0], &a[1]);
                quote_spanned!(span=> #rt::dsl::DslNum::dsl_max(#x, #y))
            }
            Builtin::Clamp => {
                let (x, lo, hi) = (&a[0], &a[1], &a[2]);
                quote_spanned!(span=> #rt::dsl::DslNum::dsl_clamp(#x, #lo, #hi))
            }
            Builtin::Select => {
                let (c, x, y) = (&a[0], &a[1], &a[2]);
                quote_spanned!(span=> (if #c { #x } else { #y }))
            }
            Builtin::Sdf => {
                let p = &a[0];
                quote_spanned!(span=> __sdf.distance::<__S, __D>(#p))
            }
            Builtin::SdfGrad => {
                let p = &a[0];
                quote_spanned!(span=> __sdf.gradient::<__S, __D>(#p))
            }
            Builtin::Component => {
                let (v, k) = (&a[0], &a[1]);
                quote_spanned!(span=> #rt::SVec::component(#v, #k))
            }
            Builtin::ParticleCount => quote_spanned!(span=> __n),
            Builtin::ToReal => self.cast(&args[0], Ty::Real, span),
            Builtin::ToU32 => self.cast(&args[0], Ty::U32, span),
            Builtin::ToI32 => self.cast(&args[0], Ty::I32, span),
        }
    }
}

impl<'a> RustEmitter<'a> {
    /// The emitter of kernel `k`'s body.
    fn for_kernel(k: &'a Kernel, rt: &'a TokenStream) -> Self {
        RustEmitter {
            rt,
            params: &k.params,
            locals: &k.locals,
            neighbor_vars: neighbor_vars(&k.body),
            checked_range_vars: Vec::new(),
            own_reads_hoisted: false,
        }
    }
}

/// The number of the kernel's loops the CPU code runs in batches (pair_batch.rs).
pub fn batched_loop_count(k: &Kernel, rt: &TokenStream) -> u32 {
    crate::pair_batch::batched_loops(&RustEmitter::for_kernel(k, rt), &k.body)
}

/// The generated CPU function pair of a kernel.
pub fn kernel_cpu(
    k: &Kernel,
    rt: &TokenStream,
    cpu_name: &syn::Ident,
    body_name: &syn::Ident,
) -> syn::Result<TokenStream> {
    let em = RustEmitter::for_kernel(k, rt);
    let mut bind = Vec::new();
    let mut outs = Vec::new();
    let mut out_init = Vec::new();
    let mut out_vals = Vec::new();
    // Bindings the per-particle closure copies into its own locals: captured by reference,
    // their slices and values would be reloaded from memory after every store in a loop.
    let mut copied = Vec::new();
    for (idx, p) in k.params.iter().enumerate() {
        let name = &p.name;
        let getter = match (p.kind, p.ty) {
            (Kind::Field | Kind::Array | Kind::Pair, Ty::Real) => quote!(real),
            (Kind::Field | Kind::Array | Kind::Pair, Ty::Vec) => quote!(vec),
            (Kind::Field | Kind::Array | Kind::Pair, Ty::U32) => quote!(u32s),
            (Kind::Field | Kind::Array | Kind::Pair, _) => quote!(i32s),
            (Kind::Out | Kind::InOut | Kind::PairOut, Ty::Real) => quote!(real_out),
            (Kind::Out | Kind::InOut | Kind::PairOut, Ty::Vec) => quote!(vec_out),
            (Kind::Out | Kind::InOut | Kind::PairOut, Ty::U32) => quote!(u32_out),
            (Kind::Out | Kind::InOut | Kind::PairOut, _) => quote!(i32_out),
            (Kind::Scatter, Ty::U32) => quote!(u32_scatter),
            (Kind::Scatter, _) => quote!(i32_scatter),
            (Kind::Param, Ty::Real) => quote!(param_real),
            (Kind::Param, Ty::Vec) => quote!(param_vec),
            (Kind::Param, Ty::U32) => quote!(param_u32),
            (Kind::Param, _) => quote!(param_i32),
        };
        match p.kind {
            Kind::Out | Kind::InOut => {
                let col = col_ident(p);
                let out = out_ident(p);
                bind.push(quote!(let #col = __ctx.#getter(#idx);));
                outs.push(quote!(#col));
                let init = if p.kind == Kind::Out {
                    em.zero(p.ty)
                } else {
                    quote!(#col.get(i))
                };
                let t = em.ty(p.ty);
                out_init.push(quote!(let mut #out: #t = #init;));
                out_vals.push(quote!(#out));
            }
            // Local copies of the written views (`OutCol` and the scatter views are `Copy`).
            Kind::PairOut => {
                let col = col_ident(p);
                bind.push(quote!(let #col = *__ctx.#getter(#idx);));
                copied.push(col);
            }
            Kind::Scatter => {
                bind.push(quote!(let #name = *__ctx.#getter(#idx);));
                copied.push(name.clone());
            }
            _ => {
                bind.push(quote!(let #name = __ctx.#getter(#idx);));
                copied.push(name.clone());
            }
        }
    }
    if outs.len() > 8 {
        return Err(syn::Error::new(
            k.name.span(),
            "a kernel can write at most 8 per-particle fields",
        ));
    }
    for s in 0..k.neighbor_sets.len() {
        let nb = format_ident!("__nb{}", s);
        bind.push(quote!(let #nb = __ctx.neighbor_list(#s);));
        copied.push(nb);
    }
    bind.push(quote!(let __copy = __ctx.copy;));
    let rebind = quote!(#(let #copied = #copied;)* let __sdf = __sdf; let __n = __n; let __copy = __copy;);
    let body = em.stmts(&k.body);
    let run = match (&k.reduce, &k.tail) {
        (Some((op, ty)), Some(tail)) => {
            let t = em.expr(tail);
            let (identity, combine) = reduce_parts(rt, *op, *ty);
            let wrap = match ty {
                Ty::Real => quote!(Real),
                Ty::Vec => quote!(Vec),
                Ty::U32 => quote!(U32),
                _ => quote!(I32),
            };
            // The loops over a block's or a chunk's particles are written here, in the body,
            // so that they take its target features (`CpuLaunch::for_each_chunk`).
            quote! {
                let __value = |i: u32| { #rebind #body #t };
                let __combine = #combine;
                let __r = __ctx.reduce_blocks(#identity, __combine, |__lo: u32, __hi: u32| {
                    let mut __acc = #identity;
                    for i in __lo..__hi {
                        __acc = __combine(__acc, __value(i));
                    }
                    __acc
                });
                #rt::Reduced::#wrap(__r)
            }
        }
        _ => quote! {
            let __outs = (#(#outs,)*);
            let __each = |i: u32| {
                #rebind
                #(#out_init)*
                #body
                (#(#out_vals,)*)
            };
            __ctx.for_each_chunk(|__lo: u32, __hi: u32| {
                for i in __lo..__hi {
                    #rt::cpu_launch::OutSet::store(&__outs, i, __each(i));
                }
            });
            #rt::Reduced::None
        },
    };
    // One body per SPH kernel function, and for kernels that call `min_image` one with and
    // one without the periodic wrap (chosen by `CpuLaunch::periodic`).
    let dispatch = |body: &syn::Ident| {
        if k.uses_min_image {
            quote! {
                match (__ctx.sph_kernel, __ctx.periodic) {
                    (#rt::SphKernelKind::WendlandC4, false) => #body::<__S, __D, #rt::WendlandC4, false>(__ctx),
                    (#rt::SphKernelKind::WendlandC4, true) => #body::<__S, __D, #rt::WendlandC4, true>(__ctx),
                    (#rt::SphKernelKind::CubicSpline, false) => #body::<__S, __D, #rt::CubicSpline, false>(__ctx),
                    (#rt::SphKernelKind::CubicSpline, true) => #body::<__S, __D, #rt::CubicSpline, true>(__ctx),
                }
            }
        } else {
            quote! {
                match __ctx.sph_kernel {
                    #rt::SphKernelKind::WendlandC4 => #body::<__S, __D, #rt::WendlandC4, false>(__ctx),
                    #rt::SphKernelKind::CubicSpline => #body::<__S, __D, #rt::CubicSpline, false>(__ctx),
                }
            }
        }
    };
    // And each of them three times on x86-64 (f32 only, `Scalar::WIDE_COPIES`): for the
    // baseline (SSE2), x86-64-v3 and x86-64-v4, chosen by `CpuLaunch::copy`
    // (runtime/src/cpu_launch.rs, `KernelCopy`). Keep the feature lists in step with
    // `KernelCopy`'s detection.
    const V3: &str = "avx,avx2,fma,bmi1,bmi2,lzcnt,movbe,f16c,popcnt,sse3,ssse3,sse4.1,sse4.2";
    let v4_features = format!("{V3},avx512f,avx512bw,avx512cd,avx512dq,avx512vl");
    let body_v3_name = format_ident!("{}_x86_64_v3", body_name);
    let body_v4_name = format_ident!("{}_x86_64_v4", body_name);
    let baseline = dispatch(body_name);
    let v3 = dispatch(&body_v3_name);
    let v4 = dispatch(&body_v4_name);
    let function = |name: &syn::Ident, features: Option<&str>| {
        let target = features.map(|f| {
            quote! {
                #[cfg(target_arch = "x86_64")]
                #[target_feature(enable = #f)]
            }
        });
        quote! {
            #[doc(hidden)]
            #[allow(unused_mut, unused_variables, unused_parens, unused_braces, non_snake_case, clippy::all, clippy::pedantic)]
            #target
            #[inline(never)]
            fn #name<__S: #rt::Scalar, const __D: usize, __K: #rt::SphKernelFn, const __PERIODIC: bool>(__ctx: &#rt::CpuLaunch<'_, __S, __D>) -> #rt::Reduced<__S, __D>
            where
                __S: ::core::ops::Mul<#rt::SVec<__S, __D>, Output = #rt::SVec<__S, __D>>,
            {
                #(#bind)*
                let __sdf = __ctx.sdf;
                let __n = __ctx.n as u32;
                #run
            }
        }
    };
    let body_fn = function(body_name, None);
    let body_v3_fn = function(&body_v3_name, Some(V3));
    let body_v4_fn = function(&body_v4_name, Some(&v4_features));
    Ok(quote! {
        #[doc(hidden)]
        #[allow(clippy::all, clippy::pedantic)]
        fn #cpu_name<__S: #rt::Scalar, const __D: usize>(__ctx: &#rt::CpuLaunch<'_, __S, __D>) -> #rt::Reduced<__S, __D>
        where
            __S: ::core::ops::Mul<#rt::SVec<__S, __D>, Output = #rt::SVec<__S, __D>>,
        {
            #[cfg(target_arch = "x86_64")]
            if <__S as #rt::Scalar>::WIDE_COPIES {
                match __ctx.copy {
                    // SAFETY: the backend picks a copy only where the CPU has its features.
                    #rt::cpu_launch::KernelCopy::X86_64V4 => return unsafe { #v4 },
                    #rt::cpu_launch::KernelCopy::X86_64V3 => return unsafe { #v3 },
                    #rt::cpu_launch::KernelCopy::Baseline => {}
                }
            }
            #baseline
        }
        #body_fn
        #body_v3_fn
        #body_v4_fn
    })
}

fn reduce_parts(rt: &TokenStream, op: ReduceOp, ty: Ty) -> (TokenStream, TokenStream) {
    match (op, ty) {
        (ReduceOp::Sum, Ty::Real) => (quote!(<__S as #rt::Scalar>::ZERO), quote!(|a: __S, b: __S| a + b)),
        (ReduceOp::Sum, Ty::Vec) => (
            quote!(#rt::SVec::<__S, __D>::zero()),
            quote!(|a: #rt::SVec<__S, __D>, b: #rt::SVec<__S, __D>| a + b),
        ),
        (ReduceOp::Sum, Ty::U32) => (quote!(0u32), quote!(|a: u32, b: u32| a.wrapping_add(b))),
        (ReduceOp::Sum, _) => (quote!(0i32), quote!(|a: i32, b: i32| a.wrapping_add(b))),
        (ReduceOp::Max, Ty::Real) => (
            quote!(<__S as #rt::Scalar>::from_f64(f64::NEG_INFINITY)),
            quote!(|a: __S, b: __S| <__S as #rt::Scalar>::max(a, b)),
        ),
        (ReduceOp::Max, Ty::U32) => (quote!(0u32), quote!(|a: u32, b: u32| a.max(b))),
        (ReduceOp::Max, _) => (quote!(i32::MIN), quote!(|a: i32, b: i32| a.max(b))),
        (ReduceOp::Min, Ty::Real) => (
            quote!(<__S as #rt::Scalar>::from_f64(f64::INFINITY)),
            quote!(|a: __S, b: __S| <__S as #rt::Scalar>::min(a, b)),
        ),
        (ReduceOp::Min, Ty::U32) => (quote!(u32::MAX), quote!(|a: u32, b: u32| a.min(b))),
        (ReduceOp::Min, _) => (quote!(i32::MAX), quote!(|a: i32, b: i32| a.min(b))),
    }
}

/// The generated CPU function of a `#[func]`.
pub fn func_cpu(f: &Func, rt: &TokenStream) -> TokenStream {
    let em = RustEmitter {
        rt,
        params: &[],
        locals: &f.locals,
        neighbor_vars: Vec::new(),
        checked_range_vars: Vec::new(),
        own_reads_hoisted: false,
    };
    let args = f.args.iter().map(|id| {
        let n = &f.locals[*id].name;
        let t = em.ty(f.locals[*id].ty);
        quote!(#n: #t)
    });
    let ret = em.ty(f.ret);
    let body = em.stmts(&f.body);
    let tail = em.expr(&f.tail);
    let name = &f.name;
    let vis = &f.vis;
    let attrs = &f.attrs;
    quote! {
        #(#attrs)*
        #[allow(unused_mut, unused_variables, unused_parens, unused_braces, clippy::all, clippy::pedantic)]
        #[inline(always)]
        #vis fn #name<__S: #rt::Scalar, const __D: usize, __K: #rt::SphKernelFn>(#(#args),*) -> #ret
        where
            __S: ::core::ops::Mul<#rt::SVec<__S, __D>, Output = #rt::SVec<__S, __D>>,
        {
            #body
            #tail
        }
    }
}
