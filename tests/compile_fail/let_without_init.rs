use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    let s: Real;
    y[i] = m[i];
}

fn main() {}
