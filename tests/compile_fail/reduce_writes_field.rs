use adasph_runtime::kernel;

// A reduction returns one value; it does not write fields.
#[kernel(reduce = max)]
pub fn bad(v: Field<Vec>, speed: Out<Real>) -> Real {
    speed[i] = length(v[i]);
    length(v[i])
}

fn main() {}
