//! One stress trial: a scene run on a backend until a time or a step count, watched step by
//! step. A divergence is an outcome, not an error: the trial records where it stopped.

use adasph_runtime::BackendSelector;
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::{Simulation, SimulationError};

/// When a trial ends.
#[derive(Clone, Copy, Debug)]
pub enum Stop {
    Time(f64),
    Steps(u64),
}

/// What a trial saw, per step.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sample {
    pub step: u64,
    pub time: f64,
    pub kinetic: f64,
    pub density_error_percent: f64,
    /// The largest x of a fluid particle.
    pub front: f64,
    /// The height under which 95 % of the fluid particles are.
    pub surface: f64,
}

#[derive(Debug, Default)]
pub struct TrialOutcome {
    pub steps: u64,
    pub time: f64,
    pub particles: usize,
    pub max_density_error_percent: f64,
    pub mean_density_error_percent: f64,
    pub max_escaped: u32,
    pub max_kinetic: f64,
    /// The initial kinetic energy plus the potential energy above the domain's floor: more
    /// kinetic energy than this needs a driving force, so it bounds a stable run.
    pub energy_bound: f64,
    pub mass_start: f64,
    pub mass_end: f64,
    pub min_dt: f64,
    /// The message of the divergence that ended the trial early, if one did.
    pub diverged: Option<String>,
    pub samples: Vec<Sample>,
}

impl TrialOutcome {
    /// No divergence, no escaped particle, mean compression under 1 %, kinetic energy within
    /// the energy the scene starts with.
    pub fn stable(&self) -> bool {
        self.diverged.is_none()
            && self.max_escaped == 0
            && self.mean_density_error_percent < 1.0
            && self.max_kinetic <= self.energy_bound
    }

    /// |m_end / m_start - 1|.
    pub fn mass_drift(&self) -> f64 {
        (self.mass_end / self.mass_start - 1.0).abs()
    }

    /// Why the trial is unstable, in a few words ("" when stable).
    pub fn finding(&self) -> String {
        let mut why = Vec::new();
        if let Some(d) = &self.diverged {
            why.push(d.clone());
        }
        if self.max_escaped > 0 {
            why.push(format!("{} escaped", self.max_escaped));
        }
        if self.mean_density_error_percent >= 1.0 {
            why.push(format!("mean compression {:.2} %", self.mean_density_error_percent));
        }
        if self.max_kinetic > self.energy_bound {
            why.push(format!(
                "kinetic energy {:.3e} J above the {:.3e} J the scene holds",
                self.max_kinetic, self.energy_bound
            ));
        }
        why.join("; ")
    }
}

/// Every `every` steps (and at the last) the positions are downloaded for `front` and
/// `surface`; the other samples carry the last values.
pub struct Trial {
    pub scene: Scene,
    pub selector: BackendSelector,
    pub stop: Stop,
    pub every: u64,
}

fn positions(sim: &mut Simulation) -> Result<Vec<f64>, SimulationError> {
    Ok(sim.download("x")?.as_real().unwrap_or(&[]).to_vec())
}

fn front_and_surface(x: &[f64], dim: usize) -> (f64, f64) {
    let front = x.chunks(dim).map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max);
    let mut ys: Vec<f64> = x.chunks(dim).map(|p| p[1]).collect();
    ys.sort_by(f64::total_cmp);
    let surface = ys.get((ys.len() as f64 * 0.95) as usize).copied().unwrap_or(f64::NAN);
    (front, surface)
}

impl Trial {
    /// `scene` on the f32 CPU backend until `end` seconds, without position samples.
    pub fn cpu_until(scene: Scene, end: f64) -> Trial {
        Trial {
            scene,
            selector: BackendSelector::Cpu,
            stop: Stop::Time(end),
            every: u64::MAX,
        }
    }

    /// Run it; `prepare` may change the initial state (a particle moved into a wall).
    pub fn run(
        self,
        prepare: impl FnOnce(&mut Simulation) -> Result<(), SimulationError>,
    ) -> Result<TrialOutcome, SimulationError> {
        let dim = self.scene.dimension as usize;
        let floor = self.scene.domain.min[1];
        let g = self.scene.gravity.iter().map(|c| c * c).sum::<f64>().sqrt();
        let mut sim = Simulation::new(self.scene, self.selector)?;
        prepare(&mut sim)?;
        let x = positions(&mut sim)?;
        let v = sim.download("v")?.as_real().unwrap_or(&[]).to_vec();
        let m = sim.download("m")?.as_real().unwrap_or(&[]).to_vec();
        let mut out = TrialOutcome {
            particles: m.len(),
            mass_start: sim.fluid_mass()?,
            min_dt: f64::INFINITY,
            ..TrialOutcome::default()
        };
        out.energy_bound = m
            .iter()
            .enumerate()
            .map(|(k, mk)| {
                let speed2: f64 = v[k * dim..(k + 1) * dim].iter().map(|c| c * c).sum();
                mk * (0.5 * speed2 + g * (x[k * dim + 1] - floor))
            })
            .sum();
        let (mut front, mut surface) = front_and_surface(&x, dim);
        let mut error_sum = 0.0;
        out.mass_end = out.mass_start;
        loop {
            let done = match self.stop {
                Stop::Time(t) => sim.time() >= t - 1e-12,
                Stop::Steps(n) => sim.steps() >= n,
            };
            if done {
                break;
            }
            let s = match sim.step() {
                Ok(s) => s,
                Err(SimulationError::Diverged { step, time, reason }) => {
                    out.diverged = Some(format!("diverged at step {step} (t = {time:.4} s): {reason}"));
                    break;
                }
                Err(e) => return Err(e),
            };
            out.steps = s.step;
            out.time = s.time;
            out.min_dt = out.min_dt.min(s.dt);
            out.mass_end = s.fluid_mass;
            out.max_escaped = out.max_escaped.max(s.escaped);
            out.max_kinetic = out.max_kinetic.max(s.kinetic_energy);
            out.max_density_error_percent = out.max_density_error_percent.max(s.density_error_max_percent);
            error_sum += s.density_error_percent;
            if s.step % self.every.max(1) == 0 {
                (front, surface) = front_and_surface(&positions(&mut sim)?, dim);
            }
            out.samples.push(Sample {
                step: s.step,
                time: s.time,
                kinetic: s.kinetic_energy,
                density_error_percent: s.density_error_percent,
                front,
                surface,
            });
        }
        if out.steps > 0 {
            out.mean_density_error_percent = error_sum / out.steps as f64;
        }
        if out.diverged.is_none()
            && let Some(last) = out.samples.last_mut()
        {
            (last.front, last.surface) = front_and_surface(&positions(&mut sim)?, dim);
        }
        Ok(out)
    }
}
