//! The time loop: restart bit for bit, and a scene pays only for the modules it enables.

use adasph_runtime::BackendSelector;
use adasph_runtime::output::Checkpoint;
use adasph_runtime::scene::Scene;
use adasph_solvers::simulation::Simulation;

fn scene(overrides: &[&str]) -> Scene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/hydrostatic_2d.json");
    let sets: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::load(std::path::Path::new(path), &sets).unwrap()
}

fn fields(sim: &mut Simulation) -> Vec<Vec<f64>> {
    ["x", "v", "rho"]
        .iter()
        .map(|f| sim.download(f).unwrap().as_real().unwrap().to_vec())
        .collect()
}

#[test]
fn a_resumed_run_equals_an_uninterrupted_one_bit_for_bit() {
    for solver in ["\"dfsph\"", "\"wcsph\""] {
        let kind = format!("solver.kind={solver}");
        let overrides = ["boundary.method=\"sdf\"", "fluid[0].min=[0.0025,0.0025]", kind.as_str()];
        let mut straight = Simulation::new(scene(&overrides), BackendSelector::Cpu).unwrap();
        for _ in 0..40 {
            straight.step().unwrap();
        }
        let mut first = Simulation::new(scene(&overrides), BackendSelector::Cpu).unwrap();
        for _ in 0..20 {
            first.step().unwrap();
        }
        // Through the file format, as `adasph run --resume` does.
        let bytes = first.checkpoint().unwrap().to_bytes();
        let checkpoint = Checkpoint::from_bytes(&bytes, std::path::Path::new("memory")).unwrap();
        let mut resumed = Simulation::new(scene(&overrides), BackendSelector::Cpu).unwrap();
        resumed.restore(&checkpoint).unwrap();
        for _ in 0..20 {
            resumed.step().unwrap();
        }
        assert_eq!(resumed.steps(), straight.steps());
        assert_eq!(resumed.time().to_bits(), straight.time().to_bits(), "{solver}");
        assert_eq!(
            fields(&mut resumed),
            fields(&mut straight),
            "{solver}: the fields differ"
        );
    }
}

#[test]
fn wcsph_scene_allocates_and_launches_no_dfsph_module() {
    let mut sim = Simulation::new(scene(&["solver.kind=\"wcsph\""]), BackendSelector::Cpu).unwrap();
    sim.step().unwrap();
    let report = sim.memory_report();
    let names: Vec<&str> = report.fields.iter().map(|f| f.name.as_str()).collect();
    for dfsph_field in ["alpha", "p_step", "pv", "pv_step", "deviation", "dp"] {
        assert!(
            !names.contains(&dfsph_field),
            "WCSPH allocated `{dfsph_field}`: {names:?}"
        );
    }
    assert!(names.contains(&"p"), "WCSPH needs its pressure");
    // One pipeline per kernel launched, none for modules the scene does not enable.
    let launched = sim.enabled_kernels();
    assert_eq!(sim.backend().pipelines_built(), launched.len());
    assert!(launched.iter().all(|k| !k.name.starts_with("dfsph")));

    // Without warm starts every DFSPH kernel but the warm start runs in two steps.
    let overrides = ["viscosity.kind=\"none\"", "solver.warm_start=false"];
    let mut dfsph = Simulation::new(scene(&overrides), BackendSelector::Cpu).unwrap();
    dfsph.step().unwrap();
    dfsph.step().unwrap();
    let launched = dfsph.enabled_kernels();
    assert_eq!(dfsph.backend().pipelines_built(), launched.len() - 1);
    assert!(launched.iter().any(|k| k.name == "warm_start_pressure"));
    assert!(
        launched.iter().all(|k| k.name != "xsph_viscosity"),
        "viscosity `none` launches no viscosity kernel"
    );
}
