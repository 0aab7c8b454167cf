// adasph GPU backend, radix sort pass 1: per block of T * K keys, the count of each of the
// R digit values, stored digit-major (counts[digit * num_blocks + block]) so that an
// exclusive scan of `counts` gives every (digit, block) its first output position.
// Each thread counts its keys (coalesced loads) in its own column of the counters, two
// 16-bit counters per word (digit d in word (d % H) * T + thread, half d / H; a block has
// fewer than 65536 keys); then each thread adds up H / T rows. No atomics.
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
@group(0) @binding(1) var<storage, read> keys: array<u32>;
@group(0) @binding(2) var<storage, read_write> counts: array<u32>;

var<workgroup> cnt: array<u32, H * T>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    for (var w = 0u; w < H; w = w + 1u) {
        cnt[w * T + lid] = 0u;
    }
    let start = blk * (T * K);
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q * T + lid;
        if (idx < params.n) {
            let d = (keys[idx] >> params.shift) & params.mask;
            let slot = (d % H) * T + lid;
            cnt[slot] = cnt[slot] + (1u << ((d / H) * 16u));
        }
    }
    workgroupBarrier();
    for (var r = 0u; r < H / T; r = r + 1u) {
        let row = r * T + lid;
        var acc = 0u;
        for (var t = 0u; t < T; t = t + 1u) {
            acc = acc + cnt[row * T + t];
        }
        counts[row * params.num_blocks + blk] = acc & 0xffffu;
        counts[(row + H) * params.num_blocks + blk] = acc >> 16u;
    }
}
