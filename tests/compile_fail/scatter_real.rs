use adasph_runtime::kernel;

#[kernel]
pub fn bad(c: Field<u32>, x: Scatter<Real>) {
    x[c[i]] = 1.0;
}

fn main() {}
