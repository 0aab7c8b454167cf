use adasph_runtime::kernel;

#[kernel]
pub fn bad(m: Field<Real>, y: Out<Real>) {
    let mut s = 0.0;
    for j in neighbours_of(i) {
        s += m[j];
    }
    y[i] = s;
}

fn main() {}
