use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, out: Out<Real>) {
    let twice = |a: Real| 2.0 * a;
    out[i] = m[i];
}

fn main() {}
