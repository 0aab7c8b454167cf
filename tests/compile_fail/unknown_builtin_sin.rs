use adasph_runtime::kernel;

#[kernel]
pub fn bad(t: Field<Real>, y: Out<Real>) {
    y[i] = sin(t[i]);
}

fn main() {}
