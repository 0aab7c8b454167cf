use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    y[i] = m[i] * rho0;
}

fn main() {}
