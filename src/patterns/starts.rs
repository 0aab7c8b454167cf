//! The optimiser's deterministic starting points (WK21 optimise from several starts and keep
//! the best, since the density error has many local minima): the regular pattern, two
//! rotations of it, two scalings of its radius and `PERTURBED` seeded perturbations of
//! growing size.

use adasph_solvers::split_patterns::SplitPattern;

/// Seeded perturbations of the regular pattern.
pub const PERTURBED: usize = 16;

/// The starting patterns for a split into `regular.n` children in `dim` dimensions.
pub fn starts(regular: &SplitPattern, dim: u32) -> Vec<SplitPattern> {
    let mut out = vec![regular.clone()];
    for angle in [0.4, 1.1] {
        out.push(map_offsets(regular, |o| rotate(o, angle, dim)));
    }
    for scale in [0.6, 1.5] {
        out.push(map_offsets(regular, |o| [o[0] * scale, o[1] * scale, o[2] * scale]));
    }
    for seed in 1..=PERTURBED as u64 {
        let amplitude = 0.04 + 0.12 * (seed - 1) as f64 / PERTURBED as f64;
        let mut rng = SplitMix64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ regular.n as u64);
        let mut p = map_offsets(regular, |o| {
            let mut q = o;
            for v in q.iter_mut().take(dim as usize) {
                *v += amplitude * (rng.unit() - 0.5);
            }
            q
        });
        // Unequal masses too: fractions scaled by up to +-30 %, renormalised.
        let scaled: Vec<f64> = p
            .mass_fractions
            .iter()
            .map(|f| f * (1.0 + 0.6 * (rng.unit() - 0.5)))
            .collect();
        let sum: f64 = scaled.iter().sum();
        p.mass_fractions = scaled.iter().map(|f| f / sum).collect();
        out.push(p);
    }
    out
}

fn map_offsets(p: &SplitPattern, mut f: impl FnMut([f64; 3]) -> [f64; 3]) -> SplitPattern {
    SplitPattern {
        n: p.n,
        offsets: p.offsets.iter().map(|o| f(*o)).collect(),
        mass_fractions: p.mass_fractions.clone(),
    }
}

/// 2-D: about z; 3-D: about the axis (1, 2, 3)/|.|, oblique to the lattice.
fn rotate(o: [f64; 3], angle: f64, dim: u32) -> [f64; 3] {
    let axis = if dim == 2 {
        [0.0, 0.0, 1.0]
    } else {
        let l = 14f64.sqrt();
        [1.0 / l, 2.0 / l, 3.0 / l]
    };
    // Rodrigues: o cos + (axis x o) sin + axis (axis . o)(1 - cos).
    let (s, c) = angle.sin_cos();
    let cross = [
        axis[1] * o[2] - axis[2] * o[1],
        axis[2] * o[0] - axis[0] * o[2],
        axis[0] * o[1] - axis[1] * o[0],
    ];
    let dot = axis[0] * o[0] + axis[1] * o[1] + axis[2] * o[2];
    std::array::from_fn(|k| o[k] * c + cross[k] * s + axis[k] * dot * (1.0 - c))
}

/// A small deterministic generator (SplitMix64), so the starts are the same everywhere.
struct SplitMix64(u64);

impl SplitMix64 {
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}
