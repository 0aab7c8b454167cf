use adasph_runtime::func;

#[func]
pub fn bad(rho: Real, rho0: Real) -> Real {
    let ratio = rho / rho0;
}

fn main() {}
