use adasph_runtime::kernel;

#[kernel]
pub fn bad(x: Field<Vec>, box_size: Param<Vec>, r: Out<Vec>) {
    r[i] = min_image(x[i], box_size);
}

fn main() {}
