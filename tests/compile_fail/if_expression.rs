use adasph_runtime::kernel;

#[kernel]
pub fn bad(p: Field<Real>, out: Out<Real>) {
    out[i] = if p[i] > 0.0 { p[i] } else { 0.0 };
}

fn main() {}
