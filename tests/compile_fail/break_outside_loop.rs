use adasph_runtime::kernel;

#[kernel]
pub fn bad(y: Out<Real>) {
    break;
}

fn main() {}
