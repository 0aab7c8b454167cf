use adasph_runtime::kernel;

// `v` is InOut: it can only be read at `i`.
#[kernel]
pub fn bad(x: Field<Vec>, h: Field<Real>, v: InOut<Vec>) {
    let mut dv = vec_zero();
    for j in neighbors() {
        dv += (v[j] - v[i]) * w(x[i] - x[j], h[i]);
    }
    v[i] += dv;
}

fn main() {}
