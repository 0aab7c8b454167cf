// adasph GPU backend: dst[k] = src[perm[k]] for k < n, on elements of `stride` 32-bit words.
// An index perm[k] >= src_len leaves dst[k] unchanged.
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

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let k = gid.x + gid.y * nwg.x * 64u;
    if (k >= params.n) {
        return;
    }
    let s = perm[k];
    if (s >= params.src_len) {
        return;
    }
    for (var w = 0u; w < params.stride; w = w + 1u) {
        dst[k * params.stride + w] = src[s * params.stride + w];
    }
}
