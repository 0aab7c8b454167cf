// adasph GPU backend, exclusive scan step 2: each workgroup scans its block of T * K values
// (thread t owns the K consecutive values from t * K; the thread sums are scanned by
// raking, G threads over T / G sums each, then one thread over the G partial sums), starting
// from block_offsets[block] (the scanned block totals) when use_offsets is set. Without
// offsets (a single block) the block total is stored in sums[block].
const T: u32 = {T}u;
const K: u32 = {K}u;
const G: u32 = {G}u;
struct Params {
    n: u32,
    num_blocks: u32,
    use_offsets: u32,
    pad0: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read> block_offsets: array<u32>;
@group(0) @binding(3) var<storage, read_write> dst: array<u32>;
@group(0) @binding(4) var<storage, read_write> sums: array<u32>;

var<workgroup> sh: array<u32, T>;
var<workgroup> gs: array<u32, G>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    let start = blk * (T * K) + lid * K;
    var v: array<u32, K>;
    var s = 0u;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        var x = 0u;
        if (idx < params.n) {
            x = src[idx];
        }
        v[q] = x;
        s = s + x;
    }
    sh[lid] = s;
    workgroupBarrier();
    if (lid < G) {
        var acc = 0u;
        for (var j = 0u; j < T / G; j = j + 1u) {
            let x = sh[lid * (T / G) + j];
            sh[lid * (T / G) + j] = acc;
            acc = acc + x;
        }
        gs[lid] = acc;
    }
    workgroupBarrier();
    if (lid == 0u) {
        var acc = 0u;
        if (params.use_offsets != 0u) {
            acc = block_offsets[blk];
        }
        for (var g = 0u; g < G; g = g + 1u) {
            let x = gs[g];
            gs[g] = acc;
            acc = acc + x;
        }
        if (params.use_offsets == 0u) {
            sums[blk] = acc;
        }
    }
    workgroupBarrier();
    var run = sh[lid] + gs[lid / (T / G)];
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            dst[idx] = run;
        }
        run = run + v[q];
    }
}
