use adasph_runtime::func;

#[func]
pub fn bad(rho: Real, rho0: Real) {
    let ratio = rho / rho0;
}

fn main() {}
