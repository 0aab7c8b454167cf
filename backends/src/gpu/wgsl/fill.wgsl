// adasph GPU backend: set every 32-bit word of a buffer to a repeating pattern of
// `stride` words (1 for f32/u32/i32, 2 for vec2<f32>, 4 for padded vec3<f32>).
struct Params {
    n: u32,
    stride: u32,
    pad0: u32,
    pad1: u32,
    pattern: vec4<u32>,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = gid.x + gid.y * nwg.x * 64u;
    if (i >= params.n) {
        return;
    }
    data[i] = params.pattern[i % params.stride];
}
