use adasph_runtime::kernel;

#[kernel]
pub fn bad(y: Out<u32>) {
    let mut k = 0u32;
    loop {
        k += 1;
        if k > 10 {
            break;
        }
    }
    y[i] = k;
}

fn main() {}
