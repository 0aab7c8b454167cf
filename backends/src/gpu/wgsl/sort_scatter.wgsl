// adasph GPU backend, radix sort pass 2: stable scatter. The key at block position p with
// digit d goes to offsets[d * num_blocks + block] + (number of keys with digit d before p in
// the block). Thread t owns the K consecutive keys from t * K; the per-thread digit counts
// (packed two per word) are scanned across the workgroup (Hillis-Steele).
// On the first pass (first == 1) the permutation read is the identity.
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
@group(0) @binding(1) var<storage, read> keys_in: array<u32>;
@group(0) @binding(2) var<storage, read> perm_in: array<u32>;
@group(0) @binding(3) var<storage, read> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(5) var<storage, read_write> perm_out: array<u32>;

var<workgroup> sh: array<u32, 8 * T>;
var<workgroup> base: array<u32, 16>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let blk = wid.x + wid.y * nwg.x;
    if (blk >= params.num_blocks) {
        return;
    }
    if (lid < 16u) {
        base[lid] = offsets[lid * params.num_blocks + blk];
    }
    let start = blk * (T * K) + lid * K;
    var ks: array<u32, K>;
    var c: array<u32, 8>;
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let key = keys_in[idx];
            ks[q] = key;
            let d = (key >> params.shift) & params.mask;
            c[d >> 1u] = c[d >> 1u] + (1u << ((d & 1u) * 16u));
        }
    }
    for (var w = 0u; w < 8u; w = w + 1u) {
        sh[w * T + lid] = c[w];
    }
    for (var off = 1u; off < T; off = off << 1u) {
        workgroupBarrier();
        var t: array<u32, 8>;
        if (lid >= off) {
            for (var w = 0u; w < 8u; w = w + 1u) {
                t[w] = sh[w * T + lid - off];
            }
        }
        workgroupBarrier();
        if (lid >= off) {
            for (var w = 0u; w < 8u; w = w + 1u) {
                sh[w * T + lid] = sh[w * T + lid] + t[w];
            }
        }
    }
    workgroupBarrier();
    var run: array<u32, 8>;
    for (var w = 0u; w < 8u; w = w + 1u) {
        run[w] = sh[w * T + lid] - c[w];
    }
    for (var q = 0u; q < K; q = q + 1u) {
        let idx = start + q;
        if (idx < params.n) {
            let key = ks[q];
            let d = (key >> params.shift) & params.mask;
            let w = d >> 1u;
            let bit = (d & 1u) * 16u;
            let pos = base[d] + ((run[w] >> bit) & 0xffffu);
            run[w] = run[w] + (1u << bit);
            keys_out[pos] = key;
            var p = idx;
            if (params.first == 0u) {
                p = perm_in[idx];
            }
            perm_out[pos] = p;
        }
    }
}
