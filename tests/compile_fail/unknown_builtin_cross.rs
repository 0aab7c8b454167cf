use adasph_runtime::kernel;

#[kernel]
pub fn bad(a: Field<Vec>, b: Field<Vec>, c: Out<Vec>) {
    c[i] = cross(a[i], b[i]);
}

fn main() {}
