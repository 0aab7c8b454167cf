// adasph GPU backend: add the scanned block sums back: dst[i] += sums[i / BLOCK].
const BLOCK: u32 = {BLOCK}u;
struct Params {
    n: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> sums: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = BLOCK + gid.x + gid.y * nwg.x * 256u;
    if (i >= params.n) {
        return;
    }
    dst[i] = dst[i] + sums[i / BLOCK];
}
