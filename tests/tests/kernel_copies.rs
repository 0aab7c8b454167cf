//! Every generated kernel has two CPU bodies on x86-64, one for the baseline (SSE2) and one
//! compiled for x86-64-v3 (AVX2, FMA, ...), which the CPU backend runs where the CPU has those
//! features. Rust never fuses a multiply and an add on its own, so the two must compute the
//! same bits: scenes run with either copy must leave identical positions, velocities and
//! pressures, and identical statistics, after every step. The scenes cover the solvers, both
//! boundary kinds, both SPH kernel functions and a periodic axis, in 2-D and 3-D, in f32 and
//! f64. On a CPU without x86-64-v3 both runs take the baseline copy and the test says so.

use adasph_backends::CpuBackend;
use adasph_runtime::cpu_launch::has_x86_64_v3;
use adasph_runtime::scene::Scene;
use adasph_runtime::{Backend, HostData};
use adasph_solvers::simulation::Simulation;

fn scene(file: &str, sets: &[&str]) -> Scene {
    let path = format!("{}/../scenes/{file}", env!("CARGO_MANIFEST_DIR"));
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::load(std::path::Path::new(&path), &sets).unwrap()
}

fn backend<S: adasph_runtime::Scalar, const D: usize>(baseline: bool) -> Box<dyn Backend> {
    let b = CpuBackend::<S, D>::new();
    let b = if baseline { b.with_baseline_code() } else { b };
    // The runs differ in the copy they take wherever the CPU has a second one.
    assert_eq!(
        b.runs_x86_64_v3(),
        !baseline && has_x86_64_v3(),
        "ADASPH_CPU_BASELINE is set?"
    );
    Box::new(b)
}

/// The fields after each of `steps` steps, and each step's statistics row.
fn run(scene: Scene, backend: Box<dyn Backend>, steps: usize) -> Vec<(Vec<HostData>, String)> {
    let mut sim = Simulation::with_backend(scene, backend).unwrap();
    (0..steps)
        .map(|_| {
            let stats = sim.step().unwrap();
            let fields = ["x", "v", "p", "rho"]
                .iter()
                .map(|f| sim.download(f).unwrap())
                .collect();
            (fields, format!("{stats:?}"))
        })
        .collect()
}

fn same_bits(label: &str, make: impl Fn() -> Scene, dim: u32, f64_backend: bool, steps: usize) {
    let pick = |baseline: bool| match (dim, f64_backend) {
        (2, false) => backend::<f32, 2>(baseline),
        (2, true) => backend::<f64, 2>(baseline),
        (_, false) => backend::<f32, 3>(baseline),
        (_, true) => backend::<f64, 3>(baseline),
    };
    let wide = run(make(), pick(false), steps);
    let baseline = run(make(), pick(true), steps);
    for (k, (a, b)) in wide.iter().zip(&baseline).enumerate() {
        assert_eq!(a.1, b.1, "{label}: step {} statistics", k + 1);
        for (f, (x, y)) in ["x", "v", "p", "rho"].iter().zip(a.0.iter().zip(&b.0)) {
            assert!(x == y, "{label}: field {f} differs after step {}", k + 1);
        }
    }
    // The runs moved: equal resting states would prove little.
    let (first, last) = (&wide[0].0[0], &wide[steps - 1].0[0]);
    assert!(first != last, "{label}: the particles did not move");
}

#[test]
fn both_kernel_copies_compute_the_same_bits() {
    if !has_x86_64_v3() {
        eprintln!("this CPU lacks x86-64-v3: both runs take the baseline copies");
    }
    let dam_2d = |sets: &'static [&'static str]| move || scene("dam_break_2d.json", sets);
    same_bits("2-D dam break, DFSPH, particle walls", dam_2d(&[]), 2, false, 12);
    same_bits("2-D dam break, DFSPH, f64", dam_2d(&[]), 2, true, 6);
    same_bits(
        "2-D dam break, IISPH, SDF walls, Wendland C4",
        dam_2d(&["solver.kind=iisph", "boundary.method=sdf", "kernel=wendland_c4"]),
        2,
        false,
        12,
    );
    same_bits(
        "2-D dam break, WCSPH",
        dam_2d(&["solver.kind=wcsph", "viscosity.kind=xsph"]),
        2,
        false,
        12,
    );
    same_bits(
        "Taylor-Green vortex, periodic in x and y",
        || scene("validation/taylor_green.json", &[]),
        2,
        false,
        8,
    );
    same_bits(
        "adaptive 2-D dam break",
        || scene("dam_break_adaptive_2d.json", &[]),
        2,
        false,
        6,
    );
    same_bits(
        "3-D dam break, DFSPH, coarse",
        || scene("dam_break_3d.json", &["particle_radius=0.05"]),
        3,
        false,
        8,
    );
}
