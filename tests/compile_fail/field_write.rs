use adasph_runtime::kernel;

// A `Field` is read-only.
#[kernel]
pub fn bad(x: Field<Vec>, v: Field<Vec>, dt: Param<Real>) {
    x[i] = x[i] + dt * v[i];
}

fn main() {}
