// adasph GPU backend, radix sort pass 2: stable scatter. Thread t owns the K consecutive
// keys from t * K of its block and counts their digits in its column of
// cnt[digit * T + thread]. R threads then turn each digit's row into exclusive prefixes,
// starting at offsets[digit * num_blocks + block] (the scanned histogram), so that
// cnt[d * T + t] is the output position of thread t's first key with digit d; each thread
// then writes its keys in order (reading them again), incrementing its own counters.
// On the first pass (first == 1) the permutation read is the identity.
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
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> perm_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> perm_out: array<u32>;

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
    let start = blk * (T * K) + lid * K;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let key = keys_in[idx];
            let slot = ((key >> params.shift) & params.mask) * T + lid;
            cnt[slot] = cnt[slot] + 1u;
        }
    }
    workgroupBarrier();
    if (lid < R) {
        var acc = offsets[lid * params.num_blocks + blk];
        for (var t = 0u; t < T; t = t + 1u) {
            let c = cnt[lid * T + t];
            cnt[lid * T + t] = acc;
            acc = acc + c;
        }
    }
    workgroupBarrier();
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let key = keys_in[idx];
            let slot = ((key >> params.shift) & params.mask) * T + lid;
            let pos = cnt[slot];
            cnt[slot] = pos + 1u;
            keys_out[pos] = key;
            var p = idx;
            if (params.first == 0u) {
                p = perm_in[idx];
            }
            perm_out[pos] = p;
        }
    }
}
