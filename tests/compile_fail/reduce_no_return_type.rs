use adasph_runtime::kernel;

#[kernel(reduce = max)]
pub fn bad(v: Field<Vec>) {
    length(v[i])
}

fn main() {}
