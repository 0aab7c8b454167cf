use adasph_runtime::kernel;

#[kernel]
pub fn bad(a: Field<u32>, y: Out<u32>) {
    y[i] = -a[i];
}

fn main() {}
