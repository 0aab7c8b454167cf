// adasph GPU backend: one pass of a workgroup reduction; workgroup g combines
// src[g * T * K .. (g + 1) * T * K) into dst[g] (coalesced loads, then raking: G threads
// combine T / G values each, one thread the G partial results, in a fixed order).
// Repeated until one value is left.
const T: u32 = {T}u;
const K: u32 = {K}u;
const G: u32 = {G}u;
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
var<workgroup> gs: array<Elem, G>;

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
    workgroupBarrier();
    if (lid < G) {
        var a = identity();
        for (var j = 0u; j < T / G; j = j + 1u) {
            a = combine(a, sh[lid * (T / G) + j]);
        }
        gs[lid] = a;
    }
    workgroupBarrier();
    if (lid == 0u) {
        var a = identity();
        for (var j = 0u; j < G; j = j + 1u) {
            a = combine(a, gs[j]);
        }
        dst[g] = a;
    }
}
