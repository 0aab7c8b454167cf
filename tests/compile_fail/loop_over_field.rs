use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    for j in m {
        y[i] = 1.0;
    }
}

fn main() {}
