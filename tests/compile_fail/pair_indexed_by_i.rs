use adasph_runtime::kernel;

// A `Pair` holds one value per neighbour pair: `grad[i]` names no pair.
#[kernel]
pub fn bad(m: Field<Real>, grad: Pair<Vec>, g: Out<Vec>) {
    g[i] = m[i] * grad[i];
}

fn main() {}
