//! A per-particle distance to the free surface, temporally smooth and bounded (Winchenbach,
//! Hochstetter & Kolb 2017, Sec. 4.1): surface particles are those whose summed density
//! (fluid and walls) falls short of the rest density, and every other particle takes the
//! smallest neighbour distance plus the pair's separation, one neighbourhood per step, with
//! a bounded growth per step so that the sizing it drives changes smoothly in time.

use adasph_runtime::kernel;

/// A particle whose density is below this fraction of the rest density lies at the free
/// surface: a wall's contribution completes the density of particles next to walls, so only
/// particles that miss fluid neighbours qualify.
pub const SURFACE_DENSITY_FRACTION: f64 = 0.95;

/// One relaxation of the surface distance: d_i = 0 at the surface, else
/// min(d_max, min_j (d_j + |x_ij|), d_i + growth h_i).
#[kernel]
pub fn surface_distance_step(
    x: Field<Vec>,
    h: Field<Real>,
    rho: Field<Real>,
    surface_distance: Field<Real>,
    rest_density: Param<Real>,
    surface_fraction: Param<Real>,
    distance_max: Param<Real>,
    growth: Param<Real>,
    period: Param<Vec>,
    surface_distance_next: Out<Real>,
) {
    let mut d = distance_max;
    for j in neighbors() {
        if j != i {
            d = min(d, surface_distance[j] + length(min_image(x[i] - x[j], period)));
        }
    }
    d = min(d, surface_distance[i] + growth * h[i]);
    if rho[i] < surface_fraction * rest_density {
        d = 0.0;
    }
    surface_distance_next[i] = clamp(d, 0.0, distance_max);
}

/// d_i = d_next_i: the relaxed distance becomes the current one.
#[kernel]
pub fn surface_distance_commit(surface_distance_next: Field<Real>, surface_distance: Out<Real>) {
    surface_distance[i] = surface_distance_next[i];
}
