use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, rho: Out<Real>) {
    let mut s = 0.0;
    for i in 0..3 {
        s += 1.0;
    }
    rho[i] = s;
}

fn main() {}
