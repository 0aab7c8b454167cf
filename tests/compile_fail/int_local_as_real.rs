use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    let two = 2;
    y[i] = m[i] * two;
}

fn main() {}
