//! The fluid particles downloaded from a simulation, and what the cases measure on them: a
//! Shepard-interpolated pressure gauge and the count of close neighbours (to tell the body
//! of the fluid from isolated spray).

use adasph_runtime::point_grid::PointGrid;
use adasph_runtime::sph_kernel::w_of;
use adasph_runtime::{SVec, SphKernelKind};
use adasph_solvers::simulation::{Simulation, SimulationError};

pub struct Snapshot {
    pub dim: usize,
    /// `dim` coordinates per particle.
    pub x: Vec<f64>,
    /// The physical pressure ([`Simulation::pressure`]).
    pub p: Vec<f64>,
    /// The volume m / rho.
    pub volume: Vec<f64>,
    /// `dim` velocity components per particle (empty unless asked for).
    pub v: Vec<f64>,
}

fn real(sim: &mut Simulation, name: &str) -> Result<Vec<f64>, SimulationError> {
    let d = sim.download(name)?;
    Ok(match d {
        adasph_runtime::HostData::Real(v) | adasph_runtime::HostData::Vec(v) => v,
        _ => Vec::new(),
    })
}

impl Snapshot {
    /// Positions only (no pressure download).
    pub fn positions(sim: &mut Simulation) -> Result<Snapshot, SimulationError> {
        Ok(Snapshot {
            dim: sim.scene().dimension as usize,
            x: real(sim, "x")?,
            p: Vec::new(),
            volume: Vec::new(),
            v: Vec::new(),
        })
    }

    /// Positions, velocities and volumes (no pressure download).
    pub fn with_velocity(sim: &mut Simulation) -> Result<Snapshot, SimulationError> {
        let m = real(sim, "m")?;
        let rho = real(sim, "rho")?;
        Ok(Snapshot {
            dim: sim.scene().dimension as usize,
            x: real(sim, "x")?,
            p: Vec::new(),
            volume: m.iter().zip(&rho).map(|(m, r)| m / r).collect(),
            v: real(sim, "v")?,
        })
    }

    pub fn with_pressure(sim: &mut Simulation) -> Result<Snapshot, SimulationError> {
        let m = real(sim, "m")?;
        let rho = real(sim, "rho")?;
        Ok(Snapshot {
            dim: sim.scene().dimension as usize,
            x: real(sim, "x")?,
            p: sim.pressure()?,
            volume: m.iter().zip(&rho).map(|(m, r)| m / r).collect(),
            v: Vec::new(),
        })
    }

    pub fn len(&self) -> usize {
        self.x.len() / self.dim
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn position(&self, k: usize) -> &[f64] {
        &self.x[k * self.dim..(k + 1) * self.dim]
    }

    /// The Shepard interpolation sum_j V_j p_j W / sum_j V_j W at `probe` (an SPH pressure
    /// gauge; normalised, so a probe on a wall averages the fluid beside it); 0 where no
    /// particle is within the support `h`.
    pub fn shepard_pressure(&self, kind: SphKernelKind, h: f64, probe: [f64; 3]) -> f64 {
        self.shepard(kind, h, probe, |k| [self.p[k], 0.0, 0.0])[0]
    }

    /// The Shepard-interpolated velocity at `probe` (as [`Self::shepard_pressure`]).
    pub fn shepard_velocity(&self, kind: SphKernelKind, h: f64, probe: [f64; 3]) -> [f64; 3] {
        let d = self.dim;
        self.shepard(kind, h, probe, |k| {
            std::array::from_fn(|a| if a < d { self.v[k * d + a] } else { 0.0 })
        })
    }

    fn shepard(&self, kind: SphKernelKind, h: f64, probe: [f64; 3], value: impl Fn(usize) -> [f64; 3]) -> [f64; 3] {
        let (mut num, mut den) = ([0.0; 3], 0.0);
        for k in 0..self.len() {
            let x = self.position(k);
            let w = if self.dim == 2 {
                w_of::<f64, 2>(kind, SVec([probe[0] - x[0], probe[1] - x[1]]), h)
            } else {
                w_of::<f64, 3>(kind, SVec([probe[0] - x[0], probe[1] - x[1], probe[2] - x[2]]), h)
            };
            if w > 0.0 {
                let f = value(k);
                for a in 0..3 {
                    num[a] += self.volume[k] * w * f[a];
                }
                den += self.volume[k] * w;
            }
        }
        if den > 0.0 { num.map(|n| n / den) } else { [0.0; 3] }
    }

    /// The mean of velocity component `component` over the particles of each row of a
    /// lattice: row r holds the particles with `origin + r spacing <= x[axis] < origin +
    /// (r + 1) spacing`, `rows` rows. Returns (row centre, mean) for the rows that hold any.
    pub fn row_means(&self, axis: usize, component: usize, origin: f64, spacing: f64, rows: usize) -> Vec<(f64, f64)> {
        let d = self.dim;
        let mut sum = vec![(0.0, 0usize); rows];
        for k in 0..self.len() {
            let r = ((self.x[k * d + axis] - origin) / spacing).floor();
            if r >= 0.0 && (r as usize) < rows {
                let slot = &mut sum[r as usize];
                slot.0 += self.v[k * d + component];
                slot.1 += 1;
            }
        }
        sum.iter()
            .enumerate()
            .filter(|(_, s)| s.1 > 0)
            .map(|(r, s)| (origin + (r as f64 + 0.5) * spacing, s.0 / s.1 as f64))
            .collect()
    }

    /// For every particle, the number of other particles closer than `radius`.
    pub fn neighbour_counts(&self, radius: f64) -> Vec<u32> {
        let d = self.dim;
        let grid = PointGrid::new((0..self.len()).map(|k| self.position(k)), d, [0.0; 3], radius);
        let r2 = radius * radius;
        (0..self.len())
            .map(|k| {
                let xi = self.position(k);
                let mut n = 0;
                grid.for_each_near(xi, |j| {
                    let xj = self.position(j);
                    let dist2: f64 = (0..d).map(|a| (xi[a] - xj[a]).powi(2)).sum();
                    if j != k && dist2 < r2 {
                        n += 1;
                    }
                });
                n
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lattice(n: usize, dx: f64) -> Snapshot {
        let mut x = Vec::new();
        for j in 0..n {
            for i in 0..n {
                x.extend([(i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx]);
            }
        }
        let len = n * n;
        Snapshot {
            dim: 2,
            p: (0..len).map(|k| x[2 * k + 1] * 10.0).collect(),
            volume: vec![dx * dx; len],
            v: (0..len).flat_map(|k| [x[2 * k + 1], -x[2 * k]]).collect(),
            x,
        }
    }

    #[test]
    fn shepard_reproduces_a_linear_field_inside() {
        let s = lattice(20, 0.01);
        let p = s.shepard_pressure(SphKernelKind::WendlandC4, 0.03, [0.1, 0.1, 0.0]);
        assert!((p - 1.0).abs() < 1e-9, "{p}");
    }

    #[test]
    fn shepard_velocity_and_row_means_reproduce_a_linear_field() {
        let s = lattice(20, 0.01);
        let v = s.shepard_velocity(SphKernelKind::WendlandC4, 0.03, [0.1, 0.05, 0.0]);
        assert!((v[0] - 0.05).abs() < 1e-9 && (v[1] + 0.1).abs() < 1e-9, "{v:?}");
        // Rows along y: u = y at the row centres.
        let rows = s.row_means(1, 0, 0.0, 0.01, 20);
        assert_eq!(rows.len(), 20);
        for (y, u) in rows {
            assert!((u - y).abs() < 1e-12, "row at {y}: {u}");
        }
    }

    #[test]
    fn an_isolated_particle_has_no_neighbours() {
        let mut s = lattice(4, 0.01);
        s.x.extend([1.0, 1.0]);
        let counts = s.neighbour_counts(0.015);
        assert_eq!(counts[s.len() - 1], 0);
        // An inner lattice particle: 4 at dx and 4 at sqrt(2) dx < 1.5 dx.
        assert_eq!(counts[5], 8);
    }
}
