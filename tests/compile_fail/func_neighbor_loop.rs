use adasph_runtime::func;

#[func]
pub fn bad(a: Real) -> Real {
    let mut s = 0.0;
    for j in neighbors() {
        s += a;
    }
    s
}

fn main() {}
