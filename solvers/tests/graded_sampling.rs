//! The graded initial sampling of adaptive scenes (solvers/src/adaptivity/graded_sampling.rs):
//! the Martin & Moyce column at a/dx = 20 in its tank, against the uniform lattice it merges.

use adasph_backends::test_backend;
use adasph_runtime::BackendSelector;
use adasph_runtime::scene::Scene;
use adasph_solvers::adaptivity::SurfaceDistanceSizing;
use adasph_solvers::adaptivity::graded_sampling::{graded_sampling, open_to_air};
use adasph_solvers::simulation::Simulation;

/// a/dx = 20 for the simulation test; the sampling test takes the shipped scene's a/dx = 60.
const SPACING: f64 = 0.0028575;
const SHIPPED_SPACING: f64 = 0.0009525;

fn scene(spacing: f64, extra: &[&str]) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/dam_break_adaptive_2d.json");
    let mut sets = vec![format!("particle_spacing={spacing}")];
    sets.extend(extra.iter().map(|s| s.to_string()));
    Scene::load(&path, &sets).unwrap()
}

fn sizing(scene: &Scene) -> SurfaceDistanceSizing {
    SurfaceDistanceSizing::for_scene(scene, scene.adaptivity.as_ref().unwrap())
}

#[test]
fn graded_sampling_merges_the_finest_lattice_into_coarser_ones_away_from_free_faces() {
    let scene = scene(SHIPPED_SPACING, &[]);
    let sizing = sizing(&scene);
    let sdf = scene.sdf_scene();
    let g = graded_sampling(&scene, &sizing, &|p| open_to_air(&scene, &sdf, p));
    let uniform = scene.fluid_positions();
    let n_fine = uniform.len() / 2;
    let m_f = sizing.finest_mass;

    // The cells hold exactly the lattice's mass.
    let total: f64 = g.masses.iter().sum();
    assert!(
        (total - n_fine as f64 * m_f).abs() <= 1e-12 * total,
        "{total} against {n_fine} x {m_f}"
    );
    // 2383 of 7021 (at a/dx = 20, where the column is 20 spacings wide: 573 of 741).
    assert!(5 * g.len() < 2 * n_fine, "{} particles for {n_fine}", g.len());

    // Levels 0, 1, 2 (alpha 16 in 2-D: spacings 1, 2, 4): mass 4^l m_f, support 2^l h_f,
    // at the centroid of the lattice points of the cell, so on the level's own lattice.
    let block = &scene.fluid[0];
    let (x_min, y_min) = (uniform[0], uniform[1]);
    let mut per_level = [0usize; 3];
    for k in 0..g.len() {
        let level = (g.masses[k] / m_f).log(4.0).round() as i32;
        assert!((0..=2).contains(&level), "mass {}", g.masses[k]);
        let width = (1u32 << level) as f64;
        per_level[level as usize] += 1;
        assert!((g.masses[k] - width * width * m_f).abs() <= 1e-12 * g.masses[k]);
        assert!((g.supports[k] - width * sizing.finest_support).abs() <= 1e-12);
        let (x, y) = (g.positions[2 * k], g.positions[2 * k + 1]);
        assert!(x > block.min[0] && x < block.max[0] && y > block.min[1] && y < block.max[1]);
        for (c, lo) in [(x, x_min), (y, y_min)] {
            let cell = (c - lo) / SHIPPED_SPACING - 0.5 * (width - 1.0);
            assert!(
                (cell / width - (cell / width).round()).abs() < 1e-6,
                "level {level} at {c}: not on its lattice"
            );
        }
        assert_eq!(g.velocities[2 * k], 0.0);
    }
    assert!(per_level.iter().all(|&n| n > 0), "{per_level:?}");

    // The free faces (top, right) carry the finest particles; the walls' corner (left and
    // bottom are walled, not free) the coarsest.
    let top = (0..g.len()).max_by(|&a, &b| g.positions[2 * a + 1].total_cmp(&g.positions[2 * b + 1]));
    let right = (0..g.len()).max_by(|&a, &b| g.positions[2 * a].total_cmp(&g.positions[2 * b]));
    for k in [top.unwrap(), right.unwrap()] {
        assert!(
            (g.masses[k] - m_f).abs() <= 1e-12 * m_f,
            "face particle mass {}",
            g.masses[k]
        );
    }
    let corner = (0..g.len())
        .min_by(|&a, &b| {
            let ra = g.positions[2 * a] + g.positions[2 * a + 1];
            let rb = g.positions[2 * b] + g.positions[2 * b + 1];
            ra.total_cmp(&rb)
        })
        .unwrap();
    assert!(
        (g.masses[corner] - 16.0 * m_f).abs() <= 1e-12 * m_f,
        "corner mass {}",
        g.masses[corner]
    );
    // Every particle holds at most the target at its cell's lattice point closest to a free
    // face (the top and the right; the left and the bottom are walls): lambda <= 1, in the
    // keep band's middle.
    let (x_max, y_max) = (
        uniform.chunks(2).map(|p| p[0]).fold(f64::MIN, f64::max),
        uniform.chunks(2).map(|p| p[1]).fold(f64::MIN, f64::max),
    );
    for k in 0..g.len() {
        let half = 0.5 * (g.supports[k] / sizing.finest_support - 1.0) * SHIPPED_SPACING;
        let d = (x_max - (g.positions[2 * k] + half)).min(y_max - (g.positions[2 * k + 1] + half));
        let target = sizing.target_mass_at(d.max(0.0), 2);
        assert!(
            g.masses[k] <= target * (1.0 + 1e-9),
            "mass {} above target {target} at {d}",
            g.masses[k]
        );
    }
    eprintln!("graded: {} particles ({per_level:?} per level) for {n_fine}", g.len());
}

#[test]
fn a_graded_start_is_settled_at_rest() {
    for sel in BackendSelector::ALL {
        let Some(backend) = test_backend(sel, 2) else {
            continue;
        };
        let scene = scene(SPACING, &[]);
        let n_fine = scene.fluid_particle_count() as usize;
        let mut sim = Simulation::with_backend(scene, backend).unwrap();
        assert_eq!((sim.time(), sim.steps()), (0.0, 0), "{sel}");
        assert!(sim.particles() < n_fine, "{sel}: {} of {n_fine}", sim.particles());
        let st = sim.step().unwrap();
        assert_eq!(st.adapt.splits, 0, "{sel}: a graded start splits");
        // Unsettled, the level boundaries err by up to 2.6 % in density, and the first solve
        // moved particles at 3.5 m/s (a/dx = 60). `max_speed` is taken at the start of a
        // step: the second step's is the first solve's. Free fall alone gives g dt = 0.003
        // m/s.
        assert!(st.density_error_percent < 0.1, "{sel}: {}", st.density_error_percent);
        let st = sim.step().unwrap();
        assert!(st.max_speed < 0.05, "{sel}: {} m/s", st.max_speed);
        eprintln!(
            "{sel}: first step density error {:.4} %, largest speed {:.4} m/s",
            st.density_error_percent, st.max_speed
        );
    }
}

#[test]
fn a_graded_start_settles_where_it_was_sampled() {
    for sel in BackendSelector::ALL {
        let Some(backend) = test_backend(sel, 2) else {
            continue;
        };
        // The validation column: `centered` sampling, whose first layer also sums over rho0
        // against the SDF walls (the shipped scene samples `inset`).
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenes/validation/dam_break_martin_moyce_adaptive.json");
        let scene = Scene::load(&path, &[format!("particle_spacing={SPACING}")]).unwrap();
        let lattice = scene.fluid_positions();
        let uniform_mass = (lattice.len() / 2) as f64 * sizing(&scene).finest_mass;
        let outermost = |p: &[f64], axis: usize| p.chunks(2).map(|q| q[axis]).fold(f64::MIN, f64::max);
        let mut sim = Simulation::with_backend(scene, backend).unwrap();
        let x = sim.download("x").unwrap().as_real().unwrap().to_vec();
        let m: f64 = sim.download("m").unwrap().as_real().unwrap().iter().sum();
        // Without the seam relief the level seams pushed the free faces out while settling:
        // the front by 2.5 spacings at a/dx = 60.
        for axis in [0, 1] {
            let moved = (outermost(&x, axis) - outermost(&lattice, axis)) / SPACING;
            eprintln!("{sel}: axis {axis}: the settled start's outermost layer moved {moved:.3} spacings");
            assert!(moved.abs() < 0.25, "{sel}: axis {axis}: {moved} spacings");
        }
        // The relief takes mass only from over-dense particles, the seams' excess: 1.17 % with
        // the case's finest band of 2 supports (0.89 % with 3, whose seams lie deeper).
        let taken = 1.0 - m / uniform_mass;
        eprintln!("{sel}: the relief took {:.3} % of the mass", 100.0 * taken);
        assert!((1e-4..0.02).contains(&taken), "{sel}: {taken}");
    }
}
