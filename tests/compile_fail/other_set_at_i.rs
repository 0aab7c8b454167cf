use adasph_runtime::kernel;

// `xb` is a field of the boundary set: `i` indexes the fluid set.
#[kernel]
pub fn bad(x: Field<Vec>, xb: Field<Vec, Boundary>, d: Out<Real>) {
    d[i] = length(x[i] - xb[i]);
}

fn main() {}
