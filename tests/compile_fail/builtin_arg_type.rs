use adasph_runtime::kernel;

// `w` takes the distance vector, not its length.
#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, rho: Out<Real>) {
    let mut sum = 0.0;
    for j in neighbors() {
        sum += w(length(x[i] - x[j]), h[i]);
    }
    rho[i] = sum;
}

fn main() {}
