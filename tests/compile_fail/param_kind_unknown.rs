use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Foo<Real>, out: Out<Real>) {
    out[i] = 1.0;
}

fn main() {}
