use adasph_runtime::kernel;

// `b` is a boundary particle: it indexes the boundary set's fields, not `x`.
#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, xb: Field<Vec, Boundary>, psi: Out<Real>) {
    let mut sum = 0.0;
    for b in neighbors_in(Boundary) {
        sum += w(x[i] - x[b], h[i]);
    }
    psi[i] = sum;
}

fn main() {}
