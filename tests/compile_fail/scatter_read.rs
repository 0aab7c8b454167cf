use adasph_runtime::kernel;

#[kernel]
pub fn bad(cell: Field<u32>, table: Scatter<u32>, out: Out<u32>) {
    out[i] = table[cell[i]];
}

fn main() {}
