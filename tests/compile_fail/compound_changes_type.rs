use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Field<Vec>, y: Out<Real>) {
    let mut s = 0.0;
    s += x[i];
    y[i] = s;
}

fn main() {}
