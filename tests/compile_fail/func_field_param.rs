use adasph_runtime::func;

#[func]
pub fn f(a: Field<Real>) -> Real {
    1.0
}

fn main() {}
