//! From `syn` to the kernel IR, with the DSL's checks. Every rejected construct is a
//! `syn::Error` spanned at the offending tokens and naming them.

use crate::builtins;
use crate::ir::*;
use proc_macro2::Span;
use quote::ToTokens;
use syn::spanned::Spanned;
use syn::{Error, Ident, Result};

fn err<T>(span: Span, msg: impl std::fmt::Display) -> Result<T> {
    Err(Error::new(span, msg))
}

fn tokens_of(t: &impl ToTokens) -> String {
    let s = t.to_token_stream().to_string();
    if s.len() > 60 { format!("{}...", &s[..57]) } else { s }
}

/// Which index an expression denotes, for the data-race and set checks.
#[derive(Clone, Copy, PartialEq, Eq)]
enum IndexClass {
    /// Exactly `i`.
    I,
    /// A neighbour loop variable of set `k`.
    Neighbor(usize),
    /// Any other `u32` expression.
    Computed,
}

pub struct Body {
    pub params: Vec<Param>,
    pub locals: Vec<LocalInfo>,
    scopes: Vec<Vec<(String, LocalId)>>,
    pub neighbor_sets: Vec<Option<Ident>>,
    pub uses_sdf: bool,
    pub uses_min_image: bool,
    pub funcs: Vec<syn::Path>,
    in_kernel: bool,
    loop_depth: usize,
}

impl Body {
    fn new(params: Vec<Param>, in_kernel: bool) -> Self {
        Body {
            params,
            locals: Vec::new(),
            scopes: vec![Vec::new()],
            neighbor_sets: Vec::new(),
            uses_sdf: false,
            uses_min_image: false,
            funcs: Vec::new(),
            in_kernel,
            loop_depth: 0,
        }
    }

    fn declare(&mut self, name: Ident, ty: Ty, mutable: bool, neighbor_of: Option<usize>) -> LocalId {
        let id = self.locals.len();
        let key = name.to_string();
        self.locals.push(LocalInfo {
            name,
            ty,
            mutable,
            neighbor_of,
        });
        self.scopes.last_mut().expect("a scope is open").push((key, id));
        id
    }

    fn lookup_local(&self, name: &str) -> Option<LocalId> {
        for scope in self.scopes.iter().rev() {
            if let Some((_, id)) = scope.iter().rev().find(|(n, _)| n == name) {
                return Some(*id);
            }
        }
        None
    }

    fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }

    fn with_scope<T>(&mut self, f: impl FnOnce(&mut Self) -> Result<T>) -> Result<T> {
        self.scopes.push(Vec::new());
        let r = f(self);
        self.scopes.pop();
        r
    }

    // ---------------------------------------------------------------- statements

    /// A block; `allow_tail` accepts a final expression without `;` (returned separately).
    fn block(&mut self, block: &syn::Block, allow_tail: bool) -> Result<(Vec<Stmt>, Option<Expr>)> {
        let mut out = Vec::new();
        let mut tail = None;
        let n = block.stmts.len();
        for (k, stmt) in block.stmts.iter().enumerate() {
            match stmt {
                syn::Stmt::Local(local) => out.push(self.let_stmt(local)?),
                syn::Stmt::Expr(e, semi) => {
                    let is_last = k + 1 == n;
                    if semi.is_none() && is_last && allow_tail && !is_statement_expr(e) {
                        tail = Some(self.expr(e)?);
                    } else {
                        if semi.is_none() && !is_statement_expr(e) {
                            return err(e.span(), format!("expected `;` after `{}`", tokens_of(e)));
                        }
                        out.push(self.stmt_expr(e)?);
                    }
                }
                syn::Stmt::Item(item) => {
                    return err(
                        item.span(),
                        format!("items are not supported in a kernel body: `{}`", tokens_of(item)),
                    );
                }
                syn::Stmt::Macro(m) => {
                    return err(
                        m.span(),
                        format!(
                            "macros are not supported in a kernel body: `{}!`",
                            tokens_of(&m.mac.path)
                        ),
                    );
                }
            }
        }
        Ok((out, tail))
    }

    fn stmts(&mut self, block: &syn::Block) -> Result<Vec<Stmt>> {
        self.with_scope(|b| b.block(block, false).map(|(s, _)| s))
    }

    fn let_stmt(&mut self, local: &syn::Local) -> Result<Stmt> {
        let (ident, mutable, annot) = match &local.pat {
            syn::Pat::Ident(p) => (p.ident.clone(), p.mutability.is_some(), None),
            syn::Pat::Type(pt) => match &*pt.pat {
                syn::Pat::Ident(p) => (p.ident.clone(), p.mutability.is_some(), Some(local_type(&pt.ty)?)),
                other => {
                    return err(
                        other.span(),
                        format!("unsupported pattern `{}`: bind one name", tokens_of(other)),
                    );
                }
            },
            other => {
                return err(
                    other.span(),
                    format!("unsupported pattern `{}`: bind one name", tokens_of(other)),
                );
            }
        };
        if let syn::Pat::Ident(p) = &local.pat
            && (p.by_ref.is_some() || p.subpat.is_some())
        {
            return err(p.span(), "unsupported pattern: bind one name");
        }
        if self.in_kernel && ident == "i" {
            return err(ident.span(), "`i` is the particle index and cannot be redeclared");
        }
        let Some(init) = &local.init else {
            return err(local.span(), format!("`let {ident}` needs an initial value"));
        };
        if let Some((_, d)) = &init.diverge {
            return err(d.span(), "`let ... else` is not supported");
        }
        let mut value = self.expr(&init.expr)?;
        let ty = match annot {
            Some(t) => {
                self.coerce(&mut value, t)?;
                t
            }
            None => value.ty,
        };
        if ty == Ty::Bool && mutable {
            // fine: mutable flags are allowed
        }
        let id = self.declare(ident, ty, mutable, None);
        Ok(Stmt::Let { local: id, init: value })
    }

    fn stmt_expr(&mut self, e: &syn::Expr) -> Result<Stmt> {
        match e {
            syn::Expr::Assign(a) => self.assign(&a.left, None, &a.right, a.span()),
            syn::Expr::Binary(b) if compound_op(&b.op).is_some() => {
                self.assign(&b.left, compound_op(&b.op), &b.right, b.span())
            }
            syn::Expr::If(i) => self.if_stmt(i),
            syn::Expr::ForLoop(f) => self.for_loop(f),
            syn::Expr::Break(b) => {
                if b.label.is_some() || b.expr.is_some() {
                    return err(b.span(), "`break` takes no label or value in a kernel");
                }
                if self.loop_depth == 0 {
                    return err(b.span(), "`break` outside of a loop");
                }
                Ok(Stmt::Break)
            }
            syn::Expr::Continue(c) => {
                if c.label.is_some() {
                    return err(c.span(), "`continue` takes no label in a kernel");
                }
                if self.loop_depth == 0 {
                    return err(c.span(), "`continue` outside of a loop");
                }
                Ok(Stmt::Continue)
            }
            syn::Expr::Return(r) => err(
                r.span(),
                "`return` is not supported in a kernel: every particle runs the whole body (use `if`)",
            ),
            syn::Expr::While(w) => err(
                w.while_token.span(),
                "`while` loops are not supported: use a bounded `for k in 0..n` with `break`",
            ),
            syn::Expr::Loop(l) => err(
                l.loop_token.span(),
                "`loop` is not supported: use a bounded `for k in 0..n` with `break`",
            ),
            syn::Expr::Block(b) => err(b.span(), "nested blocks are not supported; use `if` or a loop"),
            other => err(
                other.span(),
                format!(
                    "expression `{}` has no effect here: a statement must assign, branch or loop",
                    tokens_of(other)
                ),
            ),
        }
    }

    fn assign(&mut self, left: &syn::Expr, op: Option<BinOp>, right: &syn::Expr, span: Span) -> Result<Stmt> {
        let mut value = self.expr(right)?;
        match strip_paren(left) {
            syn::Expr::Path(p) if p.path.get_ident().is_some() => {
                let ident = p.path.get_ident().expect("checked");
                let name = ident.to_string();
                if let Some(id) = self.lookup_local(&name) {
                    let info = &self.locals[id];
                    if !info.mutable {
                        return err(
                            ident.span(),
                            format!("cannot assign to `{name}`: it is not declared `let mut`"),
                        );
                    }
                    let target = self.locals[id].ty;
                    let ty = self.assign_type(target, op, &mut value, ident.span())?;
                    if target == Ty::FlexInt && ty.is_known() {
                        self.locals[id].ty = ty;
                    }
                    return Ok(Stmt::Assign {
                        place: Place::Local(id),
                        op,
                        value,
                        span,
                    });
                }
                if let Some(k) = self.param_index(&name) {
                    let p = &self.params[k];
                    return err(
                        ident.span(),
                        format!(
                            "cannot assign to `{name}`: it is a `{}` parameter{}",
                            p.kind.name(),
                            if p.kind == Kind::Param {
                                ""
                            } else {
                                "; write an element, e.g. `name[i] = ...`"
                            }
                        ),
                    );
                }
                err(ident.span(), format!("cannot find local variable `{name}`"))
            }
            syn::Expr::Index(ix) => {
                let (k, name_span) = self.indexed_param(&ix.expr)?;
                let p = &self.params[k];
                let name = p.name.to_string();
                match p.kind {
                    Kind::Out | Kind::InOut => {
                        let class = self.index_class(&ix.index)?;
                        if class != IndexClass::I {
                            return err(
                                ix.index.span(),
                                format!(
                                    "`{name}` can only be written at `i` (the particle being computed), not at `{}`",
                                    tokens_of(&ix.index)
                                ),
                            );
                        }
                        if op.is_some() && p.kind == Kind::Out {
                            // Out starts at zero: `+=` is well defined and reads `name[i]`.
                        }
                        let target = p.ty;
                        self.assign_type(target, op, &mut value, name_span)?;
                        let p = &mut self.params[k];
                        p.written = true;
                        if op.is_some() {
                            p.read_at_i = true;
                        }
                        Ok(Stmt::Assign {
                            place: Place::Field(k),
                            op,
                            value,
                            span,
                        })
                    }
                    Kind::Scatter => {
                        if op.is_some() {
                            return err(
                                span,
                                format!(
                                    "`{name}` is a `Scatter` array: only plain `=` is allowed (a read-modify-write at a computed index is a race)"
                                ),
                            );
                        }
                        let pty = p.ty;
                        let mut index = self.expr(&ix.index)?;
                        self.coerce(&mut index, Ty::U32)?;
                        self.assign_type(pty, None, &mut value, name_span)?;
                        self.params[k].written = true;
                        Ok(Stmt::Assign {
                            place: Place::Scatter(k, index),
                            op: None,
                            value,
                            span,
                        })
                    }
                    Kind::PairOut => {
                        if op.is_some() {
                            return err(
                                span,
                                format!("`{name}` is a `PairOut`: only plain `=` is allowed (it cannot be read)"),
                            );
                        }
                        let var = self.pair_variable(&name, &ix.index)?;
                        let pty = p.ty;
                        self.assign_type(pty, None, &mut value, name_span)?;
                        self.params[k].written = true;
                        Ok(Stmt::Assign {
                            place: Place::Pair(k, var),
                            op: None,
                            value,
                            span,
                        })
                    }
                    Kind::Pair => err(
                        name_span,
                        format!(
                            "cannot write `{name}`: it is a read-only `Pair`; declare it `PairOut<{}>` to write it",
                            p.ty.name()
                        ),
                    ),
                    Kind::Field | Kind::Array => err(
                        name_span,
                        format!(
                            "cannot write `{name}`: it is a read-only `{}`; declare it `Out<{}>` or `InOut<{}>` to write it",
                            p.kind.name(),
                            p.ty.name(),
                            p.ty.name()
                        ),
                    ),
                    Kind::Param => err(name_span, format!("cannot write `{name}`: it is a `Param`")),
                }
            }
            other => err(other.span(), format!("cannot assign to `{}`", tokens_of(other))),
        }
    }

    /// Checks `target op= value` and returns the target's (possibly resolved) type.
    fn assign_type(&mut self, target: Ty, op: Option<BinOp>, value: &mut Expr, span: Span) -> Result<Ty> {
        match op {
            None => {
                if target.is_known() {
                    self.coerce(value, target)?;
                    Ok(target)
                } else if target == Ty::FlexInt && value.ty.is_known() {
                    if !value.ty.is_int() {
                        return err(value.span, format!("expected an integer, found `{}`", value.ty.name()));
                    }
                    Ok(value.ty)
                } else {
                    Ok(target)
                }
            }
            Some(op) => {
                if target.is_known() && value.ty == Ty::FlexInt {
                    let want = if matches!(op, BinOp::Mul | BinOp::Div) && target == Ty::Vec {
                        Ty::Real
                    } else {
                        target
                    };
                    let want = if matches!(op, BinOp::Shl | BinOp::Shr) {
                        Ty::U32
                    } else {
                        want
                    };
                    self.coerce(value, want)?;
                }
                let result = binary_type(op, target, value.ty, span)?;
                if target.is_known() && result.is_known() && result != target {
                    return err(
                        span,
                        format!(
                            "`{}=` would change the type from `{}` to `{}`",
                            op.symbol(),
                            target.name(),
                            result.name()
                        ),
                    );
                }
                Ok(if target.is_known() { target } else { result })
            }
        }
    }

    fn if_stmt(&mut self, i: &syn::ExprIf) -> Result<Stmt> {
        let mut cond = self.expr(&i.cond)?;
        self.coerce(&mut cond, Ty::Bool)?;
        let then = self.stmts(&i.then_branch)?;
        let els = match &i.else_branch {
            None => None,
            Some((_, e)) => match &**e {
                syn::Expr::Block(b) => Some(self.stmts(&b.block)?),
                syn::Expr::If(nested) => Some(vec![self.if_stmt(nested)?]),
                other => return err(other.span(), "unsupported `else` branch"),
            },
        };
        Ok(Stmt::If { cond, then, els })
    }

    fn for_loop(&mut self, f: &syn::ExprForLoop) -> Result<Stmt> {
        if let Some(l) = &f.label {
            return err(l.span(), "loop labels are not supported");
        }
        let var = match &*f.pat {
            syn::Pat::Ident(p) if p.mutability.is_none() && p.by_ref.is_none() => p.ident.clone(),
            other => {
                return err(
                    other.span(),
                    format!("unsupported loop pattern `{}`: bind one name", tokens_of(other)),
                );
            }
        };
        if self.in_kernel && var == "i" {
            return err(var.span(), "`i` is the particle index and cannot name a loop variable");
        }
        match strip_paren(&f.expr) {
            syn::Expr::Call(call) => {
                let fname = match &*call.func {
                    syn::Expr::Path(p) => p.path.get_ident().map(|i| i.to_string()),
                    _ => None,
                };
                let set = match fname.as_deref() {
                    Some("neighbors") | Some("neighbours") => {
                        if !call.args.is_empty() {
                            return err(
                                call.args.span(),
                                "`neighbors()` takes no arguments; use `neighbors_in(Set)` for another particle set",
                            );
                        }
                        None
                    }
                    Some("neighbors_in") | Some("neighbours_in") => {
                        if call.args.len() != 1 {
                            return err(
                                call.span(),
                                "`neighbors_in` takes one argument: the particle set, e.g. `neighbors_in(Boundary)`",
                            );
                        }
                        match &call.args[0] {
                            syn::Expr::Path(p) if p.path.get_ident().is_some() => {
                                Some(p.path.get_ident().expect("checked").clone())
                            }
                            other => {
                                return err(
                                    other.span(),
                                    format!("expected the name of a particle set, found `{}`", tokens_of(other)),
                                );
                            }
                        }
                    }
                    _ => {
                        return err(
                            call.func.span(),
                            format!(
                                "unsupported loop `for {var} in {}`: iterate `neighbors()`, `neighbors_in(Set)` or a range `a..b`",
                                tokens_of(&call.func)
                            ),
                        );
                    }
                };
                if !self.in_kernel {
                    return err(call.span(), "neighbour loops are only available in a `#[kernel]`");
                }
                let set_index = match self.neighbor_sets.iter().position(|s| *s == set) {
                    Some(k) => k,
                    None => {
                        self.neighbor_sets.push(set);
                        self.neighbor_sets.len() - 1
                    }
                };
                self.loop_depth += 1;
                let r = self.with_scope(|b| {
                    let id = b.declare(var, Ty::U32, false, Some(set_index));
                    let body = b.block(&f.body, false)?.0;
                    Ok(Stmt::ForNeighbors {
                        var: id,
                        set_index,
                        body,
                    })
                });
                self.loop_depth -= 1;
                r
            }
            syn::Expr::Range(r) => {
                if matches!(r.limits, syn::RangeLimits::Closed(_)) {
                    return err(r.span(), "inclusive ranges `a..=b` are not supported; use `a..b + 1`");
                }
                let (Some(start), Some(end)) = (&r.start, &r.end) else {
                    return err(r.span(), "a loop range needs both bounds: `a..b`");
                };
                let mut start = self.expr(start)?;
                let mut end = self.expr(end)?;
                let ty = match (start.ty, end.ty) {
                    (a, _) if a == Ty::U32 || a == Ty::I32 => a,
                    (_, b) if b == Ty::U32 || b == Ty::I32 => b,
                    (Ty::FlexInt, Ty::FlexInt) => Ty::U32,
                    (a, b) => {
                        let bad = if a.is_int() { &end } else { &start };
                        return err(
                            bad.span,
                            format!(
                                "loop bounds must be `u32` or `i32`, found `{}` and `{}`",
                                a.name(),
                                b.name()
                            ),
                        );
                    }
                };
                self.coerce(&mut start, ty)?;
                self.coerce(&mut end, ty)?;
                self.loop_depth += 1;
                let r = self.with_scope(|b| {
                    let id = b.declare(var, ty, false, None);
                    let body = b.block(&f.body, false)?.0;
                    Ok(Stmt::ForRange {
                        var: id,
                        start,
                        end,
                        body,
                    })
                });
                self.loop_depth -= 1;
                r
            }
            other => err(
                other.span(),
                format!(
                    "unsupported loop over `{}`: iterate `neighbors()`, `neighbors_in(Set)` or a range `a..b`",
                    tokens_of(other)
                ),
            ),
        }
    }

    // ---------------------------------------------------------------- expressions

    fn indexed_param(&self, base: &syn::Expr) -> Result<(usize, Span)> {
        match strip_paren(base) {
            syn::Expr::Path(p) if p.path.get_ident().is_some() => {
                let ident = p.path.get_ident().expect("checked");
                let name = ident.to_string();
                if let Some(k) = self.param_index(&name) {
                    if self.params[k].kind == Kind::Param {
                        return err(
                            ident.span(),
                            format!("`{name}` is a `Param` (one value), it cannot be indexed"),
                        );
                    }
                    return Ok((k, ident.span()));
                }
                if self.lookup_local(&name).is_some() {
                    return err(
                        ident.span(),
                        format!("`{name}` is a local variable, it cannot be indexed"),
                    );
                }
                err(
                    ident.span(),
                    format!("cannot find field `{name}` among the kernel's parameters"),
                )
            }
            other => err(
                other.span(),
                format!("only parameters can be indexed, not `{}`", tokens_of(other)),
            ),
        }
    }

    fn index_class(&self, e: &syn::Expr) -> Result<IndexClass> {
        if let syn::Expr::Path(p) = strip_paren(e)
            && let Some(ident) = p.path.get_ident()
        {
            let name = ident.to_string();
            if let Some(id) = self.lookup_local(&name) {
                if let Some(set) = self.locals[id].neighbor_of {
                    return Ok(IndexClass::Neighbor(set));
                }
                return Ok(IndexClass::Computed);
            }
            if name == "i" {
                return Ok(IndexClass::I);
            }
        }
        Ok(IndexClass::Computed)
    }

    /// The neighbour loop variable of the kernel's own set (`neighbors()`) that indexes the
    /// pair parameter `name`, or an error spanned at the index.
    fn pair_variable(&self, name: &str, index: &syn::Expr) -> Result<LocalId> {
        if let syn::Expr::Path(p) = strip_paren(index)
            && let Some(ident) = p.path.get_ident()
            && let Some(id) = self.lookup_local(&ident.to_string())
            && let Some(set) = self.locals[id].neighbor_of
            && self.neighbor_sets[set].is_none()
        {
            return Ok(id);
        }
        err(
            index.span(),
            format!(
                "`{name}` holds one value per neighbour pair: index it with the variable of a `for j in neighbors()` loop, not `{}`",
                tokens_of(index)
            ),
        )
    }

    fn read_index(&mut self, ix: &syn::ExprIndex) -> Result<Expr> {
        let (k, name_span) = self.indexed_param(&ix.expr)?;
        let class = self.index_class(&ix.index)?;
        let p = &self.params[k];
        let name = p.name.to_string();
        let idx_text = tokens_of(&ix.index);
        match p.kind {
            Kind::PairOut => {
                return err(
                    name_span,
                    format!("`{name}` is a `PairOut`: it can be written but not read"),
                );
            }
            Kind::Pair => {
                if !self.in_kernel {
                    return err(name_span, "fields can only be read in a `#[kernel]`");
                }
                let var = self.pair_variable(&name, &ix.index)?;
                let p = &mut self.params[k];
                p.read_at_other = true;
                return Ok(Expr {
                    kind: ExprKind::PairRead(k, var),
                    ty: p.ty,
                    span: ix.span(),
                });
            }
            Kind::Out | Kind::InOut if class != IndexClass::I => {
                return err(
                    ix.index.span(),
                    format!(
                        "data race: `{name}` is written by this kernel, so it can only be read at `i`, not at `{idx_text}`"
                    ),
                );
            }
            Kind::Scatter => {
                return err(
                    name_span,
                    format!("`{name}` is a `Scatter` array: it can be written but not read"),
                );
            }
            _ => {}
        }
        if !self.in_kernel {
            return err(name_span, "fields can only be read in a `#[kernel]`");
        }
        // The set a neighbour index belongs to must be the field's set.
        if let IndexClass::Neighbor(s) = class {
            let loop_set = self.neighbor_sets[s].as_ref().map(|i| i.to_string());
            let field_set = p.set.as_ref().map(|i| i.to_string());
            if loop_set != field_set {
                let describe = |s: &Option<String>| match s {
                    None => "the kernel's own particles".to_string(),
                    Some(t) => format!("set `{t}`"),
                };
                return err(
                    ix.index.span(),
                    format!(
                        "`{idx_text}` indexes {}, but `{name}` belongs to {}",
                        describe(&loop_set),
                        describe(&field_set)
                    ),
                );
            }
        }
        if class == IndexClass::I
            && let Some(tag) = &p.set
        {
            return err(
                ix.index.span(),
                format!(
                    "`{name}` belongs to set `{tag}`: index it with a neighbour from `neighbors_in({tag})`, not `i`"
                ),
            );
        }
        let mut index = self.expr(&ix.index)?;
        self.coerce(&mut index, Ty::U32)?;
        let p = &mut self.params[k];
        if class == IndexClass::I {
            p.read_at_i = true;
        } else {
            p.read_at_other = true;
        }
        Ok(Expr {
            kind: ExprKind::Index(k, Box::new(index)),
            ty: p.ty,
            span: ix.span(),
        })
    }

    fn expr(&mut self, e: &syn::Expr) -> Result<Expr> {
        let span = e.span();
        match e {
            syn::Expr::Lit(l) => lit_expr(&l.lit, span),
            syn::Expr::Paren(p) => {
                let inner = self.expr(&p.expr)?;
                let ty = inner.ty;
                Ok(Expr {
                    kind: ExprKind::Paren(Box::new(inner)),
                    ty,
                    span,
                })
            }
            syn::Expr::Group(g) => self.expr(&g.expr),
            syn::Expr::Path(p) => self.path_expr(p),
            syn::Expr::Index(ix) => self.read_index(ix),
            syn::Expr::Unary(u) => {
                let mut inner = self.expr(&u.expr)?;
                let (op, ty) = match u.op {
                    syn::UnOp::Neg(_) => {
                        if !matches!(inner.ty, Ty::Real | Ty::Vec | Ty::I32 | Ty::FlexInt | Ty::Unknown) {
                            return err(span, format!("cannot negate a `{}`", inner.ty.name()));
                        }
                        (UnOp::Neg, inner.ty)
                    }
                    syn::UnOp::Not(_) => {
                        if !matches!(inner.ty, Ty::Bool | Ty::U32 | Ty::I32 | Ty::Unknown) {
                            if inner.ty == Ty::FlexInt {
                                self.coerce(&mut inner, Ty::U32)?;
                            } else {
                                return err(
                                    span,
                                    format!("`!` needs a `bool` or an integer, found `{}`", inner.ty.name()),
                                );
                            }
                        }
                        (UnOp::Not, inner.ty)
                    }
                    syn::UnOp::Deref(_) => return err(span, "dereference `*` is not supported"),
                    _ => return err(span, format!("unsupported unary operator in `{}`", tokens_of(e))),
                };
                Ok(Expr {
                    kind: ExprKind::Unary(op, Box::new(inner)),
                    ty,
                    span,
                })
            }
            syn::Expr::Binary(b) => {
                if compound_op(&b.op).is_some() {
                    return err(span, format!("`{}` is a statement, not a value", tokens_of(e)));
                }
                let op = bin_op(&b.op).ok_or_else(|| Error::new(b.op.span(), "unsupported operator"))?;
                let mut l = self.expr(&b.left)?;
                let mut r = self.expr(&b.right)?;
                // Resolve integer literals from the other operand.
                if l.ty == Ty::FlexInt && r.ty.is_known() {
                    let want = flex_target(op, r.ty, true);
                    self.coerce(&mut l, want)?;
                } else if r.ty == Ty::FlexInt && l.ty.is_known() {
                    let want = flex_target(op, l.ty, false);
                    self.coerce(&mut r, want)?;
                }
                if matches!(op, BinOp::Shl | BinOp::Shr) && r.ty == Ty::FlexInt {
                    self.coerce(&mut r, Ty::U32)?;
                }
                let ty = binary_type(op, l.ty, r.ty, b.op.span())?;
                Ok(Expr {
                    kind: ExprKind::Binary(op, Box::new(l), Box::new(r)),
                    ty,
                    span,
                })
            }
            syn::Expr::Call(c) => self.call(c),
            syn::Expr::Cast(c) => {
                let to = local_type(&c.ty)?;
                if !matches!(to, Ty::Real | Ty::U32 | Ty::I32) {
                    return err(
                        c.ty.span(),
                        format!("cannot cast to `{}`: only `Real`, `u32` and `i32`", to.name()),
                    );
                }
                let mut inner = self.expr(&c.expr)?;
                if inner.ty == Ty::FlexInt {
                    let t = if to == Ty::Real { Ty::I32 } else { to };
                    self.coerce(&mut inner, t)?;
                }
                if matches!(inner.ty, Ty::Vec | Ty::Bool) {
                    return err(
                        c.expr.span(),
                        format!("cannot cast a `{}` to `{}`", inner.ty.name(), to.name()),
                    );
                }
                Ok(Expr {
                    kind: ExprKind::Cast(Box::new(inner), to),
                    ty: to,
                    span,
                })
            }
            syn::Expr::MethodCall(m) => err(
                m.method.span(),
                format!(
                    "method calls are not supported: `.{}()`; call a built-in function instead, e.g. `length(v)`",
                    m.method
                ),
            ),
            syn::Expr::Field(f) => err(
                f.span(),
                format!(
                    "field access `{}` is not supported; use `component(v, k)`",
                    tokens_of(f)
                ),
            ),
            syn::Expr::If(i) => err(
                i.if_token.span(),
                "`if` is a statement in kernels; for a value use `select(condition, a, b)`",
            ),
            syn::Expr::Reference(r) => err(r.span(), "references `&` are not supported in kernels"),
            syn::Expr::Closure(c) => err(c.span(), "closures are not supported in kernels"),
            syn::Expr::Macro(m) => err(
                m.span(),
                format!("macros are not supported in kernels: `{}!`", tokens_of(&m.mac.path)),
            ),
            syn::Expr::Tuple(t) => err(t.span(), "tuples are not supported in kernels"),
            syn::Expr::Array(a) => err(a.span(), "array literals are not supported in kernels"),
            syn::Expr::Struct(s) => err(s.span(), "struct literals are not supported in kernels"),
            syn::Expr::Range(r) => err(r.span(), "ranges are only allowed as the bounds of a `for` loop"),
            syn::Expr::Block(b) => err(b.span(), "block expressions are not supported in kernels"),
            syn::Expr::Unsafe(u) => err(u.span(), "`unsafe` is not supported in kernels"),
            other => err(
                other.span(),
                format!("unsupported expression `{}` in a kernel", tokens_of(other)),
            ),
        }
    }

    fn path_expr(&mut self, p: &syn::ExprPath) -> Result<Expr> {
        let span = p.span();
        let Some(ident) = p.path.get_ident() else {
            return err(
                span,
                format!(
                    "unsupported path `{}`; paths are only allowed for `#[func]` calls",
                    tokens_of(p)
                ),
            );
        };
        let name = ident.to_string();
        if let Some(id) = self.lookup_local(&name) {
            return Ok(Expr {
                kind: ExprKind::Local(id),
                ty: self.locals[id].ty,
                span,
            });
        }
        if let Some(k) = self.param_index(&name) {
            let prm = &self.params[k];
            if matches!(prm.kind, Kind::Pair | Kind::PairOut) {
                return err(
                    span,
                    format!(
                        "`{name}` is a per-pair `{}`: index it with a `neighbors()` loop variable, e.g. `{name}[j]`",
                        prm.kind.name()
                    ),
                );
            }
            if prm.kind != Kind::Param {
                return err(
                    span,
                    format!(
                        "`{name}` is a per-particle `{}`: index it, e.g. `{name}[i]`",
                        prm.kind.name()
                    ),
                );
            }
            return Ok(Expr {
                kind: ExprKind::ParamValue(k),
                ty: prm.ty,
                span,
            });
        }
        match name.as_str() {
            "i" if self.in_kernel => Ok(Expr {
                kind: ExprKind::I,
                ty: Ty::U32,
                span,
            }),
            "i" => err(span, "`i` (the particle index) is only available in a `#[kernel]`"),
            "PI" => Ok(Expr {
                kind: ExprKind::Pi,
                ty: Ty::Real,
                span,
            }),
            "DIM" => Ok(Expr {
                kind: ExprKind::Dim,
                ty: Ty::U32,
                span,
            }),
            _ => err(
                span,
                format!("cannot find `{name}`: not a local variable, a parameter, `i`, `PI` or `DIM`"),
            ),
        }
    }

    fn call(&mut self, c: &syn::ExprCall) -> Result<Expr> {
        let span = c.span();
        let path = match &*c.func {
            syn::Expr::Path(p) if p.qself.is_none() => p.path.clone(),
            other => return err(other.span(), format!("cannot call `{}`", tokens_of(other))),
        };
        let mut args = Vec::new();
        for a in &c.args {
            args.push(self.expr(a)?);
        }
        let single = path.get_ident().map(|i| i.to_string());
        if let Some(name) = &single {
            if let Some(b) = builtins::lookup(name) {
                return self.builtin_call(b, args, &c.func, span);
            }
            if builtins::NOT_BUILTINS.contains(&name.as_str()) {
                return err(
                    c.func.span(),
                    format!(
                        "unknown built-in `{name}`; the built-ins are: {}",
                        builtins::ALL.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
                    ),
                );
            }
            if self.lookup_local(name).is_some() || self.param_index(name).is_some() {
                return err(c.func.span(), format!("`{name}` is not a function"));
            }
        }
        if path.segments.iter().any(|s| !s.arguments.is_none()) {
            return err(path.span(), "generic arguments are not allowed on `#[func]` calls");
        }
        if !self.funcs.iter().any(|f| f == &path) {
            self.funcs.push(path.clone());
        }
        Ok(Expr {
            kind: ExprKind::Call(Callee::Func(path), args),
            ty: Ty::Unknown,
            span,
        })
    }

    fn builtin_call(&mut self, b: Builtin, mut args: Vec<Expr>, func: &syn::Expr, span: Span) -> Result<Expr> {
        let name = builtins::name(b);
        let want = builtins::arity(b);
        if args.len() != want {
            return err(
                func.span(),
                format!(
                    "built-in `{name}` takes {want} argument{}, {} given",
                    if want == 1 { "" } else { "s" },
                    args.len()
                ),
            );
        }
        if matches!(b, Builtin::Sdf | Builtin::SdfGrad) {
            if !self.in_kernel {
                return err(
                    func.span(),
                    format!("`{name}` needs the scene's boundary and is only available in a `#[kernel]`"),
                );
            }
            self.uses_sdf = true;
        }
        if b == Builtin::MinImage {
            // The CPU code is compiled twice, with and without the wrap, and picks one per
            // launch from the value of `period`: so the period must be that parameter.
            if !self.in_kernel {
                return err(func.span(), "`min_image` is only available in a `#[kernel]`");
            }
            let is_period = matches!(args[1].kind, ExprKind::ParamValue(k)
                if self.params[k].name == "period" && self.params[k].ty == Ty::Vec);
            if !is_period {
                return err(
                    args[1].span,
                    "the second argument of `min_image` must be the kernel's `period: Param<Vec>` parameter",
                );
            }
            self.uses_min_image = true;
        }
        if b == Builtin::ParticleCount && !self.in_kernel {
            return err(func.span(), "`particle_count()` is only available in a `#[kernel]`");
        }
        let types = builtins::arg_types(b);
        // Numeric-generic arguments: find the common type first.
        let generic: Vec<usize> = types
            .iter()
            .enumerate()
            .filter(|(_, t)| t.is_none())
            .map(|(k, _)| k)
            .collect();
        let common = generic.iter().map(|&k| args[k].ty).find(|t| t.is_known()).unwrap_or(
            if generic.iter().any(|&k| args[k].ty == Ty::Unknown) {
                Ty::Unknown
            } else {
                Ty::FlexInt
            },
        );
        for (k, t) in types.iter().enumerate() {
            match t {
                Some(t) => self.coerce(&mut args[k], *t).map_err(|_| {
                    Error::new(
                        args[k].span,
                        format!(
                            "argument {} of `{name}` must be `{}`, found `{}`",
                            k + 1,
                            t.name(),
                            args[k].ty.name()
                        ),
                    )
                })?,
                None => {
                    if common.is_known() {
                        self.coerce(&mut args[k], common).map_err(|_| {
                            Error::new(
                                args[k].span,
                                format!(
                                    "arguments of `{name}` must have one type: `{}` and `{}`",
                                    common.name(),
                                    args[k].ty.name()
                                ),
                            )
                        })?;
                    }
                    if !builtins::accepts_numeric(b, args[k].ty) {
                        return err(
                            args[k].span,
                            format!("`{name}` does not accept a `{}`", args[k].ty.name()),
                        );
                    }
                }
            }
        }
        if matches!(b, Builtin::ToReal | Builtin::ToU32 | Builtin::ToI32) && args[0].ty == Ty::FlexInt {
            self.coerce(&mut args[0], Ty::I32)?;
        }
        let tys: Vec<Ty> = args.iter().map(|a| a.ty).collect();
        let ty = match b {
            Builtin::Select => tys[1],
            _ => builtins::result_type(b, &tys),
        };
        Ok(Expr {
            kind: ExprKind::Call(Callee::Builtin(b), args),
            ty,
            span,
        })
    }

    /// Give `e` the type `want`: resolves integer literals and `FlexInt` locals; an error
    /// when the known type differs.
    pub fn coerce(&mut self, e: &mut Expr, want: Ty) -> Result<()> {
        if e.ty == want || want == Ty::Unknown || e.ty == Ty::Unknown {
            return Ok(());
        }
        if e.ty == Ty::FlexInt {
            match &mut e.kind {
                ExprKind::LitInt(v) if want == Ty::Real => {
                    e.kind = ExprKind::LitFloat(*v as f64);
                    e.ty = Ty::Real;
                    return Ok(());
                }
                ExprKind::LitInt(v) if want.is_int() => {
                    let limit = if want == Ty::U32 {
                        u32::MAX as u64
                    } else {
                        i32::MAX as u64
                    };
                    if *v > limit {
                        return err(e.span, format!("literal `{v}` does not fit `{}`", want.name()));
                    }
                    e.ty = want;
                    return Ok(());
                }
                ExprKind::Local(id) if want.is_int() => {
                    self.locals[*id].ty = want;
                    e.ty = want;
                    return Ok(());
                }
                ExprKind::Unary(UnOp::Neg, inner) if matches!(want, Ty::Real | Ty::I32) => {
                    self.coerce(inner, want)?;
                    e.ty = want;
                    return Ok(());
                }
                ExprKind::Paren(inner) => {
                    self.coerce(inner, want)?;
                    e.ty = want;
                    return Ok(());
                }
                ExprKind::Binary(op, l, r) if !op.is_comparison() => {
                    let (op, l, r) = (*op, l, r);
                    let shift = matches!(op, BinOp::Shl | BinOp::Shr);
                    self.coerce(l, want)?;
                    if !shift {
                        self.coerce(r, want)?;
                    }
                    e.ty = want;
                    return Ok(());
                }
                _ => {}
            }
        }
        err(e.span, format!("expected `{}`, found `{}`", want.name(), e.ty.name()))
    }
}

fn is_statement_expr(e: &syn::Expr) -> bool {
    matches!(
        e,
        syn::Expr::If(_) | syn::Expr::ForLoop(_) | syn::Expr::While(_) | syn::Expr::Loop(_) | syn::Expr::Block(_)
    )
}

fn strip_paren(e: &syn::Expr) -> &syn::Expr {
    match e {
        syn::Expr::Paren(p) => strip_paren(&p.expr),
        syn::Expr::Group(g) => strip_paren(&g.expr),
        other => other,
    }
}

/// The type an integer literal takes next to an operand of type `other`.
fn flex_target(op: BinOp, other: Ty, _literal_is_left: bool) -> Ty {
    match (op, other) {
        (BinOp::Shl | BinOp::Shr, _) => Ty::U32,
        (BinOp::Mul | BinOp::Div, Ty::Vec) => Ty::Real,
        (_, t) => t,
    }
}

fn lit_expr(lit: &syn::Lit, span: Span) -> Result<Expr> {
    match lit {
        syn::Lit::Float(f) => {
            let suffix = f.suffix();
            if !matches!(suffix, "" | "f32" | "f64") {
                return err(span, format!("unsupported literal suffix `{suffix}`"));
            }
            let v: f64 = f.base10_parse()?;
            if v.abs() > f32::MAX as f64 {
                return err(
                    span,
                    format!("literal `{v:e}` does not fit the f32 the GPU computes in"),
                );
            }
            Ok(Expr {
                kind: ExprKind::LitFloat(v),
                ty: Ty::Real,
                span,
            })
        }
        syn::Lit::Int(i) => {
            let v: u64 = i.base10_parse()?;
            let ty = match i.suffix() {
                "" => Ty::FlexInt,
                "u32" => Ty::U32,
                "i32" => Ty::I32,
                "f32" | "f64" => Ty::Real,
                s => {
                    return err(
                        span,
                        format!("unsupported integer type `{s}`: kernels use `u32` and `i32`"),
                    );
                }
            };
            if (ty == Ty::U32 && v > u32::MAX as u64) || (ty == Ty::I32 && v > i32::MAX as u64 + 1) {
                return err(span, format!("literal `{v}` does not fit `{}`", ty.name()));
            }
            if ty == Ty::Real {
                return Ok(Expr {
                    kind: ExprKind::LitFloat(v as f64),
                    ty,
                    span,
                });
            }
            Ok(Expr {
                kind: ExprKind::LitInt(v),
                ty,
                span,
            })
        }
        syn::Lit::Bool(b) => Ok(Expr {
            kind: ExprKind::LitBool(b.value),
            ty: Ty::Bool,
            span,
        }),
        other => err(span, format!("unsupported literal `{}`", tokens_of(other))),
    }
}

fn compound_op(op: &syn::BinOp) -> Option<BinOp> {
    use syn::BinOp as B;
    Some(match op {
        B::AddAssign(_) => BinOp::Add,
        B::SubAssign(_) => BinOp::Sub,
        B::MulAssign(_) => BinOp::Mul,
        B::DivAssign(_) => BinOp::Div,
        B::RemAssign(_) => BinOp::Rem,
        B::BitAndAssign(_) => BinOp::BitAnd,
        B::BitOrAssign(_) => BinOp::BitOr,
        B::BitXorAssign(_) => BinOp::BitXor,
        B::ShlAssign(_) => BinOp::Shl,
        B::ShrAssign(_) => BinOp::Shr,
        _ => return None,
    })
}

fn bin_op(op: &syn::BinOp) -> Option<BinOp> {
    use syn::BinOp as B;
    Some(match op {
        B::Add(_) => BinOp::Add,
        B::Sub(_) => BinOp::Sub,
        B::Mul(_) => BinOp::Mul,
        B::Div(_) => BinOp::Div,
        B::Rem(_) => BinOp::Rem,
        B::BitAnd(_) => BinOp::BitAnd,
        B::BitOr(_) => BinOp::BitOr,
        B::BitXor(_) => BinOp::BitXor,
        B::Shl(_) => BinOp::Shl,
        B::Shr(_) => BinOp::Shr,
        B::And(_) => BinOp::And,
        B::Or(_) => BinOp::Or,
        B::Eq(_) => BinOp::Eq,
        B::Ne(_) => BinOp::Ne,
        B::Lt(_) => BinOp::Lt,
        B::Le(_) => BinOp::Le,
        B::Gt(_) => BinOp::Gt,
        B::Ge(_) => BinOp::Ge,
        _ => return None,
    })
}

/// The result type of `l op r`, or an error naming the operator and the operand types.
pub fn binary_type(op: BinOp, l: Ty, r: Ty, span: Span) -> Result<Ty> {
    use Ty::*;
    let bad = || {
        err(
            span,
            format!(
                "operator `{}` is not defined for `{}` and `{}`",
                op.symbol(),
                l.name(),
                r.name()
            ),
        )
    };
    if l == Unknown || r == Unknown {
        if op.is_comparison() || matches!(op, BinOp::And | BinOp::Or) {
            return Ok(Bool);
        }
        // With one side unknown, the other decides unless `Real` scales a possible `Vec`.
        let known = if l == Unknown { r } else { l };
        let ambiguous = matches!(op, BinOp::Mul | BinOp::Div) && known == Real;
        return Ok(if known.is_known() && !ambiguous { known } else { Unknown });
    }
    match op {
        BinOp::And | BinOp::Or => {
            if l == Bool && r == Bool {
                Ok(Bool)
            } else {
                bad()
            }
        }
        BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge => match (l, r) {
            (a, b) if a == b && matches!(a, Real | U32 | I32 | FlexInt) => Ok(Bool),
            (Bool, Bool) if matches!(op, BinOp::Eq | BinOp::Ne) => Ok(Bool),
            _ => bad(),
        },
        BinOp::Add | BinOp::Sub => match (l, r) {
            (a, b) if a == b && matches!(a, Real | Vec | U32 | I32 | FlexInt) => Ok(a),
            _ => bad(),
        },
        BinOp::Mul => match (l, r) {
            (a, b) if a == b && matches!(a, Real | U32 | I32 | FlexInt) => Ok(a),
            (Real, Vec) | (Vec, Real) => Ok(Vec),
            (Vec, Vec) => err(span, "`Vec * Vec` is not defined: use `dot(a, b)`"),
            _ => bad(),
        },
        BinOp::Div => match (l, r) {
            (a, b) if a == b && matches!(a, Real | U32 | I32 | FlexInt) => Ok(a),
            (Vec, Real) => Ok(Vec),
            _ => bad(),
        },
        BinOp::Rem => match (l, r) {
            (a, b) if a == b && matches!(a, Real | U32 | I32 | FlexInt) => Ok(a),
            _ => bad(),
        },
        BinOp::BitAnd | BinOp::BitOr | BinOp::BitXor => match (l, r) {
            (a, b) if a == b && matches!(a, U32 | I32 | FlexInt) => Ok(a),
            (Bool, Bool) => Ok(Bool),
            _ => bad(),
        },
        BinOp::Shl | BinOp::Shr => match (l, r) {
            (a, U32 | FlexInt) if matches!(a, U32 | I32 | FlexInt) => Ok(a),
            _ => bad(),
        },
    }
}

/// A type written in a `let` annotation or a cast.
fn local_type(t: &syn::Type) -> Result<Ty> {
    if let syn::Type::Path(p) = t
        && p.qself.is_none()
        && let Some(ident) = p.path.get_ident()
    {
        match ident.to_string().as_str() {
            "Real" => return Ok(Ty::Real),
            "Vec" => return Ok(Ty::Vec),
            "u32" => return Ok(Ty::U32),
            "i32" => return Ok(Ty::I32),
            "bool" => return Ok(Ty::Bool),
            "f32" | "f64" => {
                return err(
                    t.span(),
                    format!("use `Real` instead of `{ident}`: the backend chooses the precision"),
                );
            }
            _ => {}
        }
    }
    err(
        t.span(),
        format!(
            "unsupported type `{}`: kernels use `Real`, `Vec`, `u32`, `i32` and `bool`",
            tokens_of(t)
        ),
    )
}

fn element_type(t: &syn::Type) -> Result<Ty> {
    let ty = local_type(t)?;
    if ty == Ty::Bool {
        return err(t.span(), "unsupported field type `bool`: use `u32`");
    }
    Ok(ty)
}

fn param_of(arg: &syn::FnArg) -> Result<Param> {
    let pt = match arg {
        syn::FnArg::Typed(pt) => pt,
        syn::FnArg::Receiver(r) => return err(r.span(), "kernels take no `self`"),
    };
    let name = match &*pt.pat {
        syn::Pat::Ident(p) if p.by_ref.is_none() && p.subpat.is_none() => {
            if p.mutability.is_some() {
                return err(
                    p.mutability.span(),
                    "kernel parameters cannot be `mut`: use `Out<..>` or `InOut<..>`",
                );
            }
            p.ident.clone()
        }
        other => {
            return err(
                other.span(),
                format!("unsupported parameter pattern `{}`", tokens_of(other)),
            );
        }
    };
    if name == "i" {
        return err(name.span(), "`i` is the particle index and cannot name a parameter");
    }
    let syn::Type::Path(tp) = &*pt.ty else {
        return err(
            pt.ty.span(),
            format!("unsupported parameter type `{}`", tokens_of(&pt.ty)),
        );
    };
    let seg = tp.path.segments.last().expect("a path has a segment");
    let kind = match seg.ident.to_string().as_str() {
        "Field" => Kind::Field,
        "Out" => Kind::Out,
        "InOut" => Kind::InOut,
        "Param" => Kind::Param,
        "Array" => Kind::Array,
        "Scatter" => Kind::Scatter,
        "Pair" => Kind::Pair,
        "PairOut" => Kind::PairOut,
        other => {
            return err(
                seg.ident.span(),
                format!(
                    "unsupported parameter kind `{other}`: use Field, Out, InOut, Param, Array, Scatter, Pair or PairOut"
                ),
            );
        }
    };
    let syn::PathArguments::AngleBracketed(ab) = &seg.arguments else {
        return err(
            seg.span(),
            format!("`{}` needs an element type, e.g. `{}<Real>`", kind.name(), kind.name()),
        );
    };
    let mut targs = ab.args.iter();
    let ty = match targs.next() {
        Some(syn::GenericArgument::Type(t)) => element_type(t)?,
        Some(other) => return err(other.span(), "expected an element type"),
        None => return err(ab.span(), "expected an element type"),
    };
    let set = match targs.next() {
        None => None,
        Some(syn::GenericArgument::Type(syn::Type::Path(sp)))
            if sp.path.get_ident().is_some() && kind == Kind::Field =>
        {
            Some(sp.path.get_ident().expect("checked").clone())
        }
        Some(other) if kind != Kind::Field => {
            return err(
                other.span(),
                format!("only `Field` can belong to another particle set, not `{}`", kind.name()),
            );
        }
        Some(other) => {
            return err(
                other.span(),
                "expected the name of a particle set, e.g. `Field<Vec, Boundary>`",
            );
        }
    };
    if let Some(extra) = targs.next() {
        return err(extra.span(), "too many type arguments");
    }
    if kind == Kind::Scatter && !matches!(ty, Ty::U32 | Ty::I32) {
        return err(
            ab.span(),
            format!(
                "`Scatter<{}>` is not supported: scatter arrays hold `u32` or `i32`",
                ty.name()
            ),
        );
    }
    Ok(Param {
        name,
        kind,
        ty,
        set,
        read_at_i: false,
        read_at_other: false,
        written: false,
    })
}

fn check_signature(sig: &syn::Signature, what: &str) -> Result<()> {
    if let Some(c) = &sig.constness {
        return err(c.span(), format!("a {what} cannot be `const`"));
    }
    if let Some(a) = &sig.asyncness {
        return err(a.span(), format!("a {what} cannot be `async`"));
    }
    if let Some(u) = &sig.unsafety {
        return err(u.span(), format!("a {what} cannot be `unsafe`"));
    }
    if !sig.generics.params.is_empty() {
        return err(
            sig.generics.span(),
            format!("a {what} cannot be generic: the backends instantiate it"),
        );
    }
    if let Some(v) = &sig.variadic {
        return err(v.span(), "variadic arguments are not supported");
    }
    Ok(())
}

pub fn parse_reduce(attr: proc_macro2::TokenStream) -> Result<Option<ReduceOp>> {
    if attr.is_empty() {
        return Ok(None);
    }
    let nv: syn::MetaNameValue = syn::parse2(attr)?;
    if !nv.path.is_ident("reduce") {
        return err(
            nv.path.span(),
            format!(
                "unknown kernel option `{}`: the only option is `reduce = sum | max | min`",
                tokens_of(&nv.path)
            ),
        );
    }
    let op = match &nv.value {
        syn::Expr::Path(p) if p.path.is_ident("sum") => ReduceOp::Sum,
        syn::Expr::Path(p) if p.path.is_ident("max") => ReduceOp::Max,
        syn::Expr::Path(p) if p.path.is_ident("min") => ReduceOp::Min,
        other => {
            return err(
                other.span(),
                format!("unknown reduction `{}`: use sum, max or min", tokens_of(other)),
            );
        }
    };
    Ok(Some(op))
}

pub fn parse_kernel(reduce: Option<ReduceOp>, f: &syn::ItemFn) -> Result<Kernel> {
    check_signature(&f.sig, "kernel")?;
    let mut params = Vec::new();
    for arg in &f.sig.inputs {
        let p = param_of(arg)?;
        if params.iter().any(|q: &Param| q.name == p.name) {
            return err(p.name.span(), format!("parameter `{}` is declared twice", p.name));
        }
        params.push(p);
    }
    let ret = match &f.sig.output {
        syn::ReturnType::Default => None,
        syn::ReturnType::Type(_, t) => Some((element_type(t)?, t.span())),
    };
    let reduce = match (reduce, ret) {
        (Some(op), Some((ty, span))) => {
            if ty == Ty::Vec && op != ReduceOp::Sum {
                return err(span, "a `Vec` can only be reduced with `sum`");
            }
            Some((op, ty))
        }
        (Some(_), None) => {
            return err(
                f.sig.span(),
                "a `reduce` kernel returns the per-particle value: add `-> Real` (or `u32`, `i32`, `Vec`)",
            );
        }
        (None, Some((_, span))) => {
            return err(span, "only a `#[kernel(reduce = sum | max | min)]` returns a value");
        }
        (None, None) => None,
    };
    let mut body = Body::new(params, true);
    let (stmts, tail) = body.block(&f.block, reduce.is_some())?;
    let tail = match (reduce, tail) {
        (Some((_, ty)), Some(mut t)) => {
            body.coerce(&mut t, ty)?;
            Some(t)
        }
        (Some(_), None) => {
            return err(
                f.block.span(),
                "a `reduce` kernel must end with the per-particle value (no `;`)",
            );
        }
        (None, _) => None,
    };
    if reduce.is_some()
        && let Some(p) = body.params.iter().find(|p| p.written)
    {
        return err(
            p.name.span(),
            format!("a `reduce` kernel cannot write fields, but it writes `{}`", p.name),
        );
    }
    finish_locals(&mut body.locals);
    Ok(Kernel {
        name: f.sig.ident.clone(),
        params: body.params,
        reduce,
        neighbor_sets: body.neighbor_sets,
        uses_sdf: body.uses_sdf,
        uses_min_image: body.uses_min_image,
        locals: body.locals,
        body: stmts,
        tail,
        funcs: body.funcs,
    })
}

pub fn parse_func(f: &syn::ItemFn) -> Result<Func> {
    check_signature(&f.sig, "`#[func]`")?;
    let mut body = Body::new(Vec::new(), false);
    let mut args = Vec::new();
    for arg in &f.sig.inputs {
        let pt = match arg {
            syn::FnArg::Typed(pt) => pt,
            syn::FnArg::Receiver(r) => return err(r.span(), "a `#[func]` takes no `self`"),
        };
        let name = match &*pt.pat {
            syn::Pat::Ident(p) if p.by_ref.is_none() && p.subpat.is_none() && p.mutability.is_none() => p.ident.clone(),
            other => {
                return err(
                    other.span(),
                    format!("unsupported parameter pattern `{}`", tokens_of(other)),
                );
            }
        };
        let ty = local_type(&pt.ty)?;
        if ty == Ty::Bool {
            return err(pt.ty.span(), "`#[func]` parameters cannot be `bool`");
        }
        if body.lookup_local(&name.to_string()).is_some() {
            return err(name.span(), format!("parameter `{name}` is declared twice"));
        }
        args.push(body.declare(name, ty, false, None));
    }
    let ret = match &f.sig.output {
        syn::ReturnType::Default => {
            return err(
                f.sig.span(),
                "a `#[func]` must return a value: add `-> Real` (or `Vec`, `u32`, `i32`)",
            );
        }
        syn::ReturnType::Type(_, t) => element_type(t)?,
    };
    let (stmts, tail) = body.block(&f.block, true)?;
    let Some(mut tail) = tail else {
        return err(f.block.span(), "a `#[func]` must end with its result value (no `;`)");
    };
    body.coerce(&mut tail, ret)?;
    finish_locals(&mut body.locals);
    Ok(Func {
        name: f.sig.ident.clone(),
        vis: f.vis.clone(),
        args,
        ret,
        locals: body.locals,
        body: stmts,
        tail,
        funcs: body.funcs,
        attrs: f.attrs.clone(),
    })
}

/// Integer locals whose type no use decided become `i32`, Rust's default.
fn finish_locals(locals: &mut [LocalInfo]) {
    for l in locals {
        if l.ty == Ty::FlexInt {
            l.ty = Ty::I32;
        }
    }
}
