use adasph_runtime::kernel;

#[kernel(reduce = max)]
pub fn bad(v: Field<Vec>) -> Vec {
    v[i]
}

fn main() {}
