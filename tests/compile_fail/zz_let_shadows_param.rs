use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Field<Vec>, m: Field<Real>, h: Field<Real>, rho: Out<Real>) {
    let h = h[i];
    let mut sum = 0.0;
    for j in neighbors() {
        sum += m[j] * w(x[i] - x[j], 0.5 * (h + h[j]));
    }
    rho[i] = sum;
}

fn main() {}
