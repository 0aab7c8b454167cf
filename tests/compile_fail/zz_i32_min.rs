use adasph_runtime::kernel;

#[kernel]
pub fn ok_i32_min(out: Out<i32>) {
    let a: i32 = -2147483648;
    out[i] = a;
}

fn main() {}
