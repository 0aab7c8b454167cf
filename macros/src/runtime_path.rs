//! Where generated code finds the runtime: `::adasph_runtime` in crates that depend on it
//! directly (the workspace's own crates), `::adasph::runtime` through the facade otherwise.

use proc_macro2::TokenStream;
use quote::quote;

pub fn runtime_path() -> TokenStream {
    let pkg = std::env::var("CARGO_PKG_NAME").unwrap_or_default();
    if pkg == "adasph-runtime" || pkg == "adasph" {
        return quote!(::adasph_runtime);
    }
    let manifest = std::env::var("CARGO_MANIFEST_DIR")
        .ok()
        .and_then(|d| std::fs::read_to_string(std::path::Path::new(&d).join("Cargo.toml")).ok())
        .unwrap_or_default();
    if manifest.contains("adasph-runtime") {
        quote!(::adasph_runtime)
    } else {
        quote!(::adasph::runtime)
    }
}
