// adasph GPU backend: dst[k] = src[perm[k]] for k < n, on elements of `stride` 32-bit words.
// An index perm[k] >= src_len leaves dst[k] unchanged. A workgroup handles T * K elements.
const T: u32 = {T}u;
const K: u32 = {K}u;
struct Params {
    n: u32,
    stride: u32,
    src_len: u32,
    pad0: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read> perm: array<u32>;
@group(0) @binding(3) var<storage, read_write> dst: array<u32>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let start = (wid.x + wid.y * nwg.x) * (T * K);
    for (var q = 0u; q < K; q = q + 1u) {
        let k = start + q * T + lid;
        if (k < params.n) {
            let s = perm[k];
            if (s < params.src_len) {
                for (var w = 0u; w < params.stride; w = w + 1u) {
                    dst[k * params.stride + w] = src[s * params.stride + w];
                }
            }
        }
    }
}
