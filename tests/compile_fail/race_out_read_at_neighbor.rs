use adasph_runtime::kernel;

// `rho` is written by this kernel: reading it at a neighbour is a data race.
#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, rho: Out<Real>) {
    let mut sum = 0.0;
    for j in neighbors() {
        sum += rho[j] * w(x[i] - x[j], h[i]);
    }
    rho[i] = sum;
}

fn main() {}
