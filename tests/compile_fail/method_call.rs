use adasph_runtime::kernel;

#[kernel]
pub fn bad(v: Field<Vec>, speed: Out<Real>) {
    speed[i] = v[i].length();
}

fn main() {}
