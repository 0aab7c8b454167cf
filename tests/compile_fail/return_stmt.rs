use adasph_runtime::kernel;

#[kernel]
pub fn bad(flag: Field<u32>, out: Out<Real>) {
    if flag[i] == 0 {
        return;
    }
    out[i] = 1.0;
}

fn main() {}
