use adasph_runtime::kernel;

#[kernel]
pub fn bad(v: Field<Vec>) -> Real {
    length(v[i])
}

fn main() {}
