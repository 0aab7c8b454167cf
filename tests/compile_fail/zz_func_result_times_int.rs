use adasph_runtime::{func, kernel};

#[func]
pub fn half(a: Real) -> Real {
    0.5 * a
}

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    y[i] = half(m[i]) * 2;
}

fn main() {}
