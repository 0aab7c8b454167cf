use adasph_runtime::kernel;

#[kernel]
pub fn bad(p: Field<Real>, out: Out<Real>) {
    out[i] = tait(p[i], 1000.0, 1.0);
}

fn main() {}
