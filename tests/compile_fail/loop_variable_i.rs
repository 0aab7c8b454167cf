use adasph_runtime::kernel;

#[kernel]
fn shadowed(x: Field<Real>, y: Out<Real>) {
    let mut s = 0.0;
    for i in 0..3 {
        s += x[i];
    }
    y[i] = s;
}

fn main() {}
