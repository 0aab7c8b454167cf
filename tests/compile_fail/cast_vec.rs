use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Field<Vec>, y: Out<u32>) {
    y[i] = x[i] as u32;
}

fn main() {}
