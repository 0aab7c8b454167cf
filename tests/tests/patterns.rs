//! `adasph patterns` through the library: one pattern reproduces the stored one's error, the
//! objective's Jacobian matches finite differences, its residuals are the measure's, the
//! optimiser recovers from a perturbed start, and bad options or a bad data file are errors.

use adasph::patterns::objective::{Objective, optimiser_lattice};
use adasph::patterns::{PatternsOptions, optimiser, run};
use adasph_runtime::SphKernelKind;
use adasph_solvers::split_patterns::{PatternData, PatternKind, SplitLattice, split_pattern};

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("adasph-patterns-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn one_pattern_reproduces_the_stored_error() {
    let out = temp_dir("n2");
    for (dim, n) in [(2u32, 2usize), (3, 4)] {
        let options = PatternsOptions {
            out: Some(out.clone()),
            dims: vec![dim],
            kernels: vec![SphKernelKind::WendlandC4],
            n: Some(n),
            ..Default::default()
        };
        let mut log = Vec::new();
        let report = run(&options, &mut log).unwrap();
        assert_eq!(report.rows.len(), 1);
        let row = &report.rows[0];
        assert!(row.optimised_mean < row.regular_mean, "{row:?}");
        let stored = split_pattern(PatternKind::Optimised, dim, SphKernelKind::WendlandC4, 2.0, n).unwrap();
        let stored_error = adasph_solvers::split_patterns::density_errors(dim, SphKernelKind::WendlandC4, 2.0, &stored)
            .unwrap()
            .mean_abs;
        assert!(
            (row.optimised_mean - stored_error).abs() <= 1e-6 * stored_error,
            "{dim}-D n = {n}: {} against the stored {stored_error}",
            row.optimised_mean
        );
        // The written file holds what was computed, merged with the earlier run's set.
        let data = PatternData::parse(&std::fs::read_to_string(out.join("split_patterns.json")).unwrap()).unwrap();
        let set = data.set(dim, SphKernelKind::WendlandC4, 2.0).unwrap();
        assert_eq!(set.patterns.len(), 1);
        assert_eq!(set.patterns[0].n, n);
        let csv = std::fs::read_to_string(out.join("patterns.csv")).unwrap();
        assert_eq!(csv.lines().count(), 2, "{csv}");
        let md = std::fs::read_to_string(out.join("patterns.md")).unwrap();
        assert!(md.contains(&format!("| {n} | ")), "{md}");
    }
    let data = PatternData::parse(&std::fs::read_to_string(out.join("split_patterns.json")).unwrap()).unwrap();
    assert_eq!(data.sets.len(), 2);
    let _ = std::fs::remove_dir_all(&out);
}

/// A pattern off every symmetry, one child beyond the barrier and one mass beyond its bound.
fn awkward_parameters(objective: &Objective) -> Vec<f64> {
    let mut x = Vec::new();
    for c in 0..objective.n {
        for k in 0..objective.dim {
            x.push(0.17 * ((c * 7 + k * 3) as f64).sin());
        }
    }
    x[0] = 0.55;
    for c in 0..objective.n {
        x.push(0.3 * (c as f64 * 1.3).cos());
    }
    let last = x.len() - 1;
    x[last] = -1.5;
    x
}

#[test]
fn jacobian_matches_finite_differences() {
    for (dim, kernel, n) in [
        (2u32, SphKernelKind::WendlandC4, 5usize),
        (2, SphKernelKind::CubicSpline, 3),
        (3, SphKernelKind::WendlandC4, 6),
        (3, SphKernelKind::CubicSpline, 4),
    ] {
        let objective = Objective::new(&optimiser_lattice(dim, kernel, 2.0).unwrap(), n);
        let x = awkward_parameters(&objective);
        let mut jac = Vec::new();
        objective.evaluate(&x, Some(&mut jac));
        let cols = objective.parameters();
        let step = 1e-6;
        let mut worst: f64 = 0.0;
        for p in 0..cols {
            let mut plus = x.clone();
            let mut minus = x.clone();
            plus[p] += step;
            minus[p] -= step;
            let (rp, rm) = (objective.evaluate(&plus, None), objective.evaluate(&minus, None));
            for row in 0..objective.residuals() {
                let fd = (rp[row] - rm[row]) / (2.0 * step);
                worst = worst.max((fd - jac[row * cols + p]).abs());
            }
        }
        assert!(worst < 1e-5, "{dim}-D {kernel:?} n = {n}: Jacobian off by {worst}");
    }
}

#[test]
fn residuals_are_the_measured_errors() {
    for dim in [2u32, 3] {
        let kernel = SphKernelKind::WendlandC4;
        let pattern = split_pattern(PatternKind::Optimised, dim, kernel, 2.0, 7).unwrap();
        let objective = Objective::new(&optimiser_lattice(dim, kernel, 2.0).unwrap(), 7);
        let r = objective.evaluate(&objective.encode(&pattern), None);
        let measured = SplitLattice::for_pattern(dim, kernel, 2.0, &pattern)
            .unwrap()
            .density_errors(&pattern)
            .unwrap();
        for (c, e) in measured.children.iter().enumerate() {
            assert!((r[c] - e).abs() < 1e-12, "{dim}-D child {c}: {} against {e}", r[c]);
        }
        // Every reached neighbour's error is one of the objective's residuals.
        for e in &measured.neighbours {
            assert!(r[7..].iter().any(|v| (v - e).abs() < 1e-12), "{dim}-D: {e}");
        }
    }
}

#[test]
fn optimiser_recovers_from_a_perturbed_start() {
    let (dim, kernel, n) = (3u32, SphKernelKind::WendlandC4, 8usize);
    let objective = Objective::new(&optimiser_lattice(dim, kernel, 2.0).unwrap(), n);
    let stored = objective.encode(&split_pattern(PatternKind::Optimised, dim, kernel, 2.0, n).unwrap());
    let optimum = objective.cost(&stored);
    let perturbed: Vec<f64> = stored
        .iter()
        .enumerate()
        .map(|(k, v)| v + 0.02 * ((k as f64) * 2.1).sin())
        .collect();
    let start = objective.cost(&perturbed);
    assert!(start > 2.0 * optimum, "{start} against {optimum}");
    let found = optimiser::minimise(&objective, &perturbed, optimiser::Settings::default());
    assert!(found.cost < start);
    assert!(
        found.cost <= optimum * 1.05,
        "{} against the stored {optimum}",
        found.cost
    );
}

#[test]
fn bad_options_and_data_are_errors() {
    let out = temp_dir("bad");
    let options = |n| PatternsOptions {
        out: Some(out.clone()),
        dims: vec![2],
        kernels: vec![SphKernelKind::WendlandC4],
        n: Some(n),
        ..Default::default()
    };
    let e = run(&options(17), &mut Vec::new()).unwrap_err();
    assert!(e.to_string().contains("not 17"), "{e}");
    // A data file that does not parse is reported, not overwritten.
    std::fs::create_dir_all(&out).unwrap();
    let path = out.join("split_patterns.json");
    std::fs::write(&path, "{ broken").unwrap();
    let e = run(&options(2), &mut Vec::new()).unwrap_err();
    assert!(e.to_string().contains("split_patterns.json"), "{e}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "{ broken");
    let _ = std::fs::remove_dir_all(&out);
}
