use adasph_runtime::kernel;

#[kernel]
pub fn bad(a: Field<u32>, m: Field<Real>, y: Out<Real>) {
    y[i] = m[i] * a[i];
}

fn main() {}
