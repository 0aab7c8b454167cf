//! Density summation with per-particle mass and support.

use adasph_runtime::kernel;

/// rho_i = sum_j m_j W(x_i - x_j, h_ij), with the symmetric support h_ij = (h_i + h_j) / 2
/// (the sum includes j = i).
#[kernel]
pub fn density(x: Field<Vec>, m: Field<Real>, h: Field<Real>, period: Param<Vec>, rho: Out<Real>) {
    let mut sum = 0.0;
    for j in neighbors() {
        sum += m[j] * w(min_image(x[i] - x[j], period), 0.5 * (h[i] + h[j]));
    }
    rho[i] = sum;
}
