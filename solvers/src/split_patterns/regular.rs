//! Regular split patterns: n equal masses on a fixed arrangement around the parent, the
//! baseline that WK21's optimised patterns improve on.
//!
//! Distances are in parent spacings dx = h / support_factor. The case n = 2^d is the parent's
//! cell split into 2^d sub-cells: the corners of a square or cube at +-dx/4 per axis.
//! - 2-D: n points evenly on a circle, the first at the angle pi/n, of the radius at which
//!   neighbours on it are one child spacing dx / sqrt(n) apart, r = dx / (2 sqrt(n) sin(pi/n))
//!   (n = 2 and n = 4 give sqrt(2)/4 dx, the sub-cell centres).
//! - 3-D: every child at the cube corners' distance sqrt(3)/4 dx: n = 2 antipodal on x, n = 4
//!   a tetrahedron, n = 6 an octahedron, n = 8 the cube; any other n the spherical Fibonacci
//!   points (z_c = 1 - (2c+1)/n, azimuth c times the golden angle), shifted so that their
//!   centroid is the parent's centre.
//!
//! Every regular pattern keeps the centre of mass at the parent's.

use super::SplitPattern;

/// The regular pattern for `n` children (dim, n and the support factor are checked by the
/// caller).
pub fn regular_pattern(dim: u32, support_factor: f64, n: usize) -> SplitPattern {
    let spacing = 1.0 / support_factor;
    let radius = if dim == 2 {
        spacing / (2.0 * (n as f64).sqrt() * (std::f64::consts::PI / n as f64).sin())
    } else {
        3f64.sqrt() / 4.0 * spacing
    };
    let directions = if dim == 2 { circle(n) } else { sphere(n) };
    let offsets = directions
        .iter()
        .map(|u| [u[0] * radius, u[1] * radius, u[2] * radius])
        .collect();
    SplitPattern {
        n,
        offsets,
        mass_fractions: vec![1.0 / n as f64; n],
    }
}

fn circle(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|c| {
            let angle = std::f64::consts::PI * (2 * c + 1) as f64 / n as f64;
            [angle.cos(), angle.sin(), 0.0]
        })
        .collect()
}

fn sphere(n: usize) -> Vec<[f64; 3]> {
    let s = 1.0 / 3f64.sqrt();
    match n {
        2 => vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
        4 => vec![[s, s, s], [s, -s, -s], [-s, s, -s], [-s, -s, s]],
        6 => vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ],
        8 => (0..8)
            .map(|c| {
                let sign = |bit: usize| if c & bit == 0 { -s } else { s };
                [sign(1), sign(2), sign(4)]
            })
            .collect(),
        _ => fibonacci_sphere(n),
    }
}

fn fibonacci_sphere(n: usize) -> Vec<[f64; 3]> {
    let golden_angle = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut points: Vec<[f64; 3]> = (0..n)
        .map(|c| {
            let z = 1.0 - (2 * c + 1) as f64 / n as f64;
            let rho = (1.0 - z * z).sqrt();
            let azimuth = golden_angle * c as f64;
            [rho * azimuth.cos(), rho * azimuth.sin(), z]
        })
        .collect();
    let mut centroid = [0.0; 3];
    for p in &points {
        for k in 0..3 {
            centroid[k] += p[k] / n as f64;
        }
    }
    for p in &mut points {
        for k in 0..3 {
            p[k] -= centroid[k];
        }
    }
    points
}
