use adasph_runtime::kernel;

#[kernel]
pub fn bad(n: Param<u32>, y: Out<u32>) {
    let mut s = 0u32;
    for k in 0..=n {
        s += k;
    }
    y[i] = s;
}

fn main() {}
