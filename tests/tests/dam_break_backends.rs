//! The CPU and the GPU backend run the small 2-D dam break (scenes/dam_break_2d.json, DFSPH,
//! particle walls) alike: after 20 steps every particle is where the other backend has one,
//! within 1e-4 of the spacing (on lavapipe: 2.6e-6 dx after one step, 8.2e-6 dx after 20;
//! when the divergence solve still counted the pairs at exactly h, rounding flipped its
//! neighbour threshold and the mismatch reached 7.6e-4 dx); after 500 steps the statistics
//! (mean density error, kinetic energy, surge front) agree within 2 %. Particles are matched
//! by position (the backends may sort particles of one cell differently), by brute force.
//! Both solves make a fixed 4 iterations, so that both backends do the same arithmetic: with
//! a tolerance, f32 rounding can flip a stop decision, and the runs then differ by one
//! iteration's correction.

use adasph_runtime::BackendSelector;
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::Simulation;
use adasph_tests::test_backend;

fn scene() -> Scene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/dam_break_2d.json");
    let fixed = [
        "solver.min_iterations=4",
        "solver.divergence_min_iterations=4",
        "solver.max_iterations=4",
    ];
    let sets: Vec<String> = fixed.iter().map(|s| s.to_string()).collect();
    Scene::load(std::path::Path::new(path), &sets).unwrap()
}

struct Run {
    positions: Vec<[f64; 2]>,
    mean_density_error: f64,
    kinetic: f64,
    front: f64,
}

fn run(selector: BackendSelector, steps: usize) -> Option<Run> {
    let backend = test_backend(selector, 2)?;
    let mut sim = Simulation::with_backend(scene(), backend).unwrap();
    let mut error_sum = 0.0;
    let mut kinetic = 0.0;
    for _ in 0..steps {
        let s = sim.step().unwrap();
        error_sum += s.density_error_percent;
        kinetic = s.kinetic_energy;
    }
    let x = sim.download("x").unwrap().as_real().unwrap().to_vec();
    let positions: Vec<[f64; 2]> = x.chunks(2).map(|c| [c[0], c[1]]).collect();
    let front = positions.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max);
    Some(Run {
        positions,
        mean_density_error: error_sum / steps as f64,
        kinetic,
        front,
    })
}

/// The largest distance from a particle of `a` to the nearest particle of `b`.
fn largest_mismatch(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .map(|p| {
            b.iter()
                .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

#[test]
fn twenty_steps_give_the_same_positions_on_cpu_and_gpu() {
    let Some(gpu) = run(BackendSelector::Gpu, 20) else {
        return;
    };
    let cpu = run(BackendSelector::Cpu, 20).unwrap();
    assert_eq!(cpu.positions.len(), gpu.positions.len());
    let dx = scene().particle_spacing;
    let mismatch =
        largest_mismatch(&cpu.positions, &gpu.positions).max(largest_mismatch(&gpu.positions, &cpu.positions));
    eprintln!("20 steps: largest CPU/GPU position mismatch {:.3e} dx", mismatch / dx);
    assert!(mismatch < 1e-4 * dx, "positions differ by {} dx", mismatch / dx);
    // The run moved: a comparison of two resting states would prove nothing.
    let start = scene().fluid_positions();
    let moved = cpu
        .positions
        .iter()
        .map(|p| {
            start
                .chunks(2)
                .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    assert!(moved > 1e-3 * dx, "the fluid did not move ({} dx)", moved / dx);
}

#[test]
fn five_hundred_steps_give_the_same_statistics_on_cpu_and_gpu() {
    let Some(gpu) = run(BackendSelector::Gpu, 500) else {
        return;
    };
    let cpu = run(BackendSelector::Cpu, 500).unwrap();
    let x0 = scene().fluid[0].min[0];
    let rel = |a: f64, b: f64| (a - b).abs() / a.abs().max(b.abs()).max(1e-300);
    eprintln!(
        "500 steps: density error {:.4} / {:.4} %, kinetic {:.5} / {:.5} J, front {:.5} / {:.5} m (cpu / gpu)",
        cpu.mean_density_error, gpu.mean_density_error, cpu.kinetic, gpu.kinetic, cpu.front, gpu.front
    );
    assert!(rel(cpu.mean_density_error, gpu.mean_density_error) < 0.02);
    assert!(rel(cpu.kinetic, gpu.kinetic) < 0.02);
    assert!(rel(cpu.front - x0, gpu.front - x0) < 0.02);
    assert!(cpu.kinetic > 0.0 && cpu.front > scene().fluid[0].max[0]);
}
