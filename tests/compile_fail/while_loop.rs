use adasph_runtime::kernel;

#[kernel]
pub fn bad(n: Param<u32>, out: Out<u32>) {
    let mut k = 0u32;
    while k < n {
        k += 1;
    }
    out[i] = k;
}

fn main() {}
