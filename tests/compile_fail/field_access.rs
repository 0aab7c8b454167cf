use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Field<Vec>, height: Out<Real>) {
    height[i] = x[i].y;
}

fn main() {}
