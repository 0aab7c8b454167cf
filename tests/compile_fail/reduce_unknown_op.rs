use adasph_runtime::kernel;

#[kernel(reduce = avg)]
pub fn bad(v: Field<Vec>) -> Real {
    length(v[i])
}

fn main() {}
