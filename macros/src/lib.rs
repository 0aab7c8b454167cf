//! adasph-macros: the kernel DSL. `#[kernel]` and `#[func]` parse a Rust function into a
//! small typed IR (`ir`), check it (`parse`), and emit from the IR a generic rayon CPU
//! implementation (`emit_rust`), WGSL (`emit_wgsl`) and the metadata the runtime allocates
//! and binds from. The contract is documented in docs/dsl.md.

mod builtins;
mod emit_rust;
mod emit_wgsl;
mod ir;
mod pair_batch;
mod parse;
mod runtime_path;

use ir::{Kind, ReduceOp, Ty};
use proc_macro::TokenStream;
use proc_macro2::TokenStream as Tokens;
use quote::{format_ident, quote};

/// Compile an SPH interaction into a CPU loop and a WGSL compute kernel. See docs/dsl.md.
#[proc_macro_attribute]
pub fn kernel(attr: TokenStream, item: TokenStream) -> TokenStream {
    let f = syn::parse_macro_input!(item as syn::ItemFn);
    match kernel_impl(attr.into(), &f) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

/// A helper function callable from kernels on every backend. See docs/dsl.md.
#[proc_macro_attribute]
pub fn func(attr: TokenStream, item: TokenStream) -> TokenStream {
    let f = syn::parse_macro_input!(item as syn::ItemFn);
    if !attr.is_empty() {
        let a: Tokens = attr.into();
        return syn::Error::new_spanned(a, "`#[func]` takes no options")
            .to_compile_error()
            .into();
    }
    match func_impl(&f) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

fn elem(rt: &Tokens, t: Ty) -> Tokens {
    match t {
        Ty::Real => quote!(#rt::ElemType::Real),
        Ty::Vec => quote!(#rt::ElemType::Vec),
        Ty::U32 => quote!(#rt::ElemType::U32),
        _ => quote!(#rt::ElemType::I32),
    }
}

/// `path::META` of a `#[func]` called at `path`, seen from one module deeper when `nested`.
fn func_meta_path(path: &syn::Path, nested: bool) -> Tokens {
    let first = path.segments.first().map(|s| s.ident.to_string()).unwrap_or_default();
    let absolute = path.leading_colon.is_some() || first == "crate";
    if nested && !absolute {
        let segs: Vec<&syn::PathSegment> = path.segments.iter().collect();
        if first == "self" {
            let rest = &segs[1..];
            return quote!(super:: #(#rest)::* ::META);
        }
        return quote!(super:: #path ::META);
    }
    quote!(#path ::META)
}

fn kernel_impl(attr: Tokens, f: &syn::ItemFn) -> syn::Result<Tokens> {
    let reduce = parse::parse_reduce(attr)?;
    let k = parse::parse_kernel(reduce, f)?;
    let rt = runtime_path::runtime_path();
    let name = &k.name;
    let name_str = name.to_string();
    let cpu_name = format_ident!("__adasph_cpu_{}", name);
    let body_name = format_ident!("__adasph_body_{}", name);
    let cpu = emit_rust::kernel_cpu(&k, &rt, &cpu_name, &body_name)?;

    let mut wgsl = emit_wgsl::WgslEmitter::new(&k.params, &k.locals, 1);
    wgsl.kernel_body(&k);
    let wgsl_body = wgsl.finish();

    let params = k.params.iter().map(|p| {
        let pname = p.name.to_string();
        let kind = match p.kind {
            Kind::Field => quote!(Field),
            Kind::Out => quote!(Out),
            Kind::InOut => quote!(InOut),
            Kind::Param => quote!(Param),
            Kind::Array => quote!(Array),
            Kind::Scatter => quote!(Scatter),
            Kind::Pair => quote!(Pair),
            Kind::PairOut => quote!(PairOut),
        };
        let ty = elem(&rt, p.ty);
        let set = match &p.set {
            Some(s) => {
                let s = s.to_string();
                quote!(Some(#s))
            }
            None => quote!(None),
        };
        let (ri, ro, w) = (p.read_at_i || p.kind == Kind::InOut, p.read_at_other, p.written);
        quote!(#rt::ParamMeta { name: #pname, kind: #rt::ParamKind::#kind, ty: #ty, set: #set, read_at_i: #ri, read_at_other: #ro, written: #w })
    });
    let reduce = match k.reduce {
        None => quote!(None),
        Some((op, ty)) => {
            let op = match op {
                ReduceOp::Sum => quote!(Sum),
                ReduceOp::Max => quote!(Max),
                ReduceOp::Min => quote!(Min),
            };
            let ty = elem(&rt, ty);
            quote!(Some(#rt::ReduceMeta { op: #rt::ReduceOp::#op, ty: #ty }))
        }
    };
    let sets = k.neighbor_sets.iter().map(|s| match s {
        None => quote!(None),
        Some(t) => {
            let t = t.to_string();
            quote!(Some(#t))
        }
    });
    let uses_sdf = k.uses_sdf;
    let batched = emit_rust::batched_loop_count(&k, &rt);
    let calls = k.funcs.iter().map(|p| {
        let m = func_meta_path(p, false);
        quote!(&#m)
    });
    let vis = &f.vis;
    let attrs = &f.attrs;
    Ok(quote! {
        #(#attrs)*
        #[allow(non_upper_case_globals)]
        #vis static #name: #rt::KernelMeta = #rt::KernelMeta {
            name: #name_str,
            source: concat!(module_path!(), "::", #name_str),
            params: &[#(#params),*],
            reduce: #reduce,
            neighbor_sets: &[#(#sets),*],
            uses_sdf: #uses_sdf,
            wgsl_body: #wgsl_body,
            calls: &[#(#calls),*],
            cpu_batched_loops: #batched,
            cpu_f32_2: #cpu_name::<f32, 2>,
            cpu_f32_3: #cpu_name::<f32, 3>,
            cpu_f64_2: #cpu_name::<f64, 2>,
            cpu_f64_3: #cpu_name::<f64, 3>,
        };
        #cpu
    })
}

fn func_impl(f: &syn::ItemFn) -> syn::Result<Tokens> {
    let func = parse::parse_func(f)?;
    let rt = runtime_path::runtime_path();
    let cpu = emit_rust::func_cpu(&func, &rt);
    let wgsl = emit_wgsl::func_wgsl(&func);
    let name = &func.name;
    let name_str = name.to_string();
    let vis = &func.vis;
    let calls = func.funcs.iter().map(|p| {
        let m = func_meta_path(p, true);
        quote!(&#m)
    });
    Ok(quote! {
        #cpu
        #[doc(hidden)]
        #vis mod #name {
            #[allow(unused_imports)]
            use super::*;
            /// The WGSL of this helper and the helpers it calls.
            pub static META: #rt::FuncMeta = #rt::FuncMeta { name: #name_str, wgsl: #wgsl, calls: &[#(#calls),*] };
        }
    })
}
