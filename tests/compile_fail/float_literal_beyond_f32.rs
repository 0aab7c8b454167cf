use adasph_runtime::kernel;

#[kernel]
fn huge(y: Out<Real>) {
    y[i] = 1e300;
}

fn main() {}
