use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    y[i] = m[i] * std::f64::consts::PI;
}

fn main() {}
