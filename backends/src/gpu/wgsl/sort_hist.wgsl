// adasph GPU backend, radix sort pass 1: per block of T * K keys, the count of each of the
// R digit values, stored digit-major (counts[digit * num_blocks + block]) so that an
// exclusive scan of `counts` gives every (digit, block) its first output position.
// Each thread counts its keys (coalesced loads) in its own column of cnt[digit * T + thread];
// then R threads add up one row each. No atomics.
const T: u32 = {T}u;
const K: u32 = {K}u;
const R: u32 = {R}u;
struct Params {
    n: u32,
    shift: u32,
    mask: u32,
    num_blocks: u32,
    first: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> counts: array<u32>;

var<workgroup> cnt: array<u32, R * T>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    for (var d = 0u; d < R; d = d + 1u) {
        cnt[d * T + lid] = 0u;
    }
    let start = blk * (T * K);
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q * T + lid;
        if (idx < params.n) {
            let slot = ((keys[idx] >> params.shift) & params.mask) * T + lid;
            cnt[slot] = cnt[slot] + 1u;
        }
    }
    workgroupBarrier();
    if (lid < R) {
        var acc = 0u;
        for (var t = 0u; t < T; t = t + 1u) {
            acc = acc + cnt[lid * T + t];
        }
        counts[lid * params.num_blocks + blk] = acc;
    }
}
