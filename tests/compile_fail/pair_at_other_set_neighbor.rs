use adasph_runtime::kernel;

// A `Pair` runs parallel to the kernel's own neighbour list: `b` is a position in another list.
#[kernel]
pub fn bad(psi: Field<Real, Boundary>, grad: Pair<Vec>, g: Out<Vec>) {
    let mut sum = vec_zero();
    for b in neighbors_in(Boundary) {
        sum += psi[b] * grad[b];
    }
    g[i] = sum;
}

fn main() {}
