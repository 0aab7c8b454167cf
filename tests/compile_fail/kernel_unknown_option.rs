use adasph_runtime::kernel;

#[kernel(workgroup = 64)]
pub fn bad(v: Field<Vec>, y: Out<Real>) {
    y[i] = 1.0;
}

fn main() {}
