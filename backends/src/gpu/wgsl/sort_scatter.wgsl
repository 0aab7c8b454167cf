// adasph GPU backend, radix sort pass 2: stable scatter. Thread t owns the K consecutive
// keys from t * K of its block and counts their digits in its column of the counters (two
// 16-bit counters per word, as in sort_hist). Each thread then turns H / T rows into
// exclusive prefixes over the threads, so that base[d] + counter(d, t) is the output
// position of thread t's first key with digit d, where base[d] = offsets[d * num_blocks +
// block] comes from the scanned histogram. Each thread writes its keys in order (reading
// them again), incrementing its own counters. On the first pass (first == 1) the
// permutation read is the identity.
const T: u32 = {T}u;
const K: u32 = {K}u;
const R: u32 = {R}u;
const H: u32 = R / 2u;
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

var<workgroup> cnt: array<u32, H * T>;
var<workgroup> base: array<u32, R>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    for (var w = 0u; w < H; w = w + 1u) {
        cnt[w * T + lid] = 0u;
    }
    for (var r = 0u; r < R / T; r = r + 1u) {
        let d = r * T + lid;
        base[d] = offsets[d * params.num_blocks + blk];
    }
    let start = blk * (T * K) + lid * K;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let d = (keys_in[idx] >> params.shift) & params.mask;
            let slot = (d % H) * T + lid;
            cnt[slot] = cnt[slot] + (1u << ((d / H) * 16u));
        }
    }
    workgroupBarrier();
    for (var r = 0u; r < H / T; r = r + 1u) {
        let row = r * T + lid;
        var acc = 0u;
        for (var t = 0u; t < T; t = t + 1u) {
            let c = cnt[row * T + t];
            cnt[row * T + t] = acc;
            acc = acc + c;
        }
    }
    workgroupBarrier();
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let key = keys_in[idx];
            let d = (key >> params.shift) & params.mask;
            let slot = (d % H) * T + lid;
            let half = (d / H) * 16u;
            let c = cnt[slot];
            cnt[slot] = c + (1u << half);
            let pos = base[d] + ((c >> half) & 0xffffu);
            keys_out[pos] = key;
            var p = idx;
            if (params.first == 0u) {
                p = perm_in[idx];
            }
            perm_out[pos] = p;
        }
    }
}
