use adasph_runtime::func;

#[func]
pub fn pos(a: Real) -> bool {
    a > 0.0
}

fn main() {}
