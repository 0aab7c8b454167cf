//! Batched neighbour loops on the CPU: a `neighbors()` loop whose pair terms cost a division
//! or a square root runs in batches of `LANES` pairs, in two passes per batch. The first
//! computes every pair's terms (the loop's `let`s, the values it adds up, the conditions of
//! its conditional sums and the values it stores per pair) into small arrays, a loop without
//! loop-carried state that LLVM vectorises (eight or sixteen divisions and square roots per
//! instruction instead of one); the second adds them up pair by pair, in the list's order,
//! and stores the pair values. Each term is computed by the same operations as in the loop as
//! written and the sums run in the same order, so the results are the same, bit for bit.
//!
//! Cheap loops (a solver's velocity update: loads, multiplies, adds) are left as written:
//! there the second pass only adds memory traffic (twice as slow, measured).

use crate::emit_rust::{RustEmitter, col_ident, own_read_ident, pair_ident, visit_stmts};
use crate::ir::*;
use proc_macro2::TokenStream;
use quote::{format_ident, quote, quote_spanned};

/// Pairs per batch: one AVX-512 register of f32, two of AVX2.
const LANES: usize = 16;

/// What the first pass stores for one statement of the loop.
enum Term<'a> {
    /// A `let` of the loop: computed in the first pass only.
    Let(&'a Stmt),
    /// `place op= value`, added up in the second pass (under `cond`'s flag if `Some`).
    Sum {
        place: &'a Place,
        op: BinOp,
        value: &'a Expr,
        cond: Option<usize>,
        span: proc_macro2::Span,
    },
    /// `pair_out[j] = value`, stored in the second pass.
    PairStore { column: usize, value: &'a Expr },
    /// The condition of an `if` holding only sums (its flag's number).
    Cond { index: usize, cond: &'a Expr },
}

impl RustEmitter<'_> {
    /// The loop's statements as batch terms, or `None` where the loop must run as written: a
    /// statement other than immutable `let`s, `op=` sums into a local or an output at `i`,
    /// per-pair stores and `if`s (without `else`) holding only sums; a sum's target read in the
    /// loop; a read at a computed index (a lane past the end of a condition would read it); a
    /// `#[func]` or SDF call; a read at `i` of an array or another set's field (those at `i` of
    /// the own set's fields are read once before the loop); or no division or square root to gain from.
    fn batch_terms<'s>(&self, var: LocalId, body: &'s [Stmt]) -> Option<Vec<Term<'s>>> {
        let mut terms = Vec::new();
        let mut flags = 0;
        for s in body {
            match s {
                Stmt::Let { local, .. } if !self.locals[*local].mutable => terms.push(Term::Let(s)),
                Stmt::Assign {
                    place: Place::Pair(column, v),
                    op: None,
                    value,
                    ..
                } if *v == var => terms.push(Term::PairStore { column: *column, value }),
                Stmt::If { cond, then, els: None } => {
                    let index = flags;
                    flags += 1;
                    terms.push(Term::Cond { index, cond });
                    for t in then {
                        terms.push(self.sum_term(t, Some(index))?);
                    }
                }
                _ => terms.push(self.sum_term(s, None)?),
            }
        }
        // The sums' targets: read anywhere in the loop, the second pass would see other values.
        let mut targets = Vec::new();
        for t in &terms {
            if let Term::Sum { place, .. } = t {
                targets.push(match place {
                    Place::Local(id) => (Some(*id), None),
                    Place::Field(k) => (None, Some(*k)),
                    Place::Scatter(..) | Place::Pair(..) => return None,
                });
            }
        }
        let mut allowed = true;
        let mut costly = false;
        visit_stmts(body, &mut |e| match &e.kind {
            ExprKind::Local(id) if targets.iter().any(|t| t.0 == Some(*id)) => allowed = false,
            ExprKind::Index(k, idx) => {
                let at_neighbor = matches!(idx.kind, ExprKind::Local(v) if v == var);
                let p = &self.params[*k];
                let own = matches!(idx.kind, ExprKind::I) && p.kind == Kind::Field && p.set.is_none();
                let output = matches!(p.kind, Kind::Out | Kind::InOut);
                if targets.iter().any(|t| t.1 == Some(*k)) || !(output || own || (at_neighbor && p.kind == Kind::Field))
                {
                    allowed = false;
                }
            }
            ExprKind::Call(Callee::Func(_), _)
            | ExprKind::Call(Callee::Builtin(Builtin::Sdf | Builtin::SdfGrad), _) => allowed = false,
            ExprKind::Call(
                Callee::Builtin(
                    Builtin::W
                    | Builtin::GradW
                    | Builtin::DwDh
                    | Builtin::Sqrt
                    | Builtin::Length
                    | Builtin::Normalize
                    | Builtin::Exp
                    | Builtin::Powf,
                ),
                _,
            ) => costly = true,
            ExprKind::Binary(BinOp::Div, l, _) if matches!(l.ty, Ty::Real | Ty::Vec) => costly = true,
            _ => {}
        });
        (allowed && costly).then_some(terms)
    }

    /// `place op= value` as a sum term (flagged by `cond`), or `None`.
    fn sum_term<'s>(&self, s: &'s Stmt, cond: Option<usize>) -> Option<Term<'s>> {
        match s {
            Stmt::Assign {
                place: place @ (Place::Local(_) | Place::Field(_)),
                op: Some(op),
                value,
                span,
            } if value.ty.is_known() || value.ty == Ty::FlexInt => Some(Term::Sum {
                place,
                op: *op,
                value,
                cond,
                span: *span,
            }),
            _ => None,
        }
    }

    /// Whether the neighbour loop of `var` runs in batches (`batch_terms`).
    pub fn batches(&self, var: LocalId, body: &[Stmt]) -> bool {
        self.batch_terms(var, body).is_some()
    }

    /// The loop over neighbour `var`'s list range `__lo..__hi` of `__list` in batches, or
    /// `None` where it runs as written (`batch_terms`).
    pub fn batched_neighbor_loop(&self, var: LocalId, body: &[Stmt]) -> Option<TokenStream> {
        let terms = self.batch_terms(var, body)?;
        let mut own = Vec::new();
        visit_stmts(body, &mut |e| {
            if let ExprKind::Index(k, idx) = &e.kind
                && matches!(idx.kind, ExprKind::I)
                && self.params[*k].kind == Kind::Field
                && self.params[*k].set.is_none()
            {
                own.push(*k);
            }
        });
        own.sort_unstable();
        own.dedup();
        let own_reads = own.iter().map(|k| {
            let p = &self.params[*k];
            let (n, local) = (&p.name, own_read_ident(p));
            quote!(let #local = #n[i as usize];)
        });
        let em = RustEmitter {
            neighbor_vars: self.neighbor_vars.clone(),
            checked_range_vars: self.checked_range_vars.clone(),
            own_reads_hoisted: true,
            ..*self
        };
        let this = &em;
        let name = self.local(var);
        let pair = pair_ident(var);
        let lanes = LANES;
        let (mut declare, mut compute, mut apply) = (Vec::new(), Vec::new(), Vec::new());
        for (n, t) in terms.iter().enumerate() {
            let slot = format_ident!("__term{}", n);
            match t {
                Term::Let(s) => compute.push(this.stmt(s)),
                Term::Cond { index, cond } => {
                    let flag = format_ident!("__flag{}", index);
                    let c = this.expr(cond);
                    declare.push(quote!(let mut #flag = [false; #lanes];));
                    compute.push(quote!(#flag[__lane] = #c;));
                }
                Term::Sum {
                    place,
                    op,
                    value,
                    cond,
                    span,
                } => {
                    let (target, target_ty) = self.assign_target(place);
                    let ty = if value.ty.is_known() { value.ty } else { target_ty };
                    let (t, zero) = (self.ty(ty)?, self.zero(ty));
                    let v = this.expr(value);
                    declare.push(quote!(let mut #slot: [#t; #lanes] = [#zero; #lanes];));
                    compute.push(quote_spanned!(*span=> #slot[__lane] = #v;));
                    let combined = self.binary(*op, target.clone(), target_ty, quote!(#slot[__lane]), value.ty, *span);
                    let add = quote_spanned!(*span=> #target = #combined;);
                    apply.push(match cond {
                        Some(index) => {
                            let flag = format_ident!("__flag{}", index);
                            quote!(if #flag[__lane] { #add })
                        }
                        None => add,
                    });
                }
                Term::PairStore { column, value } => {
                    let p = &self.params[*column];
                    let col = col_ident(p);
                    let (t, zero) = (self.ty(p.ty)?, self.zero(p.ty));
                    let v = this.expr(value);
                    declare.push(quote!(let mut #slot: [#t; #lanes] = [#zero; #lanes];));
                    compute.push(quote!(#slot[__lane] = #v;));
                    apply.push(quote!(#col.write_pair(#pair, #slot[__lane]);));
                }
            }
        }
        Some(quote!({
            #(#own_reads)*
            let __total: usize = __list[__lo..__hi].len();
            let mut __done = 0usize;
            while __done < __total {
                let __count = (__total - __done).min(#lanes);
                #(#declare)*
                // Lanes past the batch's end repeat its last pair: real values, never added.
                for __lane in 0..#lanes {
                    let __k = __done + __lane.min(__count - 1);
                    let #pair: usize = __lo + __k;
                    // SAFETY: __k < __hi - __lo, and __lo..__hi lies in the list (checked above).
                    let #name: u32 = *unsafe { __list.get_unchecked(#pair) };
                    #(#compute)*
                }
                for __lane in 0..__count {
                    let #pair: usize = __lo + __done + __lane;
                    #(#apply)*
                }
                __done += __count;
            }
        }))
    }
}

/// The number of neighbour loops of `stmts` that run in batches.
pub fn batched_loops(em: &RustEmitter<'_>, stmts: &[Stmt]) -> u32 {
    let mut n = 0;
    for s in stmts {
        n += match s {
            Stmt::ForNeighbors { var, body, .. } => u32::from(em.batches(*var, body)) + batched_loops(em, body),
            Stmt::ForRange { body, .. } => batched_loops(em, body),
            Stmt::If { then, els, .. } => batched_loops(em, then) + els.as_deref().map_or(0, |e| batched_loops(em, e)),
            _ => 0,
        };
    }
    n
}
