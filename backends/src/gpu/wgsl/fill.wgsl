// adasph GPU backend: set every 32-bit word of a buffer to a repeating pattern of
// `stride` words (1 for f32/u32/i32, 2 for vec2<f32>, 4 for padded vec3<f32>: a power of two).
// A workgroup handles T * K consecutive words, coalesced (word q * T + lid of its chunk).
const T: u32 = {T}u;
const K: u32 = {K}u;
struct Params {
    n: u32,
    stride: u32,
    pad0: u32,
    pad1: u32,
    pattern: vec4<u32>,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;

@compute @workgroup_size(T)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let start = (wid.x + wid.y * nwg.x) * (T * K);
    for (var q = 0u; q < K; q = q + 1u) {
        let i = start + q * T + lid;
        if (i < params.n) {
            data[i] = params.pattern[i & (params.stride - 1u)];
        }
    }
}
