use adasph_runtime::kernel;

#[kernel]
pub fn bad(label: Field<String>, out: Out<Real>) {
    out[i] = 1.0;
}

fn main() {}
