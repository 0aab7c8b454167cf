use adasph_runtime::kernel;

// An `Out` field is written at `i` only.
#[kernel]
pub fn bad(m: Field<Real>, rho: Out<Real>) {
    for j in neighbors() {
        rho[j] = m[i];
    }
}

fn main() {}
