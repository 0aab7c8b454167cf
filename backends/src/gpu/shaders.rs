//! WGSL sources of the GPU backend's own kernels (fill, gather, scan, radix sort,
//! reductions), with their workgroup geometry. The `.wgsl` files hold `{NAME}` placeholders
//! that are replaced here, so the Rust constants and the shaders cannot disagree.

use adasph_runtime::{ElemType, ReduceOp};

// lavapipe (and CPU drivers generally) pay per invocation and per barrier, GPUs per memory
// transaction: the kernels run small workgroups that handle several elements per thread,
// with at most three barriers (raking instead of Hillis-Steele scans).

/// Threads per workgroup of the internal kernels other than the sort's.
pub const THREADS: u32 = 64;
/// Raking width of the workgroup scans and reductions (`THREADS / RAKE` values per raking thread).
pub const RAKE: u32 = 8;

/// Values per thread of the scan kernels.
pub const SCAN_ITEMS: u32 = 16;
/// Values per workgroup (block) of the scan.
pub const SCAN_BLOCK: u32 = THREADS * SCAN_ITEMS;

/// Threads per workgroup of the radix sort passes: few, so that every thread's column of
/// digit counters fits in 16 KiB of workgroup memory (the portable WebGPU limit).
pub const SORT_THREADS: u32 = 16;
/// Keys per thread of the radix sort passes.
pub const SORT_ITEMS: u32 = 64;
/// Keys per workgroup (block) of the radix sort.
pub const SORT_BLOCK: u32 = SORT_THREADS * SORT_ITEMS;
/// Bits of the key sorted per pass.
pub const SORT_DIGIT_BITS: u32 = 8;
/// Digit values per pass.
pub const SORT_RADIX: u32 = 1 << SORT_DIGIT_BITS;

/// Values per thread of a reduction pass.
pub const REDUCE_ITEMS: u32 = 16;
/// Values combined by one workgroup per reduction pass.
pub const REDUCE_BLOCK: u32 = THREADS * REDUCE_ITEMS;

/// Elements per thread of the element-wise kernels (fill, gather, iota).
pub const ELEMENTWISE_ITEMS: u32 = 8;
/// Elements per workgroup of the element-wise kernels.
pub const ELEMENTWISE_BLOCK: u32 = THREADS * ELEMENTWISE_ITEMS;

const _: () = assert!(
    THREADS.is_multiple_of(RAKE),
    "raking needs THREADS = RAKE * (THREADS / RAKE)"
);
const _: () = assert!(SORT_BLOCK < 65536, "two 16-bit digit counters share a word");
const _: () = assert!(
    (SORT_RADIX / 2).is_multiple_of(SORT_THREADS),
    "each thread scans whole rows of counters"
);
const _: () = assert!(
    (SORT_RADIX / 2 * SORT_THREADS + SORT_RADIX) * 4 <= 16384,
    "the sort's workgroup memory exceeds 16 KiB"
);
const _: () = assert!(THREADS >= RAKE);

const FILL_SRC: &str = include_str!("wgsl/fill.wgsl");
const GATHER_SRC: &str = include_str!("wgsl/gather.wgsl");
const IOTA_SRC: &str = include_str!("wgsl/iota.wgsl");
const SCAN_REDUCE_SRC: &str = include_str!("wgsl/scan_reduce.wgsl");
const SCAN_DOWN_SRC: &str = include_str!("wgsl/scan_down.wgsl");
const SORT_HIST_SRC: &str = include_str!("wgsl/sort_hist.wgsl");
const SORT_SCATTER_SRC: &str = include_str!("wgsl/sort_scatter.wgsl");
const REDUCE_SRC: &str = include_str!("wgsl/reduce.wgsl");

fn geometry_with(src: &str, threads: u32, items: u32) -> String {
    src.replace("{T}", &threads.to_string())
        .replace("{K}", &items.to_string())
        .replace("{G}", &RAKE.to_string())
        .replace("{R}", &SORT_RADIX.to_string())
}

fn geometry(src: &str, items: u32) -> String {
    geometry_with(src, THREADS, items)
}

pub fn fill() -> String {
    geometry(FILL_SRC, ELEMENTWISE_ITEMS)
}

pub fn gather() -> String {
    geometry(GATHER_SRC, ELEMENTWISE_ITEMS)
}

pub fn iota() -> String {
    geometry(IOTA_SRC, ELEMENTWISE_ITEMS)
}

pub fn scan_reduce() -> String {
    geometry(SCAN_REDUCE_SRC, SCAN_ITEMS)
}

pub fn scan_down() -> String {
    geometry(SCAN_DOWN_SRC, SCAN_ITEMS)
}

pub fn sort_hist() -> String {
    geometry_with(SORT_HIST_SRC, SORT_THREADS, SORT_ITEMS)
}

pub fn sort_scatter() -> String {
    geometry_with(SORT_SCATTER_SRC, SORT_THREADS, SORT_ITEMS)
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
        geometry(REDUCE_SRC, REDUCE_ITEMS)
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
        validate("fill", &fill());
        validate("gather", &gather());
        validate("iota", &iota());
        validate("scan_reduce", &scan_reduce());
        validate("scan_down", &scan_down());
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
        for src in [
            fill(),
            gather(),
            iota(),
            scan_reduce(),
            scan_down(),
            sort_hist(),
            sort_scatter(),
        ] {
            for p in ["{T}", "{K}", "{G}", "{R}"] {
                assert!(!src.contains(p), "placeholder {p} left in\n{src}");
            }
        }
        let r = reduce(ReduceOp::Max, ElemType::Real, 3).expect("max of Real exists");
        for p in ["{T}", "{K}", "{G}", "{ELEM}", "{IDENT}", "{COMBINE}"] {
            assert!(!r.contains(p), "placeholder {p} left in\n{r}");
        }
    }

    #[test]
    fn identities() {
        assert_eq!(
            f32::from_bits(identity_bits(ReduceOp::Max, ElemType::Real)),
            f32::NEG_INFINITY
        );
        assert_eq!(
            f32::from_bits(identity_bits(ReduceOp::Min, ElemType::Real)),
            f32::INFINITY
        );
        assert_eq!(identity_bits(ReduceOp::Max, ElemType::I32) as i32, i32::MIN);
        assert_eq!(identity_bits(ReduceOp::Min, ElemType::I32) as i32, i32::MAX);
        assert_eq!(identity_bits(ReduceOp::Min, ElemType::U32), u32::MAX);
    }
}
