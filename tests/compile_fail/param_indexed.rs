use adasph_runtime::kernel;

#[kernel]
pub fn bad(dt: Param<Real>, y: Out<Real>) {
    y[i] = dt[i];
}

fn main() {}
