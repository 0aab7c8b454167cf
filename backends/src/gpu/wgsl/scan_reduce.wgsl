// adasph GPU backend, exclusive scan step 1 (reduce-then-scan): the total of each block of
// T * K values (wrapping u32 addition), sums[block]. Loads are coalesced; the workgroup
// total is raked: G threads add G values each, then one thread adds the G partial sums.
const T: u32 = {T}u;
const K: u32 = {K}u;
const G: u32 = {G}u;
struct Params {
    n: u32,
    num_blocks: u32,
    pad0: u32,
    pad1: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

var<workgroup> sh: array<u32, T>;
var<workgroup> gs: array<u32, G>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    let start = blk * (T * K);
    var s = 0u;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q * T + lid;
        if (idx < params.n) {
            s = s + src[idx];
        }
    }
    sh[lid] = s;
    workgroupBarrier();
    if (lid < G) {
        var acc = 0u;
        for (var j = 0u; j < T / G; j = j + 1u) {
            acc = acc + sh[lid * (T / G) + j];
        }
        gs[lid] = acc;
    }
    workgroupBarrier();
    if (lid == 0u) {
        var acc = 0u;
        for (var g = 0u; g < G; g = g + 1u) {
            acc = acc + gs[g];
        }
        sums[blk] = acc;
    }
}
