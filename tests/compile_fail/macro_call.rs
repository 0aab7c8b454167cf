use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, out: Out<Real>) {
    println!("{}", m[i]);
    out[i] = m[i];
}

fn main() {}
