use adasph_runtime::kernel;

// The precision is the backend's choice: fields are `Real`.
#[kernel]
pub fn bad(m: Field<f64>, out: Out<Real>) {
    out[i] = m[i];
}

fn main() {}
