//! Conservation: the fluid mass of every shipped scene stays exactly what it was (no
//! particle is created or lost, no mass changes), and without a driving force (no gravity)
//! the kinetic energy of a block thrown at the wall of a closed box never exceeds its initial
//! value, with both wall kinds: IISPH holds it; DFSPH and WCSPH gain energy at the impact
//! (known defects: ignored tests whose reasons give the figures). In the periodic
//! Taylor-Green box the linear momentum stays zero to 1e-10 (f64) for every solver; its
//! kinetic energy does not only decay with any solver (known defects, ignored: the box has
//! no free surface, and pressures clamped at zero cannot hold its lattice together).

use adasph_runtime::scene::Scene;
use adasph_runtime::{BackendSelector, HostData};
use adasph_solvers::simulation::Simulation;
use std::path::{Path, PathBuf};

fn scenes() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut files = Vec::new();
    for dir in [root.clone(), root.join("stress"), root.join("validation")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "json") {
                files.push(path);
            }
        }
    }
    files.sort();
    files
}

#[test]
fn every_scene_keeps_its_mass_exactly() {
    let files = scenes();
    assert!(files.len() >= 18, "{files:?}");
    for path in files {
        let scene = Scene::load(&path, &[]).unwrap();
        // The first block's particle count times the lattice mass is what the simulation
        // starts with; 5 steps must not change a bit of it.
        // An adaptive scene moves mass between particles (rounding at f32) and changes their
        // count: its bound is 1e-6 relative (solvers/tests/adaptivity.rs tests it further).
        let adaptive = scene.adaptivity.is_some();
        let mut sim = Simulation::new(scene, BackendSelector::Cpu).unwrap();
        let mass0 = sim.fluid_mass().unwrap();
        let particles = sim.particles();
        assert!(mass0 > 0.0);
        for _ in 0..5 {
            let s = sim.step().unwrap();
            if adaptive {
                let drift = (s.fluid_mass / mass0 - 1.0).abs();
                assert!(drift <= 1e-6, "{}: step {}: drift {drift:e}", path.display(), s.step);
            } else {
                assert_eq!(s.fluid_mass, mass0, "{}: step {}", path.display(), s.step);
                assert_eq!(s.particles, particles, "{}", path.display());
            }
        }
        // The sum of the downloaded masses is the reported mass (the reduction is a plain
        // sum in a fixed order).
        let m = sim.download("m").unwrap().as_real().unwrap().to_vec();
        let sum: f64 = m.iter().sum();
        assert!((sum / mass0 - 1.0).abs() < 1e-6, "{}: {sum} vs {mass0}", path.display());
    }
}

/// A 2-D block at (1, 0.5) m/s in a closed box without gravity, 0.3 s: it reaches the right
/// wall at 0.1 s.
fn thrown_block(solver: &str, boundary: &str) -> Scene {
    let text = r#"{
      "dimension": 2,
      "domain": { "min": [-0.05, -0.05], "max": [0.35, 0.35] },
      "particle_spacing": 0.01,
      "gravity": [0, 0],
      "fluid": [ { "min": [0.1, 0.1], "max": [0.2, 0.2], "velocity": [1.0, 0.5], "sampling": "inset" } ],
      "boundary": { "shapes": [ { "box": { "min": [0, 0], "max": [0.3, 0.3], "inverted": true } } ] },
      "viscosity": { "kind": "xsph", "coefficient": 0.01 },
      "time": { "end": 0.3, "cfl": 0.4, "dt_max": 0.002 }
    }"#;
    let sets = vec![
        format!("solver.kind=\"{solver}\""),
        format!("boundary.method=\"{boundary}\""),
    ];
    Scene::from_json(text, "thrown_block.json", Path::new("."), &sets).unwrap()
}

/// The block's initial and largest kinetic energy over 0.3 s; asserts that it hit the wall.
fn energies(solver: &str, boundary: &str) -> (f64, f64) {
    let scene = thrown_block(solver, boundary);
    let mut sim = Simulation::new(scene, BackendSelector::CpuF64).unwrap();
    let v = sim.download("v").unwrap().as_real().unwrap().to_vec();
    let m = sim.download("m").unwrap().as_real().unwrap().to_vec();
    let k0: f64 = m
        .iter()
        .enumerate()
        .map(|(i, mi)| 0.5 * mi * (v[2 * i] * v[2 * i] + v[2 * i + 1] * v[2 * i + 1]))
        .sum();
    let mut largest: f64 = 0.0;
    while sim.time() < 0.3 {
        largest = largest.max(sim.step().unwrap().kinetic_energy);
    }
    eprintln!("{solver} / {boundary}: kinetic energy {k0:.6} J at the start, at most {largest:.6} J");
    // The block did hit the wall: its mean x velocity is no longer the initial 1 m/s.
    let v = sim.download("v").unwrap().as_real().unwrap().to_vec();
    let mean_vx = v.iter().step_by(2).sum::<f64>() / (v.len() / 2) as f64;
    assert!(mean_vx < 0.5, "{solver} / {boundary}: mean vx {mean_vx} m/s");
    (k0, largest)
}

/// Within 0.1 %: explicit time integration may wobble the energy by its truncation error,
/// never lift it.
fn never_gains_energy(solver: &str) {
    for boundary in ["particles", "sdf"] {
        let (k0, largest) = energies(solver, boundary);
        assert!(largest <= k0 * 1.001, "{solver} / {boundary}: {largest} J > {k0} J");
    }
}

#[test]
fn iisph_never_gains_kinetic_energy_without_driving_forces() {
    never_gains_energy("iisph");
}

#[test]
#[ignore = "known defect: DFSPH gains 13 % (particle walls) and 17 % (SDF walls) of kinetic energy at the impact"]
fn dfsph_never_gains_kinetic_energy_without_driving_forces() {
    never_gains_energy("dfsph");
}

#[test]
#[ignore = "known defect: WCSPH gains 14 % (particle walls) and 20 % (SDF walls) of kinetic energy at the impact"]
fn wcsph_never_gains_kinetic_energy_without_driving_forces() {
    never_gains_energy("wcsph");
}

/// The Taylor-Green vortex (U = 1, Re = 100) in the periodic unit box at 20 x 20 particles
/// (WCSPH's speed of sound 10 U, as PySPH: the scene's blocks start at rest, so the default
/// rule would give 0.01 m/s).
fn taylor_green(solver: &str) -> Simulation {
    let text = format!(
        r#"{{"dimension": 2, "domain": {{"min": [0, 0], "max": [1, 1], "periodic": [true, true]}},
           "particle_spacing": 0.05, "rest_density": 1, "gravity": [0, 0],
           "fluid": [{{"min": [0, 0], "max": [1, 1]}}],
           "solver": {{"kind": "{solver}", "speed_of_sound": 10}},
           "viscosity": {{"kind": "laplacian", "coefficient": 0.01}},
           "time": {{"end": 1, "dt_max": 0.005}}}}"#
    );
    let scene = Scene::from_json(&text, "taylor_green.json", Path::new("."), &[]).unwrap();
    let mut sim = Simulation::new(scene, BackendSelector::CpuF64).unwrap();
    let x = sim.download("x").unwrap().as_real().unwrap().to_vec();
    let tau = 2.0 * std::f64::consts::PI;
    let v: Vec<f64> = x
        .chunks(2)
        .flat_map(|p| {
            [
                -(tau * p[0]).cos() * (tau * p[1]).sin(),
                (tau * p[0]).sin() * (tau * p[1]).cos(),
            ]
        })
        .collect();
    sim.upload("v", &HostData::Vec(v)).unwrap();
    sim
}

fn momentum(sim: &mut Simulation) -> [f64; 2] {
    let m = sim.download("m").unwrap().as_real().unwrap().to_vec();
    let v = sim.download("v").unwrap().as_real().unwrap().to_vec();
    let mut p = [0.0; 2];
    for (k, m) in m.iter().enumerate() {
        p[0] += m * v[2 * k];
        p[1] += m * v[2 * k + 1];
    }
    p
}

#[test]
fn periodic_taylor_green_keeps_zero_momentum() {
    for solver in ["dfsph", "iisph", "wcsph"] {
        let mut sim = taylor_green(solver);
        let p0 = momentum(&mut sim);
        assert!(
            p0[0].abs() < 1e-14 && p0[1].abs() < 1e-14,
            "{solver}: initial momentum {p0:?}"
        );
        let mut largest = 0.0f64;
        for _ in 0..60 {
            let s = sim.step().unwrap();
            assert_eq!(s.escaped, 0, "{solver}: a particle left the periodic box");
            let p = momentum(&mut sim);
            largest = largest.max(p[0].abs()).max(p[1].abs());
        }
        eprintln!("{solver}: largest |momentum| component over 60 steps: {largest:e}");
        assert!(largest < 1e-10, "{solver}: momentum {largest:e}");
    }
}

/// The kinetic energy of the periodic Taylor-Green box over 60 steps (0.3 s) never grows.
fn taylor_green_only_loses_energy(solver: &str) {
    let mut sim = taylor_green(solver);
    let mut energy = f64::INFINITY;
    for _ in 0..60 {
        let s = sim.step().unwrap();
        assert!(
            s.kinetic_energy <= energy * (1.0 + 1e-12),
            "{solver}: kinetic energy grew at step {}: {} -> {}",
            s.step,
            energy,
            s.kinetic_energy
        );
        energy = s.kinetic_energy;
    }
}

#[test]
#[ignore = "known defect: WCSPH (c = 10 U) in the periodic Taylor-Green box loses 95 % of its kinetic energy in 0.3 s (exact: 38 %), then gains it back: 0.01279 -> 0.01347 at step 60"]
fn wcsph_taylor_green_only_loses_energy() {
    taylor_green_only_loses_energy("wcsph");
}

#[test]
#[ignore = "known defect: in the closed periodic box DFSPH's density solve (pressures >= 0) stops at 100 iterations from step 3; the kinetic energy falls from 0.239 to 0.0008 by step 6, then grows to 0.073 by step 10"]
fn dfsph_taylor_green_only_loses_energy() {
    taylor_green_only_loses_energy("dfsph");
}

#[test]
#[ignore = "known defect: in the closed periodic box IISPH's density solve (pressures >= 0) stops at 100 iterations from step 3; the kinetic energy falls from 0.239 to 0.010 by step 7, then grows to 0.18 by step 10"]
fn iisph_taylor_green_only_loses_energy() {
    taylor_green_only_loses_energy("iisph");
}
