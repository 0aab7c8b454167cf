use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, rho: Out<Real>) {
    let sum = 0.0;
    for j in neighbors() {
        sum += m[j];
    }
    rho[i] = sum;
}

fn main() {}
