use adasph_runtime::func;

#[func]
pub fn f(p: Vec) -> Real {
    sdf(p)
}

fn main() {}
