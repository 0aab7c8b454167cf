use adasph_runtime::kernel;

#[kernel]
pub fn bad(a: Field<u32>, b: Field<i32>, y: Out<u32>) {
    y[i] = a[i] + b[i];
}

fn main() {}
