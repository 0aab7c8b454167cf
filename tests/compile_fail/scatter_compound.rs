use adasph_runtime::kernel;

// A read-modify-write at a computed index would race.
#[kernel]
pub fn bad(cell: Field<u32>, count: Scatter<u32>) {
    count[cell[i]] += 1;
}

fn main() {}
