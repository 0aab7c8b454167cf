use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, y: Out<Vec>) {
    y[i] = x[i] + h[i];
}

fn main() {}
