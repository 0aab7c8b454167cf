// adasph GPU backend, radix sort pass 1: per block of T * K keys, the count of each of
// the 16 digit values, stored digit-major (counts[digit * num_blocks + block]) so that an
// exclusive scan of `counts` gives every (digit, block) its first output position.
// Counts are packed two per word (16 bits each; a block has at most T * K <= 65535 keys).
const T: u32 = {T}u;
const K: u32 = {K}u;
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

var<workgroup> hist: array<atomic<u32>, 8>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    if (lid < 8u) {
        atomicStore(&hist[lid], 0u);
    }
    workgroupBarrier();
    var c: array<u32, 8>;
    let start = blk * (T * K) + lid * K;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let d = (keys[idx] >> params.shift) & params.mask;
            c[d >> 1u] = c[d >> 1u] + (1u << ((d & 1u) * 16u));
        }
    }
    for (var w = 0u; w < 8u; w = w + 1u) {
        if (c[w] != 0u) {
            atomicAdd(&hist[w], c[w]);
        }
    }
    workgroupBarrier();
    if (lid < 16u) {
        let packed = atomicLoad(&hist[lid >> 1u]);
        counts[lid * params.num_blocks + blk] = (packed >> ((lid & 1u) * 16u)) & 0xffffu;
    }
}
