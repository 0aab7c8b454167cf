// adasph GPU backend: one pass of a workgroup tree reduction; workgroup g combines
// src[g * T * K .. (g + 1) * T * K) into dst[g]. Repeated until one value is left.
const T: u32 = {T}u;
const K: u32 = {K}u;
alias Elem = {ELEM};
struct Params {
    n: u32,
    groups: u32,
    ident: u32,
    pad0: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<Elem>;
@group(0) @binding(2) var<storage, read_write> dst: array<Elem>;

var<workgroup> sh: array<Elem, T>;

fn identity() -> Elem {
    return {IDENT};
}

fn combine(a: Elem, b: Elem) -> Elem {
    return {COMBINE};
}

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let g = wid.x + wid.y * nwg.x;
    if (g >= params.groups) {
        return;
    }
    let start = g * (T * K);
    var acc = identity();
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q * T + lid;
        if (idx < params.n) {
            acc = combine(acc, src[idx]);
        }
    }
    sh[lid] = acc;
    for (var s = T / 2u; s > 0u; s = s >> 1u) {
        workgroupBarrier();
        if (lid < s) {
            sh[lid] = combine(sh[lid], sh[lid + s]);
        }
    }
    if (lid == 0u) {
        dst[g] = sh[0];
    }
}
