//! `adasph bench --quick` through the library: every configuration of the quick matrix is a
//! row of bench.csv (its numeric columns numbers, "not applicable" cells empty) and of the
//! table in bench.md, pareto.png is a PNG, and every panel's Pareto front is non-empty and
//! monotone. No timing is asserted. Plus the front of a hand-made set of points.

use adasph::bench::{self, BenchOptions, BenchScene, CSV_HEADER, pareto_front};

/// The cells of a CSV line; a quoted cell may hold commas.
fn cells(line: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut quoted = false;
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(String::new()),
            c => out.last_mut().unwrap().push(c),
        }
    }
    out
}

#[test]
fn pareto_front_of_a_hand_made_set() {
    // (wall time, error): the front is 4 (1, 9), 0 (2, 5), 3 (4, 2), 6 (8, 1).
    let points = [
        (2.0, 5.0),
        (3.0, 6.0), // beaten by 0
        (4.0, 3.0), // beaten by 3 (same time, larger error)
        (4.0, 2.0),
        (1.0, 9.0),
        (9.0, 1.0), // beaten by 6 (same error, longer)
        (8.0, 1.0),
        (f64::NAN, 0.1), // not a point
        (2.0, 5.0),      // equal to 0: 0 is kept
        (0.5, f64::INFINITY),
    ];
    assert_eq!(pareto_front(&points), vec![4, 0, 3, 6]);
    assert!(pareto_front(&[]).is_empty());
    assert_eq!(pareto_front(&[(1.0, 1.0)]), vec![0]);
    // On a convex set every point is on the front.
    let convex: Vec<(f64, f64)> = (1..=5).map(|k| (k as f64, 1.0 / k as f64)).collect();
    assert_eq!(pareto_front(&convex), vec![0, 1, 2, 3, 4]);
}

#[test]
fn quick_bench_reports_every_configuration() {
    let out = std::env::temp_dir().join(format!("adasph-bench-quick-{}", std::process::id()));
    let options = BenchOptions {
        quick: true,
        out: out.clone(),
    };
    let mut log = Vec::new();
    let report = bench::run(&options, &mut log).unwrap();
    let log = String::from_utf8(log).unwrap();
    eprintln!("{log}");
    let refs = adasph::validate::Refs::locate(None).is_ok();

    // The machine at the top.
    let top: Vec<&str> = log.lines().take(4).collect();
    assert!(
        top[1].starts_with("machine: ") && top[1].contains("logical CPUs"),
        "{top:?}"
    );
    assert!(top[2].starts_with("rayon threads: "), "{top:?}");
    assert!(top[3].starts_with("gpu"), "{top:?}");

    let expected = bench::matrix(true, report.machine.gpu.is_some());
    assert!(!expected.is_empty());
    assert_eq!(report.rows.len(), expected.len());
    for (row, config) in report.rows.iter().zip(&expected) {
        assert_eq!(&row.config, config);
    }

    // bench.csv: one row per configuration, numbers where numbers belong.
    let csv = std::fs::read_to_string(out.join("bench.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(CSV_HEADER));
    let header: Vec<&str> = CSV_HEADER.split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<String>> = lines.map(cells).collect();
    assert_eq!(rows.len(), expected.len());
    let text_columns = ["scene", "solver", "resolution", "backend", "emulated", "error"];
    for config in &expected {
        let tolerance = config.tolerance.map_or(String::new(), |t| t.to_string());
        let found: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| {
                r[col("scene")] == config.scene.name()
                    && r[col("solver")] == config.solver
                    && r[col("tolerance_percent")] == tolerance
                    && r[col("resolution")] == config.resolution.label()
                    && r[col("backend")] == config.backend.name()
            })
            .collect();
        assert_eq!(found.len(), 1, "{config:?}");
        let r = found[0];
        assert_eq!(r.len(), header.len(), "{r:?}");
        let number = |name: &str| -> f64 {
            let cell = &r[col(name)];
            cell.parse()
                .unwrap_or_else(|_| panic!("{name} = `{cell}` is not a number: {r:?}"))
        };
        for (k, name) in header.iter().enumerate() {
            let applicable = match *name {
                "tolerance_percent" => config.tolerance.is_some(),
                "front_error" => config.scene == BenchScene::DamBreak2d && refs && r[col("error")].is_empty(),
                n => !text_columns.contains(&n),
            };
            if applicable {
                number(name);
            } else if !text_columns.contains(name) {
                assert!(r[k].is_empty(), "{name} should be empty: {r:?}");
            }
        }
        assert!(r[col("emulated")] == "true" || r[col("emulated")] == "false");
        // The tiny quick scenes run; a failure would be a row with its error, but none is
        // expected here.
        assert_eq!(r[col("error")], "", "{r:?}");
        assert_eq!(number("runs"), bench::REPEATS as f64);
        assert!(number("steps") > 0.0 && number("particles") > 0.0);
        assert!(number("wall_min_s") <= number("wall_median_s"));
        assert!(number("wall_median_s") <= number("wall_max_s"));
        assert!(number("particle_steps_per_s") > 0.0);
        assert!(number("density_error_mean_percent") >= 0.0);
        if config.solver == "wcsph" {
            assert_eq!(number("pressure_iterations_mean"), 0.0);
        } else {
            assert!(number("pressure_iterations_mean") >= 1.0);
        }
        if config.solver == "dfsph" {
            assert!(number("divergence_iterations_mean") > 0.0);
        }
    }

    // bench.md: the same rows in its table.
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    let table: Vec<Vec<&str>> = md
        .lines()
        .filter(|l| l.starts_with("| dam_break"))
        .map(|l| l.split('|').map(str::trim).collect())
        .collect();
    assert_eq!(table.len(), expected.len());
    for (row, config) in table.iter().zip(&expected) {
        assert_eq!(row[1], config.scene.name());
        assert_eq!(row[2], config.resolution.label());
        assert_eq!(row[4], config.solver);
        match config.tolerance {
            Some(t) => assert_eq!(row[5], format!("{t} %")),
            None => assert_eq!(row[5], "none (WCSPH)"),
        }
        assert!(row[6].starts_with(config.backend.name()), "{row:?}");
    }
    assert!(md.contains("machine: "));

    // pareto.png: a PNG with a nonzero size.
    let png = std::fs::read(out.join("pareto.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&png[12..16], b"IHDR");
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert!(
        width > 0 && height > 0 && png.len() > 10_000,
        "{width} x {height}, {} bytes",
        png.len()
    );

    // The fronts: one per panel, non-empty, rising in time and falling in error.
    let panels = report.panels();
    assert_eq!(panels.len(), if refs { 3 } else { 2 });
    for p in &panels {
        assert!(!p.front.is_empty(), "{}", p.title);
        for w in p.front.windows(2) {
            let (a, b) = (&p.points[w[0]], &p.points[w[1]]);
            assert!(a.wall_median_s < b.wall_median_s, "{}", p.title);
            assert!(a.error > b.error, "{}", p.title);
        }
        // No point on a real device beats a point of the front in both (an emulated GPU's
        // points are drawn but not on the front).
        for &k in &p.front {
            let f = &p.points[k];
            assert!(!f.emulated, "{}", p.title);
            assert!(
                !p.points
                    .iter()
                    .any(|q| !q.emulated && q.wall_median_s < f.wall_median_s && q.error < f.error),
                "{}",
                p.title
            );
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}
