//! Split patterns (WK21): the tables' invariants and packing, the lattice density-error
//! measure against an independent brute-force sum, the optimised patterns against the
//! regular ones, and the loader's errors.

use adasph_runtime::sph_kernel::w_of;
use adasph_runtime::{SVec, SphKernelKind};
use adasph_solvers::split_patterns::stored::{STORED_DATA, optimised_pattern};
use adasph_solvers::split_patterns::{
    MAX_CHILDREN, MIN_CHILDREN, PatternError, PatternKind, SplitPattern, TABLE_CHILDREN, density_errors, first_child,
    pattern_table, split_pattern,
};

const KERNELS: [SphKernelKind; 2] = [SphKernelKind::WendlandC4, SphKernelKind::CubicSpline];
const KINDS: [PatternKind; 2] = [PatternKind::Regular, PatternKind::Optimised];

#[test]
fn every_table_is_complete_and_well_formed() {
    for kind in KINDS {
        for dim in [2u32, 3] {
            for kernel in KERNELS {
                let table = pattern_table(kind, dim, kernel, 2.0).unwrap();
                assert_eq!(table.mass_fractions.len(), TABLE_CHILDREN);
                assert_eq!(table.offsets.len(), TABLE_CHILDREN * dim as usize);
                for n in MIN_CHILDREN..=MAX_CHILDREN {
                    let p = table.pattern(dim, n).unwrap();
                    let case = format!("{kind:?} {dim}-D {kernel:?} n = {n}");
                    assert_eq!(p.n, n, "{case}");
                    assert_eq!(p.offsets.len(), n, "{case}");
                    assert_eq!(p.mass_fractions.len(), n, "{case}");
                    let sum: f64 = p.mass_fractions.iter().sum();
                    assert!((sum - 1.0).abs() <= 1e-12, "{case}: fractions sum to {sum}");
                    assert!(p.mass_fractions.iter().all(|f| *f > 0.0), "{case}");
                    for o in &p.offsets {
                        assert!(o.iter().all(|v| v.is_finite()), "{case}: {o:?}");
                        let r = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
                        assert!(r < 1.0, "{case}: a child {r} support radii out");
                        if dim == 2 {
                            assert_eq!(o[2], 0.0, "{case}");
                        }
                    }
                    // The table gives what split_pattern gives.
                    assert_eq!(p, split_pattern(kind, dim, kernel, 2.0, n).unwrap(), "{case}");
                }
            }
        }
    }
}

#[test]
fn packed_layout() {
    assert_eq!(first_child(2), 0);
    assert_eq!(first_child(3), 2);
    assert_eq!(first_child(4), 5);
    assert_eq!(first_child(16), 119);
    assert_eq!(TABLE_CHILDREN, 135);
    // Each n's children follow the previous n's.
    for n in MIN_CHILDREN..MAX_CHILDREN {
        assert_eq!(first_child(n) + n, first_child(n + 1));
    }
    let table = pattern_table(PatternKind::Optimised, 3, SphKernelKind::WendlandC4, 2.0).unwrap();
    let p7 = split_pattern(PatternKind::Optimised, 3, SphKernelKind::WendlandC4, 2.0, 7).unwrap();
    let start = first_child(7);
    for c in 0..7 {
        assert_eq!(table.mass_fractions[start + c], p7.mass_fractions[c]);
        assert_eq!(&table.offsets[3 * (start + c)..3 * (start + c + 1)], &p7.offsets[c][..]);
    }
}

#[test]
fn regular_patterns_are_equal_masses_centred_on_the_parent() {
    for dim in [2u32, 3] {
        for n in MIN_CHILDREN..=MAX_CHILDREN {
            let p = split_pattern(PatternKind::Regular, dim, SphKernelKind::WendlandC4, 2.0, n).unwrap();
            assert!(p.mass_fractions.iter().all(|f| *f == 1.0 / n as f64));
            for k in 0..3 {
                let centroid: f64 = p.offsets.iter().map(|o| o[k]).sum::<f64>() / n as f64;
                assert!(centroid.abs() < 1e-15, "{dim}-D n = {n}: centroid {centroid}");
            }
        }
    }
    // n = 2^d: the sub-cell centres, +-dx/4 = +-h/8 per axis at support factor 2.
    for (dim, n) in [(2u32, 4usize), (3, 8)] {
        let p = split_pattern(PatternKind::Regular, dim, SphKernelKind::WendlandC4, 2.0, n).unwrap();
        for o in &p.offsets {
            for v in &o[..dim as usize] {
                assert!((v.abs() - 0.125).abs() < 1e-15, "{dim}-D: {o:?}");
            }
        }
    }
}

/// An independent density sum: a cube of lattice sites, every pair summed.
fn brute_force_errors(dim: usize, kernel: SphKernelKind, p: &SplitPattern) -> (f64, f64) {
    let dx = 0.5; // support factor 2, h = 1
    let steps = 8i64;
    let mut lattice = Vec::new();
    for a in -steps..=steps {
        for b in -steps..=steps {
            for c in if dim == 3 { -steps..=steps } else { 0..=0 } {
                lattice.push([a as f64 * dx, b as f64 * dx, c as f64 * dx]);
            }
        }
    }
    let w = |r: [f64; 3], h: f64| {
        if dim == 2 {
            w_of::<f64, 2>(kernel, SVec([r[0], r[1]]), h)
        } else {
            w_of::<f64, 3>(kernel, SVec(r), h)
        }
    };
    let diff = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    // The lattice mass from the lattice itself: rest density 1 at the origin.
    let mass = 1.0 / lattice.iter().map(|&x| w(x, 1.0)).sum::<f64>();
    // Particles: (position, mass, support); the parent (the origin) replaced by the children.
    let mut particles: Vec<([f64; 3], f64, f64)> = lattice
        .iter()
        .filter(|x| x.iter().any(|v| *v != 0.0))
        .map(|&x| (x, mass, 1.0))
        .collect();
    let lattice_count = particles.len();
    for (o, f) in p.offsets.iter().zip(&p.mass_fractions) {
        particles.push((*o, mass * f, f.powf(1.0 / dim as f64)));
    }
    let mut errors = Vec::new();
    for (k, &(x, _, hk)) in particles.iter().enumerate() {
        let reached = k >= lattice_count
            || particles[lattice_count..].iter().any(|&(y, _, hc)| {
                let r = diff(x, y);
                (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() < 0.5 * (hk + hc)
            });
        if reached {
            let rho: f64 = particles
                .iter()
                .map(|&(y, m, h)| m * w(diff(x, y), 0.5 * (hk + h)))
                .sum();
            errors.push((rho - 1.0).abs());
        }
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    (mean, errors.iter().copied().fold(0.0, f64::max))
}

#[test]
fn measure_matches_a_brute_force_sum() {
    for (dim, kernel, kind, n) in [
        (2u32, SphKernelKind::WendlandC4, PatternKind::Optimised, 5usize),
        (2, SphKernelKind::CubicSpline, PatternKind::Regular, 3),
        (3, SphKernelKind::WendlandC4, PatternKind::Regular, 8),
        (3, SphKernelKind::WendlandC4, PatternKind::Optimised, 6),
    ] {
        let p = split_pattern(kind, dim, kernel, 2.0, n).unwrap();
        let e = density_errors(dim, kernel, 2.0, &p).unwrap();
        let (mean, max) = brute_force_errors(dim as usize, kernel, &p);
        let case = format!("{kind:?} {dim}-D {kernel:?} n = {n}");
        assert!(
            (e.mean_abs - mean).abs() < 1e-12,
            "{case}: {} against {mean}",
            e.mean_abs
        );
        assert!((e.max_abs - max).abs() < 1e-12, "{case}: {} against {max}", e.max_abs);
        assert_eq!(e.children.len(), n);
        assert!(e.mean_abs > 1e-5, "{case}: a split leaves some error");
    }
}

#[test]
fn an_unsplit_parent_has_no_error() {
    // One "child" with the whole mass at the centre is the parent itself.
    for dim in [2u32, 3] {
        for kernel in KERNELS {
            let p = SplitPattern {
                n: 1,
                offsets: vec![[0.0; 3]],
                mass_fractions: vec![1.0],
            };
            let e = density_errors(dim, kernel, 2.0, &p).unwrap();
            assert!(e.max_abs < 1e-13, "{dim}-D {kernel:?}: {}", e.max_abs);
        }
    }
}

#[test]
fn optimised_patterns_beat_regular_ones() {
    for dim in [2u32, 3] {
        let kernel = SphKernelKind::WendlandC4;
        let mut lower_max = 0;
        for n in MIN_CHILDREN..=MAX_CHILDREN {
            let regular = split_pattern(PatternKind::Regular, dim, kernel, 2.0, n).unwrap();
            let optimised = split_pattern(PatternKind::Optimised, dim, kernel, 2.0, n).unwrap();
            let r = density_errors(dim, kernel, 2.0, &regular).unwrap();
            let o = density_errors(dim, kernel, 2.0, &optimised).unwrap();
            assert!(
                o.mean_abs < r.mean_abs,
                "{dim}-D n = {n}: optimised mean {} against regular {}",
                o.mean_abs,
                r.mean_abs
            );
            if o.max_abs < r.max_abs {
                lower_max += 1;
            }
        }
        assert!(lower_max >= 12, "{dim}-D: lower max error for only {lower_max} of 15");
    }
}

#[test]
fn stored_errors_are_the_measured_ones() {
    let data = adasph_solvers::split_patterns::PatternData::parse(STORED_DATA).unwrap();
    assert_eq!(data.sets.len(), 4);
    for set in &data.sets {
        let kernel = adasph_solvers::split_patterns::kernel_from_name(&set.kernel).unwrap();
        for stored in &set.patterns {
            let p = stored.to_pattern(set.dim).unwrap();
            let e = density_errors(set.dim, kernel, set.support_factor, &p).unwrap();
            assert!((e.mean_abs - stored.mean_abs_error).abs() < 1e-12);
            assert!((e.max_abs - stored.max_abs_error).abs() < 1e-12);
        }
    }
}

#[test]
fn bad_requests_are_errors() {
    let k = SphKernelKind::WendlandC4;
    assert_eq!(
        split_pattern(PatternKind::Regular, 4, k, 2.0, 4),
        Err(PatternError::Dimension(4))
    );
    assert_eq!(
        split_pattern(PatternKind::Regular, 2, k, 2.0, 1),
        Err(PatternError::ChildCount(1))
    );
    assert_eq!(
        split_pattern(PatternKind::Optimised, 3, k, 2.0, 17),
        Err(PatternError::ChildCount(17))
    );
    assert!(matches!(
        pattern_table(PatternKind::Regular, 2, k, f64::NAN),
        Err(PatternError::SupportFactor(_))
    ));
    assert!(matches!(
        split_pattern(PatternKind::Regular, 2, k, 0.5, 2),
        Err(PatternError::SupportFactor(_))
    ));
    // No optimised data for another support factor: the message names what is stored.
    let e = pattern_table(PatternKind::Optimised, 3, k, 3.0).unwrap_err();
    assert!(matches!(e, PatternError::NoOptimisedData { .. }));
    let message = e.to_string();
    assert!(
        message.contains("support factor 3") && message.contains("3-D wendland_c4 support 2"),
        "{message}"
    );
    // Regular patterns exist for any support factor.
    assert!(pattern_table(PatternKind::Regular, 3, k, 3.0).is_ok());
}

#[test]
fn malformed_data_is_an_error() {
    let load = |json: &str| optimised_pattern(json, 2, SphKernelKind::WendlandC4, 2.0, 2);
    let one = |offsets: &str, fractions: &str| {
        format!(
            r#"{{"generator": "test", "sets": [{{"dim": 2, "kernel": "wendland_c4", "support_factor": 2.0,
                "patterns": [{{"n": 2, "offsets": {offsets}, "mass_fractions": {fractions},
                "mean_abs_error": 0.0, "max_abs_error": 0.0}}]}}]}}"#
        )
    };
    assert!(load(&one("[[0.1, 0.0], [-0.1, 0.0]]", "[0.5, 0.5]")).is_ok());
    for (json, needle) in [
        ("not json".to_string(), "expected"),
        (r#"{"generator": "x", "sets": [], "extra": 1}"#.into(), "unknown field"),
        (one("[[0.1, 0.0]]", "[0.5, 0.5]"), "1 offsets and 2 mass fractions"),
        (
            one("[[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]", "[0.5, 0.5]"),
            "not 2 finite numbers",
        ),
        (one("[[0.1, 0.0], [-0.1, 0.0]]", "[0.6, 0.5]"), "sum to 1.1"),
        (one("[[0.1, 0.0], [-0.1, 0.0]]", "[1.5, -0.5]"), "not positive"),
    ] {
        let e = load(&json).unwrap_err();
        assert!(matches!(e, PatternError::Data(_)), "{e}");
        assert!(e.to_string().contains(needle), "`{e}` should contain `{needle}`");
    }
    // A set without n = 3.
    let e = optimised_pattern(
        &one("[[0.1, 0.0], [-0.1, 0.0]]", "[0.5, 0.5]"),
        2,
        SphKernelKind::WendlandC4,
        2.0,
        3,
    )
    .unwrap_err();
    assert!(matches!(e, PatternError::MissingPattern { n: 3, .. }), "{e}");
    // The measure refuses a malformed pattern.
    let bad = SplitPattern {
        n: 2,
        offsets: vec![[0.1, 0.0, 0.0], [f64::NAN, 0.0, 0.0]],
        mass_fractions: vec![0.5, 0.5],
    };
    assert!(matches!(
        density_errors(2, SphKernelKind::WendlandC4, 2.0, &bad),
        Err(PatternError::InvalidPattern(_))
    ));
}
