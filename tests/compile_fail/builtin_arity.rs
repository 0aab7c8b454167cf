use adasph_runtime::kernel;

// `w` takes the distance vector and the support radius.
#[kernel]
pub fn bad(x: Field<Vec>, rho: Out<Real>) {
    let mut sum = 0.0;
    for j in neighbors() {
        sum += w(x[i] - x[j]);
    }
    rho[i] = sum;
}

fn main() {}
