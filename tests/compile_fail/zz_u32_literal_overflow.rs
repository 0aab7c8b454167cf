use adasph_runtime::kernel;

#[kernel]
pub fn bad(out: Out<u32>) {
    let a: u32 = 5000000000;
    out[i] = a;
}

fn main() {}
