use adasph_runtime::{func, kernel};

#[func]
pub fn tait(rho: Real, rho0: Real, k: Real) -> Real {
    k * max(rho / rho0 - 1.0, 0.0)
}

#[kernel]
pub fn bad(x: Field<Vec>, p: Out<Real>) {
    p[i] = tait(x[i], 1000.0, 1.0);
}

fn main() {}
