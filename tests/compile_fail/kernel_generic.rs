use adasph_runtime::kernel;

#[kernel]
pub fn bad<T>(y: Out<Real>) {
    y[i] = 1.0;
}

fn main() {}
