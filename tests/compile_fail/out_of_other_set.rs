use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Out<Real, Boundary>) {
    x[i] = 1.0;
}

fn main() {}
