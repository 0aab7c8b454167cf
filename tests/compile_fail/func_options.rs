use adasph_runtime::func;

#[func(inline)]
pub fn f(a: Real) -> Real {
    a
}

fn main() {}
