use adasph_runtime::kernel;

// A `PairOut` is written per pair, never read (not even the value this kernel wrote).
#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, grad: PairOut<Vec>, g: Out<Vec>) {
    for j in neighbors() {
        grad[j] = grad_w(x[i] - x[j], 0.5 * (h[i] + h[j]));
        g[i] += grad[j];
    }
}

fn main() {}
