//! The online pattern correction (solvers/src/adaptivity/pattern_correction.rs): after a
//! split, the children move so that the densities summed with the actual neighbourhood and
//! walls come closer to those summed just before the split.

use adasph_backends::test_backend;
use adasph_runtime::scene::Scene;
use adasph_runtime::sph_kernel::w_of;
use adasph_runtime::{BackendSelector, SVec};
use adasph_solvers::simulation::Simulation;

/// The Martin & Moyce column at a/dx = 20, sampled at twice the finest spacing: the first
/// pass splits its outer layers (beside the free faces and the walls) into four each.
const SPACING: f64 = 0.0028575;
const CORRECTION_STEPS: u32 = 4;

fn scene(correction_steps: u32) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/dam_break_adaptive_2d.json");
    Scene::load(
        &path,
        &[
            format!("particle_spacing={SPACING}"),
            "adaptivity.initial_sampling=\"uniform\"".to_string(),
            format!("adaptivity.initial_spacing={}", 2.0 * SPACING),
            format!("adaptivity.pattern_correction={correction_steps}"),
        ],
    )
    .unwrap()
}

fn reals(sim: &mut Simulation, field: &str) -> Vec<f64> {
    sim.download(field).unwrap().as_real().unwrap().to_vec()
}

/// The fields of a split's error, downloaded after a density summation.
struct SplitState {
    kind: adasph_runtime::SphKernelKind,
    x: Vec<f64>,
    m: Vec<f64>,
    h: Vec<f64>,
    walls: Vec<f64>,
    blend: Vec<f64>,
    reference: Vec<f64>,
    hidden: Vec<f64>,
    successors: Vec<u32>,
}

impl SplitState {
    fn download(sim: &mut Simulation) -> Self {
        SplitState {
            kind: sim.scene().kernel,
            x: reals(sim, "x"),
            m: reals(sim, "m"),
            h: reals(sim, "h"),
            walls: reals(sim, "boundary_density"),
            blend: reals(sim, "blend"),
            reference: reals(sim, "blend_density"),
            hidden: reals(sim, "hidden_jump"),
            successors: sim.download("successors").unwrap().as_u32().unwrap().to_vec(),
        }
    }

    fn len(&self) -> usize {
        self.m.len()
    }

    /// The particles whose blend the split started.
    fn fresh(&self) -> Vec<usize> {
        (0..self.len()).filter(|&k| self.blend[k] >= 1.0).collect()
    }

    /// rho_pre,k: a child's parent density, a neighbour's reference without its hidden jump.
    fn target(&self, k: usize) -> f64 {
        self.reference[k] - if self.successors[k] >= 2 { 0.0 } else { self.hidden[k] }
    }

    /// rho_k at positions `p`, summed pair by pair (the walls' term as the step computed it).
    fn density(&self, k: usize, p: &[f64]) -> f64 {
        let mut rho = self.walls[k];
        for j in 0..self.len() {
            let r = SVec::<f64, 2>([p[2 * k] - p[2 * j], p[2 * k + 1] - p[2 * j + 1]]);
            rho += self.m[j] * w_of(self.kind, r, 0.5 * (self.h[k] + self.h[j]));
        }
        rho
    }
}

/// sum_k (rho_k - rho_pre,k)^2 over the particles whose blend the split started, with rho_k
/// summed here pair by pair, and their number.
fn brute_force_split_error(sim: &mut Simulation) -> (f64, usize) {
    let state = SplitState::download(sim);
    let fresh = state.fresh();
    let sum = fresh
        .iter()
        .map(|&k| (state.density(k, &state.x) - state.target(k)).powi(2))
        .sum();
    (sum, fresh.len())
}

#[test]
fn the_online_correction_lowers_the_split_density_error() {
    for sel in BackendSelector::ALL {
        let Some(backend) = test_backend(sel, 2) else {
            continue;
        };
        let mut sim = Simulation::with_backend(scene(CORRECTION_STEPS), backend).unwrap();
        let mass: f64 = reals(&mut sim, "m").iter().sum();
        let before = sim.particles();
        let stats = sim.step().unwrap();
        assert!(stats.adapt.splits > 0, "{sel}: the first pass split nothing");
        let errors = sim.pattern_correction_errors().to_vec();
        let after = sim.split_density_error().unwrap().expect("the correction is on");
        eprintln!(
            "{sel}: {} of {before} particles split; split density error per step {errors:?}, after {after:.1}",
            stats.adapt.splits
        );
        assert_eq!(errors.len(), CORRECTION_STEPS as usize, "{sel}");
        // Each step lowers the error, and together they remove more than half of it.
        for pair in errors.windows(2) {
            assert!(pair[1] < pair[0], "{sel}: {errors:?}");
        }
        assert!(
            after < errors[CORRECTION_STEPS as usize - 1],
            "{sel}: {after} after {errors:?}"
        );
        assert!(after < 0.5 * errors[0], "{sel}: {after} against {}", errors[0]);

        // The kernel's error against the densities summed pair by pair.
        let (brute, fresh) = brute_force_split_error(&mut sim);
        eprintln!(
            "{sel}: {fresh} fresh blends; root mean square error {:.1} kg/m^3 before, {:.1} after",
            (errors[0] / fresh as f64).sqrt(),
            (after / fresh as f64).sqrt()
        );
        let tolerance = if sel == BackendSelector::CpuF64 { 1e-9 } else { 0.05 };
        assert!(fresh > 4 * stats.adapt.splits as usize, "{sel}: {fresh} fresh blends");
        assert!(
            (brute - after).abs() <= tolerance * brute,
            "{sel}: the kernel's {after} against {brute} summed pair by pair"
        );

        // Only positions moved: the mass is the split's, to rounding.
        let now: f64 = reals(&mut sim, "m").iter().sum();
        let rounding = if sel == BackendSelector::CpuF64 { 1e-12 } else { 1e-5 };
        assert!((now - mass).abs() <= rounding * mass, "{sel}: {now} against {mass}");
    }
}

/// Without the correction the module's fields and kernels are absent and the split's
/// children keep their pattern positions.
#[test]
fn without_the_correction_a_scene_has_none_of_its_fields() {
    let sim = Simulation::new(scene(0), BackendSelector::CpuF64).unwrap();
    let fields: Vec<&str> = sim.plan().fields().map(|(name, _)| name).collect();
    for field in ["hidden_jump", "pattern_shift"] {
        assert!(!fields.contains(&field), "{field} in {fields:?}");
    }
    let with = Simulation::new(scene(CORRECTION_STEPS), BackendSelector::CpuF64).unwrap();
    let fields: Vec<&str> = with.plan().fields().map(|(name, _)| name).collect();
    for field in ["hidden_jump", "pattern_shift"] {
        assert!(fields.contains(&field), "{field} not in {fields:?}");
    }
}

/// The kernel's move of each child away from the walls points down the gradient of E,
/// differentiated here by central differences of the densities summed pair by pair (so a
/// wrong sign or a missing term of d rho / d x_c shows).
#[test]
fn each_child_moves_down_the_split_error_gradient() {
    for sel in BackendSelector::ALL {
        let Some(backend) = test_backend(sel, 2) else {
            continue;
        };
        let mut sim = Simulation::with_backend(scene(CORRECTION_STEPS), backend).unwrap();
        assert!(sim.step().unwrap().adapt.splits > 0, "{sel}");
        // A fresh summation at the corrected positions, then one more correction step.
        sim.split_density_error().unwrap();
        let state = SplitState::download(&mut sim);
        sim.pattern_correction_step().unwrap();
        let moved = reals(&mut sim, "x");
        let shift = reals(&mut sim, "pattern_shift");
        let (x, h, n) = (&state.x, &state.h, state.len());
        for k in 0..2 * n {
            // The same order: the step's search found the particles where they were.
            assert!(
                (moved[k] - shift[k] - x[k]).abs() <= 1e-6 * (1.0 + x[k].abs()),
                "{sel}: {k}"
            );
        }
        let fresh = state.fresh();
        let (mut checked, mut worst) = (0, 1.0f64);
        for &c in &fresh {
            if state.successors[c] < 2 || state.walls[c] != 0.0 {
                continue;
            }
            // E restricted to the fresh particles whose density x_c reaches.
            let reach = 2.0 * h.iter().copied().fold(0.0, f64::max);
            let near: Vec<usize> = fresh
                .iter()
                .copied()
                .filter(|&k| (x[2 * k] - x[2 * c]).hypot(x[2 * k + 1] - x[2 * c + 1]) < reach)
                .collect();
            let error = |p: &[f64]| -> f64 {
                near.iter()
                    .map(|&k| (state.density(k, p) - state.target(k)).powi(2))
                    .sum()
            };
            let eps = 1e-5 * h[c];
            let mut gradient = [0.0; 2];
            let mut p = x.clone();
            for (axis, g) in gradient.iter_mut().enumerate() {
                p[2 * c + axis] = x[2 * c + axis] + eps;
                let up = error(&p);
                p[2 * c + axis] = x[2 * c + axis] - eps;
                let down = error(&p);
                p[2 * c + axis] = x[2 * c + axis];
                *g = (up - down) / (2.0 * eps);
            }
            let (s, g) = ([shift[2 * c], shift[2 * c + 1]], gradient);
            let (ls, lg) = (s[0].hypot(s[1]), g[0].hypot(g[1]));
            if ls == 0.0 || lg == 0.0 {
                continue;
            }
            let cos = -(s[0] * g[0] + s[1] * g[1]) / (ls * lg);
            worst = worst.min(cos);
            checked += 1;
        }
        eprintln!("{sel}: {checked} children away from the walls, the least cos(shift, -grad E) {worst:.5}");
        assert!(checked >= 20, "{sel}: {checked} children checked");
        let least = if sel == BackendSelector::CpuF64 { 0.999 } else { 0.95 };
        assert!(worst > least, "{sel}: cos {worst}");
    }
}
