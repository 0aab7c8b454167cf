//! Every generated kernel has three f32 CPU bodies on x86-64: for the baseline (SSE2), and
//! compiled for x86-64-v3 (AVX2, FMA, ...) and x86-64-v4 (AVX-512), which the CPU backend
//! runs where the CPU has those features. Rust never fuses a multiply and an add on its own,
//! so they must compute the same bits: scenes run with each copy the CPU has must leave the
//! baseline's positions, velocities, pressures and densities, and its statistics, after every
//! step. The scenes cover the solvers, both boundary kinds, both SPH kernel functions, a
//! periodic axis and adaptivity, in 2-D and 3-D. A copy the CPU lacks is reported skipped.

use adasph_backends::CpuBackend;
use adasph_runtime::cpu_launch::KernelCopy;
use adasph_runtime::scene::Scene;
use adasph_runtime::{Backend, HostData};
use adasph_solvers::simulation::Simulation;

fn scene(file: &str, sets: &[&str]) -> Scene {
    let path = format!("{}/../scenes/{file}", env!("CARGO_MANIFEST_DIR"));
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Scene::load(std::path::Path::new(&path), &sets).unwrap()
}

fn backend<const D: usize>(copy: KernelCopy) -> Box<dyn Backend> {
    let b = CpuBackend::<f32, D>::new().with_kernel_copy(copy);
    assert_eq!(b.kernel_copy(), copy, "the backend runs another copy");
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

fn same_bits(label: &str, make: impl Fn() -> Scene, dim: u32, steps: usize) {
    let pick = |copy| {
        if dim == 2 {
            backend::<2>(copy)
        } else {
            backend::<3>(copy)
        }
    };
    let baseline = run(make(), pick(KernelCopy::Baseline), steps);
    for copy in [KernelCopy::X86_64V3, KernelCopy::X86_64V4] {
        if !copy.runs_here() {
            eprintln!("{label}: {}: skipped (this CPU lacks its features)", copy.name());
            continue;
        }
        let wide = run(make(), pick(copy), steps);
        for (k, (a, b)) in wide.iter().zip(&baseline).enumerate() {
            assert_eq!(a.1, b.1, "{label}: {}: step {} statistics", copy.name(), k + 1);
            for (f, (x, y)) in ["x", "v", "p", "rho"].iter().zip(a.0.iter().zip(&b.0)) {
                assert!(
                    x == y,
                    "{label}: {}: field {f} differs after step {}",
                    copy.name(),
                    k + 1
                );
            }
        }
    }
    // The runs moved: equal resting states would prove little.
    let (first, last) = (&baseline[0].0[0], &baseline[steps - 1].0[0]);
    assert!(first != last, "{label}: the particles did not move");
}

#[test]
fn every_kernel_copy_computes_the_same_bits() {
    let dam_2d = |sets: &'static [&'static str]| move || scene("dam_break_2d.json", sets);
    same_bits("2-D dam break, DFSPH, particle walls", dam_2d(&[]), 2, 12);
    same_bits(
        "2-D dam break, IISPH, SDF walls, Wendland C4",
        dam_2d(&["solver.kind=iisph", "boundary.method=sdf", "kernel=wendland_c4"]),
        2,
        12,
    );
    same_bits(
        "2-D dam break, WCSPH",
        dam_2d(&["solver.kind=wcsph", "viscosity.kind=xsph"]),
        2,
        12,
    );
    same_bits(
        "Taylor-Green vortex, periodic in x and y",
        || scene("validation/taylor_green.json", &[]),
        2,
        8,
    );
    same_bits(
        "adaptive 2-D dam break",
        || scene("dam_break_adaptive_2d.json", &[]),
        2,
        6,
    );
    same_bits(
        "3-D dam break, DFSPH, coarse",
        || scene("dam_break_3d.json", &["particle_radius=0.05"]),
        3,
        8,
    );
}
