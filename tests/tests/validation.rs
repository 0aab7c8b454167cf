//! `adasph validate`: the reference loader on the real refs folder (../shared/refs), a
//! missing refs folder, and `--quick` run through the library: every case and measure
//! reported once, the values against the references, the series and plots written.

use adasph::validate::{self, CASES, Options, RefTable, Refs};
use adasph_runtime::BackendSelector;

/// The refs folder beside the repository; a checkout without it (a lone clone) skips the
/// tests that read it, as a machine without a GPU skips the GPU tests, unless
/// ADASPH_REQUIRE_REFS=1 makes its absence a failure.
fn refs() -> Option<Refs> {
    match Refs::locate(None) {
        Ok(r) => Some(r),
        Err(e) if std::env::var_os("ADASPH_REQUIRE_REFS").is_none_or(|v| v != "1") => {
            eprintln!("adasph: validation test skipped: {e}");
            None
        }
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn reference_tables_load_with_their_values() {
    let Some(refs) = refs() else {
        return;
    };
    let mm = refs.case("dam_break_2d_martin_moyce_1952").unwrap();
    assert!(mm.title().contains("Martin & Moyce"), "{}", mm.title());
    let front = mm
        .table("surge_front_n2_a2.25in_table.csv")
        .unwrap()
        .points("T", "Z")
        .unwrap();
    assert_eq!(front.len(), 15);
    assert_eq!(front[0], (0.41, 1.11));
    assert_eq!(front[14], (3.33, 4.11));
    let height = mm.table("residual_column_height_n2_a2.25in_table.csv").unwrap();
    assert_eq!(height.column("H").unwrap().len(), 17);
    let b = refs.case("dam_break_2d_buchner_2002_pressure").unwrap();
    let pysph = b.table("pressure_probe_digitized_pysph.csv").unwrap();
    assert_eq!(pysph.rows.len(), 86);
    assert!(pysph.comments.iter().any(|c| c.contains("5.366H")));
    assert_eq!(b.table("pressure_probe_digitized_jaxsph.csv").unwrap().rows.len(), 95);
    let h = refs
        .case("hydrostatic_column")
        .unwrap()
        .table("parameters.csv")
        .unwrap();
    assert_eq!(h.lookup("name", "bottom_pressure_exact", "value").unwrap(), 900.0);
    assert!(RefTable::load(&mm.dir.join("no_such.csv")).is_err());
}

#[test]
fn a_missing_refs_folder_is_one_line() {
    let e = Refs::locate(Some(std::path::Path::new("/nonexistent/refs"))).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("reference data not found") && text.contains("--refs"),
        "{text}"
    );
    assert!(!text.contains('\n'), "{text}");
    let Err(e) = validate::case("no_such_case") else {
        panic!("an unknown case name was accepted");
    };
    assert!(e.to_string().contains("hydrostatic_2d"), "{e}");
}

/// One parsed report line: case, resolution, measure, error, target, verdict.
struct Line {
    case: String,
    resolution: String,
    measure: String,
    error: f64,
    target: f64,
    pass: bool,
}

/// Reads `1.234 %` or `0.1234` at the start of `s` as a number (percent as a fraction).
fn value(s: &str) -> f64 {
    let mut words = s.split_whitespace();
    let v: f64 = words.next().unwrap().parse().unwrap_or(f64::NAN);
    if words.next() == Some("%") { v / 100.0 } else { v }
}

fn parse(line: &str) -> Option<Line> {
    let (head, rest) = line.split_once(" error ")?;
    let mut words = head.split_whitespace();
    let case = words.next()?.to_string();
    let resolution = words.next()?.to_string();
    let measure = words.collect::<Vec<_>>().join(" ");
    let (error, rest) = rest.split_once("target <=")?;
    let pass = rest.contains(" PASS ");
    assert!(pass || rest.contains(" FAIL "), "{line}");
    Some(Line {
        case,
        resolution,
        measure,
        error: value(error),
        target: value(rest),
        pass,
    })
}

#[test]
fn quick_validation_reports_every_case_against_the_references() {
    let Some(refs) = refs() else {
        return;
    };
    let out = std::env::temp_dir().join(format!("adasph-validate-quick-{}", std::process::id()));
    let options = Options {
        quick: true,
        out: out.clone(),
        refs: Some(refs.root),
        backend: BackendSelector::CpuF64,
        set: Vec::new(),
        resolutions: Vec::new(),
        cases: Vec::new(),
    };
    let mut text = Vec::new();
    let summary = validate::run(&options, &mut text).unwrap();
    let text = String::from_utf8(text).unwrap();
    eprintln!("{text}");
    let lines: Vec<Line> = text.lines().filter_map(parse).collect();
    // Completeness: every case once, at its coarsest resolution, with every measure.
    for case in CASES {
        let resolution = format!("{}/dx={}", case.length_name, case.resolutions[0]);
        let mine: Vec<&Line> = lines.iter().filter(|l| l.case == case.name).collect();
        assert!(!mine.is_empty(), "no line for {}", case.name);
        assert!(mine.iter().all(|l| l.resolution == resolution), "{}", case.name);
        let s = summary.cases.iter().find(|c| c.name == case.name).unwrap();
        assert_eq!(s.rows.len(), mine.len());
        for (l, r) in mine.iter().zip(&s.rows) {
            assert_eq!(l.measure, r.measure.name);
            assert!(l.error.is_finite(), "{} {}: {}", l.case, l.measure, l.error);
            assert_eq!(l.pass, r.measure.passes());
            assert!((l.target - r.measure.target).abs() <= 1e-9 * r.measure.target);
        }
        for file in [format!("{}.csv", case.name), format!("{}.png", case.name)] {
            let len = std::fs::metadata(out.join(&file)).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{file}: {len} bytes");
        }
    }
    assert!(text.lines().last().unwrap().starts_with("adasph validate: "));
    let get = |case: &str, measure: &str| {
        lines
            .iter()
            .find(|l| l.case == case && l.measure == measure)
            .unwrap_or_else(|| panic!("{case} {measure}"))
    };
    // The values at the coarsest resolutions (docs/validation.md has the full table).
    let h2 = get("hydrostatic_2d", "pressure L2");
    assert!(h2.pass, "hydrostatic 2-D at H/dx=10: {}", h2.error);
    assert!(get("hydrostatic_3d", "pressure L2").error < 0.03);
    assert!(get("dam_break_martin_moyce", "front Z mean abs").error < 0.3);
    assert!(get("dam_break_martin_moyce", "height H mean abs").error < 0.06);
    // The Buchner peak at H/dx = 20 is not resolved (docs/validation.md: no distinct first
    // peak at any resolution); only that it is measured and reported.
    for measure in ["first peak time", "first peak p*"] {
        let l = get("dam_break_buchner_pressure", measure);
        assert!(l.error.is_finite() && l.error >= 0.0, "Buchner {measure}: {}", l.error);
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn the_front_window_scores_the_same_front_at_the_asked_resolution() {
    let Some(refs) = refs() else {
        return;
    };
    let out = std::env::temp_dir().join(format!("adasph-validate-front-{}", std::process::id()));
    let options = Options {
        quick: false,
        out: out.clone(),
        refs: Some(refs.root.clone()),
        backend: BackendSelector::CpuF64,
        set: vec!["viscosity.coefficient=0.02".into()],
        resolutions: vec![10],
        cases: vec!["dam_break_martin_moyce".into(), "dam_break_martin_moyce_front".into()],
    };
    let mut text = Vec::new();
    let summary = validate::run(&options, &mut text).unwrap();
    let text = String::from_utf8(text).unwrap();
    eprintln!("{text}");
    let lines: Vec<Line> = text.lines().filter_map(parse).collect();
    let of = |case: &str| -> Vec<&Line> { lines.iter().filter(|l| l.case == case).collect() };
    let (full, front) = (of("dam_break_martin_moyce"), of("dam_break_martin_moyce_front"));
    assert_eq!(full.len(), 2, "the full case scores the front and the height");
    assert_eq!(front.len(), 1, "the front window scores the front alone");
    assert!(lines.iter().all(|l| l.resolution == "a/dx=10"));
    assert_eq!(front[0].measure, full[0].measure);
    // The same deterministic run up to the last front time: the same front error, but for
    // the last reference time, which the window's final sample (the first step past it)
    // brackets instead of the 2 ms grid (0.12389 against 0.12390 here).
    let error = |case: &str| {
        summary.cases.iter().find(|c| c.name == case).unwrap().rows[0]
            .measure
            .error
    };
    let (window, whole) = (error("dam_break_martin_moyce_front"), error("dam_break_martin_moyce"));
    assert!((window - whole).abs() <= 1e-3 * whole, "{window} against {whole}");
    // `--set` reaches the scene: an unknown key is refused, naming it.
    let bad = Options {
        set: vec!["viscosity.no_such_key=1".into()],
        cases: vec!["dam_break_martin_moyce_front".into()],
        ..options
    };
    let e = validate::run(&bad, &mut Vec::new()).unwrap_err().to_string();
    assert!(e.contains("no_such_key"), "{e}");
    let _ = std::fs::remove_dir_all(&out);
}
