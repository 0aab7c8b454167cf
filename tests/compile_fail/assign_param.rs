use adasph_runtime::kernel;

#[kernel]
pub fn bad(dt: Param<Real>, y: Out<Real>) {
    dt = 1.0;
    y[i] = dt;
}

fn main() {}
