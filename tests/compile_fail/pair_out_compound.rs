use adasph_runtime::kernel;

// `+=` would read the pair slot, and a `PairOut` cannot be read.
#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, grad: PairOut<Vec>) {
    for j in neighbors() {
        grad[j] += grad_w(x[i] - x[j], 0.5 * (h[i] + h[j]));
    }
}

fn main() {}
