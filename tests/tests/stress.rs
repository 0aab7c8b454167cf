//! `adasph stress --quick` through the library: every case for every solver and wall kind
//! reported, the files complete, and the figures that must hold whatever the stability:
//! mass exact in every trial, the long run's drift measured, the f32 / f64 comparison made.

use adasph::stress::{self, BOUNDARIES, SOLVERS, StressOptions};

#[test]
fn quick_stress_reports_every_case_for_every_combination() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("adasph-stress-quick-{}", std::process::id()));
    let options = StressOptions {
        quick: true,
        out: out.clone(),
        scenes: root.join("scenes/stress"),
    };
    let mut log = Vec::new();
    let report = stress::run(&options, &mut log).unwrap();
    let log = String::from_utf8(log).unwrap();
    eprintln!("{log}");

    // 3 CFL factors, the long run, the impact, 3 bad states, f32 vs f64: 9 per combination.
    assert_eq!(report.findings.len(), SOLVERS.len() * BOUNDARIES.len() * 9);
    for solver in SOLVERS {
        for boundary in BOUNDARIES {
            let of = |case: &str| {
                report
                    .findings
                    .iter()
                    .filter(|f| f.case == case && f.solver == solver && f.boundary == boundary)
                    .count()
            };
            assert_eq!(of("cfl sweep"), 3, "{solver} {boundary}");
            for case in [
                "long run",
                "impact",
                "overlapping blocks",
                "jittered lattice",
                "particle in a wall",
                "f32 vs f64",
            ] {
                assert_eq!(of(case), 1, "{case} {solver} {boundary}");
            }
        }
    }
    for f in &report.findings {
        // Every trial made steps, and an unstable one says why.
        assert!(f.steps > 0, "{}", f.line());
        assert_eq!(f.stable, f.note.is_empty(), "{}", f.line());
        // No particle is created or removed: the mass is exact.
        assert_eq!(f.mass_drift, 0.0, "{}", f.line());
        assert!(log.contains(&f.line()));
    }
    let metric = |case: &str, name: &str| {
        report
            .findings
            .iter()
            .filter(|f| f.case == case)
            .map(|f| f.metrics.iter().find(|m| m.0 == name).map(|m| m.1))
            .collect::<Vec<_>>()
    };
    // The long run measured its drift wherever it ran to the end.
    for (f, drift) in report
        .findings
        .iter()
        .filter(|f| f.case == "long run")
        .zip(metric("long run", "surface_drift_dx"))
    {
        if f.note.is_empty() {
            assert!(drift.is_some_and(f64::is_finite), "{}", f.line());
        }
    }
    // f32 against f64: the relative kinetic energy difference is a real, small-ish number
    // for the stable runs (the two runs start from the same state).
    for (f, k) in report
        .findings
        .iter()
        .filter(|f| f.case == "f32 vs f64")
        .zip(metric("f32 vs f64", "kinetic_max_relative_difference"))
    {
        let k = k.unwrap();
        assert!(k.is_finite() && k >= 0.0, "{}", f.line());
    }
    assert_eq!(report.largest_stable_cfl.len(), SOLVERS.len() * BOUNDARIES.len());

    let csv = std::fs::read_to_string(out.join("stress.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(stress::CSV_HEADER));
    assert_eq!(lines.count(), report.findings.len());
    let md = std::fs::read_to_string(out.join("stress.md")).unwrap();
    assert!(md.contains("largest stable CFL factor"));
    assert_eq!(
        md.matches("| cfl sweep |").count(),
        SOLVERS.len() * BOUNDARIES.len() * 3
    );
    // One plot per series kind: valid PNGs with something drawn.
    for name in ["cfl_sweep.png", "long_run.png", "precision.png"] {
        let bytes = std::fs::read(out.join(name)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{name} is not a PNG");
        assert!(bytes.len() > 10_000, "{name}: only {} bytes", bytes.len());
    }
    let _ = std::fs::remove_dir_all(&out);
}
