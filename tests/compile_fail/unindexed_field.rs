use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, out: Out<Real>) {
    out[i] = 2.0 * m;
}

fn main() {}
