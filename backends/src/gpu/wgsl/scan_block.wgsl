// adasph GPU backend: exclusive scan (wrapping u32 addition) of one block of
// T * K values per workgroup; thread t owns the K consecutive values starting at t * K.
// sums[block] receives the block total, scanned by the next level and added back.
const T: u32 = {T}u;
const K: u32 = {K}u;
struct Params {
    n: u32,
    num_blocks: u32,
    pad0: u32,
    pad1: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read_write> sums: array<u32>;

var<workgroup> sh: array<u32, T>;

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
    for (var off = 1u; off < T; off = off << 1u) {
        workgroupBarrier();
        var t = 0u;
        if (lid >= off) {
            t = sh[lid - off];
        }
        workgroupBarrier();
        sh[lid] = sh[lid] + t;
    }
    var run = sh[lid] - s;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            dst[idx] = run;
        }
        run = run + v[q];
    }
    if (lid == T - 1u) {
        sums[blk] = sh[lid];
    }
}
