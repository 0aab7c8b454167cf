use adasph_runtime::kernel;

#[kernel]
fn too_big(y: Out<u32>) {
    let a: u32 = 5000000000;
    y[i] = a;
}

fn main() {}
