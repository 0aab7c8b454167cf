use adasph_runtime::func;

#[func]
pub fn bad(a: Real) -> Real {
    a * to_real(i)
}

fn main() {}
