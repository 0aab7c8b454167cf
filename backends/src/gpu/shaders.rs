//! WGSL sources of the GPU backend's own kernels (fill, gather, scan, radix sort,
//! reductions), with their workgroup geometry. The `.wgsl` files hold `{NAME}` placeholders
//! that are replaced here, so the Rust constants and the shaders cannot disagree.

use adasph_runtime::{ElemType, ReduceOp};

/// Threads per workgroup of the block scan.
pub const SCAN_THREADS: u32 = 256;
/// Values per thread of the block scan.
pub const SCAN_ITEMS: u32 = 4;
/// Values per workgroup of the block scan.
pub const SCAN_BLOCK: u32 = SCAN_THREADS * SCAN_ITEMS;
/// Threads per workgroup of `scan_add`.
pub const SCAN_ADD_THREADS: u32 = 256;

/// Threads per workgroup of the radix sort passes.
pub const SORT_THREADS: u32 = 64;
/// Keys per thread of the radix sort passes.
pub const SORT_ITEMS: u32 = 16;
/// Keys per workgroup (block) of the radix sort; the packed 16-bit counters need < 65536.
pub const SORT_BLOCK: u32 = SORT_THREADS * SORT_ITEMS;
/// Bits of the key sorted per pass.
pub const SORT_DIGIT_BITS: u32 = 4;
/// Digit values per pass.
pub const SORT_RADIX: u32 = 1 << SORT_DIGIT_BITS;

/// Threads per workgroup of a reduction pass.
pub const REDUCE_THREADS: u32 = 256;
/// Values per thread of a reduction pass.
pub const REDUCE_ITEMS: u32 = 4;
/// Values combined by one workgroup per reduction pass.
pub const REDUCE_BLOCK: u32 = REDUCE_THREADS * REDUCE_ITEMS;

/// Threads per workgroup of the element-wise kernels (fill, gather, iota).
pub const ELEMENTWISE_THREADS: u32 = 64;

const _: () = assert!(SORT_BLOCK < 65536, "packed 16-bit digit counters overflow");
const _: () = assert!(SORT_THREADS >= SORT_RADIX, "one thread per digit loads the offsets");

pub const FILL: &str = include_str!("wgsl/fill.wgsl");
pub const GATHER: &str = include_str!("wgsl/gather.wgsl");
pub const IOTA: &str = include_str!("wgsl/iota.wgsl");
const SCAN_BLOCK_SRC: &str = include_str!("wgsl/scan_block.wgsl");
const SCAN_ADD_SRC: &str = include_str!("wgsl/scan_add.wgsl");
const SORT_HIST_SRC: &str = include_str!("wgsl/sort_hist.wgsl");
const SORT_SCATTER_SRC: &str = include_str!("wgsl/sort_scatter.wgsl");
const REDUCE_SRC: &str = include_str!("wgsl/reduce.wgsl");

fn geometry(src: &str, threads: u32, items: u32) -> String {
    src.replace("{T}", &threads.to_string()).replace("{K}", &items.to_string())
}

pub fn scan_block() -> String {
    geometry(SCAN_BLOCK_SRC, SCAN_THREADS, SCAN_ITEMS)
}

pub fn scan_add() -> String {
    SCAN_ADD_SRC.replace("{BLOCK}", &SCAN_BLOCK.to_string())
}

pub fn sort_hist() -> String {
    geometry(SORT_HIST_SRC, SORT_THREADS, SORT_ITEMS)
}

pub fn sort_scatter() -> String {
    geometry(SORT_SCATTER_SRC, SORT_THREADS, SORT_ITEMS)
}

/// The reduction pass for `op` over elements of `ty` (a `Vec` is `vec{dim}<f32>`).
/// Returns `None` for combinations that have no meaning (max/min of a vector).
pub fn reduce(op: ReduceOp, ty: ElemType, dim: u32) -> Option<String> {
    let elem = match ty {
        ElemType::Real => "f32".to_string(),
        ElemType::U32 => "u32".to_string(),
        ElemType::I32 => "i32".to_string(),
        ElemType::Vec => format!("vec{dim}<f32>"),
    };
    let ident = match ty {
        // Scalars: the identity's bits come in the uniform block (WGSL has no infinite
        // literals, and i32::MIN has no literal spelling).
        ElemType::Real | ElemType::U32 | ElemType::I32 => "bitcast<Elem>(params.ident)",
        ElemType::Vec => "Elem(0.0)",
    };
    let combine = match (op, ty) {
        (ReduceOp::Sum, _) => "a + b",
        (ReduceOp::Max, ElemType::Vec) | (ReduceOp::Min, ElemType::Vec) => return None,
        (ReduceOp::Max, _) => "max(a, b)",
        (ReduceOp::Min, _) => "min(a, b)",
    };
    Some(
        geometry(REDUCE_SRC, REDUCE_THREADS, REDUCE_ITEMS)
            .replace("{ELEM}", &elem)
            .replace("{IDENT}", ident)
            .replace("{COMBINE}", combine),
    )
}

/// The bits of the identity of `op` for a scalar type (what an empty reduction returns).
pub fn identity_bits(op: ReduceOp, ty: ElemType) -> u32 {
    match (op, ty) {
        (ReduceOp::Sum, _) => 0,
        (ReduceOp::Max, ElemType::Real) => f32::NEG_INFINITY.to_bits(),
        (ReduceOp::Min, ElemType::Real) => f32::INFINITY.to_bits(),
        (ReduceOp::Max, ElemType::U32) => 0,
        (ReduceOp::Min, ElemType::U32) => u32::MAX,
        (ReduceOp::Max, ElemType::I32) => i32::MIN as u32,
        (ReduceOp::Min, ElemType::I32) => i32::MAX as u32,
        (_, ElemType::Vec) => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn validate(name: &str, src: &str) {
        let module = naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
    }

    #[test]
    fn internal_shaders_validate() {
        validate("fill", FILL);
        validate("gather", GATHER);
        validate("iota", IOTA);
        validate("scan_block", &scan_block());
        validate("scan_add", &scan_add());
        validate("sort_hist", &sort_hist());
        validate("sort_scatter", &sort_scatter());
        for dim in [2, 3] {
            for op in [ReduceOp::Sum, ReduceOp::Max, ReduceOp::Min] {
                for ty in [ElemType::Real, ElemType::U32, ElemType::I32, ElemType::Vec] {
                    match reduce(op, ty, dim) {
                        Some(src) => validate(&format!("reduce {op:?} {ty:?} {dim}-D"), &src),
                        None => assert!(ty == ElemType::Vec && op != ReduceOp::Sum),
                    }
                }
            }
        }
    }

    #[test]
    fn placeholders_are_replaced() {
        for src in [scan_block(), scan_add(), sort_hist(), sort_scatter()] {
            for p in ["{T}", "{K}", "{BLOCK}"] {
                assert!(!src.contains(p), "placeholder {p} left in\n{src}");
            }
        }
        let r = reduce(ReduceOp::Max, ElemType::Real, 3).expect("max of Real exists");
        for p in ["{T}", "{K}", "{ELEM}", "{IDENT}", "{COMBINE}"] {
            assert!(!r.contains(p), "placeholder {p} left in\n{r}");
        }
    }

    #[test]
    fn identities() {
        assert_eq!(f32::from_bits(identity_bits(ReduceOp::Max, ElemType::Real)), f32::NEG_INFINITY);
        assert_eq!(f32::from_bits(identity_bits(ReduceOp::Min, ElemType::Real)), f32::INFINITY);
        assert_eq!(identity_bits(ReduceOp::Max, ElemType::I32) as i32, i32::MIN);
        assert_eq!(identity_bits(ReduceOp::Min, ElemType::I32) as i32, i32::MAX);
        assert_eq!(identity_bits(ReduceOp::Min, ElemType::U32), u32::MAX);
    }
}
