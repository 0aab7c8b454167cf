use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, m: Out<Real>) {
    m[i] = 1.0;
}

fn main() {}
