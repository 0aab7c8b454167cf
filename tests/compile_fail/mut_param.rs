use adasph_runtime::kernel;

#[kernel]
pub fn bad(mut rho: Field<Real>, y: Out<Real>) {
    y[i] = rho[i];
}

fn main() {}
