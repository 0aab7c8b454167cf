use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    y[i] = f64::sqrt(m[i]);
}

fn main() {}
