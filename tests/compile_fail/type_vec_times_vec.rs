use adasph_runtime::kernel;

#[kernel]
pub fn bad(a: Field<Vec>, b: Field<Vec>, y: Out<Real>) {
    y[i] = a[i] * b[i];
}

fn main() {}
