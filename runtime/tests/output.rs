//! Output files: stats CSV, VTK frames read back by an independent XML parser (roxmltree),
//! PNG pictures decoded by the png crate, bit-exact checkpoints and their errors.

use adasph_runtime::HostData;
use adasph_runtime::output::{
    CHECKPOINT_MAGIC, CHECKPOINT_VERSION, Checkpoint, OutputError, Picture, STEP_COLUMNS, StatsWriter, VtkArray,
    VtkSeries, clear_frames_from, clear_previous_run, read_pvd, read_stats, render_picture, render_png, viridis,
    write_pvd, write_vtu,
};
use std::fs;
use std::path::{Path, PathBuf};

/// A fresh, empty folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("output-tests").join(name);
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// The names in a folder, sorted (to see that no temporary file was left behind).
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

fn assert_names_file(err: &OutputError, path: &Path) {
    assert_eq!(err.path(), path);
    let message = err.to_string();
    assert!(message.contains(&path.display().to_string()), "{message}");
}

// ---------------------------------------------------------------------------------------
// stats.csv

#[test]
fn stats_rows_round_trip_and_print_integers_without_fraction() {
    let dir = scratch("stats_round_trip");
    let path = dir.join("stats.csv");
    let mut w = StatsWriter::create(&path, STEP_COLUMNS).unwrap();
    assert_eq!(w.columns().len(), 23);
    // The adaptivity columns (splits .. hash_collisions) follow the first 12, then the
    // constrained neighbour list's (neighbor_overflow, support_reductions, support_iterations).
    let adaptivity = [5.0, 3.0, 2.0, 40.0, 0.001, 0.016, 4.0, 7.0, 6.0, 1.0, 2.0];
    let rows = [
        [
            0.0,
            0.0,
            0.005,
            19683.0,
            19683.0 * 0.0455,
            3.0,
            1.0,
            0.049,
            0.1,
            0.9,
            1.5e-3,
            0.0,
        ],
        [
            1.0,
            0.1,
            1e-7,
            3.0,
            0.1 + 0.2,
            100.0,
            2.0,
            -0.0,
            1.5e300,
            f64::MIN_POSITIVE,
            12345678901.0,
            2.0,
        ],
        [
            2.0,
            1.0 / 3.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            5e-324,
            1e16,
            7.0,
            8.0,
            9.0,
            10.0,
            11.0,
        ],
    ];
    for row in &rows {
        let full: Vec<f64> = row.iter().chain(&adaptivity).copied().collect();
        w.write_row(&full).unwrap();
        // Flushed per row: the file holds the row before the writer is dropped.
        let (_, read) = read_stats(&path).unwrap();
        assert_eq!(read.last().unwrap().len(), 23);
    }
    let text = fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], STEP_COLUMNS.join(","));
    assert!(lines[1].starts_with("0,0,0.005,19683,"), "{}", lines[1]);
    assert!(lines[1].contains(",3,1,0.049,0.1,0.9,0.0015,0,"), "{}", lines[1]);
    assert!(lines[1].ends_with(",5,3,2,40,0.001,0.016,4,7,6,1,2"), "{}", lines[1]);
    assert!(lines[2].contains(",12345678901,2"), "{}", lines[2]);
    assert!(lines[2].contains(",-0,"), "{}", lines[2]);
    let (columns, read) = read_stats(&path).unwrap();
    assert_eq!(columns, STEP_COLUMNS);
    assert_eq!(read.len(), 3);
    for (a, b) in read.iter().zip(&rows) {
        for (x, y) in a.iter().zip(b) {
            assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()), "{x} != {y}");
        }
    }
}

#[test]
fn stats_bad_row_is_refused_and_leaves_the_file_intact() {
    let dir = scratch("stats_bad_row");
    let path = dir.join("stats.csv");
    let mut w = StatsWriter::create(&path, &["step", "time"]).unwrap();
    w.write_row(&[1.0, 0.5]).unwrap();
    let before = fs::read(&path).unwrap();
    for bad in [&[][..], &[1.0][..], &[1.0, 2.0, 3.0][..]] {
        let err = w.write_row(bad).unwrap_err();
        assert!(matches!(err, OutputError::Invalid { .. }), "{err}");
        assert_names_file(&err, &path);
        assert!(err.to_string().contains("2 columns"), "{err}");
    }
    assert_eq!(fs::read(&path).unwrap(), before);
    w.write_row(&[2.0, 1.0]).unwrap();
    assert_eq!(read_stats(&path).unwrap().1, vec![vec![1.0, 0.5], vec![2.0, 1.0]]);
}

#[test]
fn stats_bad_columns_are_refused_without_creating_a_file() {
    let dir = scratch("stats_bad_columns");
    let path = dir.join("stats.csv");
    for columns in [
        &[][..],
        &["a", "a"][..],
        &["a,b"][..],
        &[""][..],
        &[" a"][..],
        &["a\"b"][..],
    ] {
        let err = StatsWriter::create(&path, columns).unwrap_err();
        assert!(matches!(err, OutputError::Invalid { .. }), "{columns:?}: {err}");
        assert_names_file(&err, &path);
    }
    assert!(listing(&dir).is_empty(), "{:?}", listing(&dir));
    let missing = dir.join("no").join("stats.csv");
    let err = StatsWriter::create(&missing, &["a"]).unwrap_err();
    assert!(matches!(err, OutputError::Io { .. }), "{err}");
    assert_names_file(&err, &missing);
}

#[test]
fn stats_append_continues_after_the_last_row() {
    let dir = scratch("stats_append");
    let path = dir.join("stats.csv");
    {
        let mut w = StatsWriter::create(&path, STEP_COLUMNS).unwrap();
        w.write_row(&[1.0; 23]).unwrap();
        w.write_row(&[2.0; 23]).unwrap();
    }
    let mut w = StatsWriter::append(&path).unwrap();
    assert_eq!(w.columns(), STEP_COLUMNS);
    w.write_row(&[3.0; 23]).unwrap();
    let (_, rows) = read_stats(&path).unwrap();
    assert_eq!(rows.iter().map(|r| r[0]).collect::<Vec<_>>(), [1.0, 2.0, 3.0]);
    drop(w);
    StatsWriter::append_checked(&path, STEP_COLUMNS).unwrap();
    let err = StatsWriter::append_checked(&path, &["step", "time"]).unwrap_err();
    assert!(matches!(err, OutputError::ColumnMismatch { .. }), "{err}");
    assert_names_file(&err, &path);
    let err = StatsWriter::append(dir.join("missing.csv")).unwrap_err();
    assert!(matches!(err, OutputError::Io { .. }), "{err}");

    // A header without its line end gets one before the first row.
    let bare = dir.join("bare.csv");
    fs::write(&bare, "a,b").unwrap();
    StatsWriter::append(&bare).unwrap().write_row(&[1.0, 2.0]).unwrap();
    assert_eq!(fs::read_to_string(&bare).unwrap(), "a,b\n1,2\n");
}

#[test]
fn stats_resume_drops_rows_after_the_checkpoint_and_a_cut_off_row() {
    let dir = scratch("stats_resume");
    let path = dir.join("stats.csv");
    {
        let mut w = StatsWriter::create(&path, &["step", "time"]).unwrap();
        for s in 1..=5 {
            w.write_row(&[s as f64, 0.1 * s as f64]).unwrap();
        }
    }
    // A run that stopped while writing row 6.
    let mut text = fs::read_to_string(&path).unwrap();
    text.push_str("6,0.");
    fs::write(&path, &text).unwrap();
    let err = StatsWriter::append(&path).unwrap_err();
    assert!(matches!(err, OutputError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("line 7"), "{err}");
    assert_eq!(
        fs::read_to_string(&path).unwrap(),
        text,
        "a refused append changes nothing"
    );
    assert_eq!(
        read_stats(&path).unwrap().1.len(),
        5,
        "read_stats skips the cut-off row"
    );

    // A resume into a new folder starts the file.
    let fresh = scratch("stats_resume_new").join("stats.csv");
    StatsWriter::resume(&fresh, &["step", "time"], 3.0)
        .unwrap()
        .write_row(&[4.0, 0.4])
        .unwrap();
    assert_eq!(
        read_stats(&fresh).unwrap(),
        (vec!["step".to_string(), "time".to_string()], vec![vec![4.0, 0.4]])
    );

    let err = StatsWriter::resume(&path, &["step", "t"], 3.0).unwrap_err();
    assert!(matches!(err, OutputError::ColumnMismatch { .. }), "{err}");
    let mut w = StatsWriter::resume(&path, &["step", "time"], 3.0).unwrap();
    w.write_row(&[4.0, 0.4]).unwrap();
    let (_, rows) = read_stats(&path).unwrap();
    assert_eq!(
        rows,
        vec![
            vec![1.0, 0.1],
            vec![2.0, 0.2],
            vec![3.0, 0.30000000000000004],
            vec![4.0, 0.4]
        ]
    );
    assert_eq!(listing(&dir), ["stats.csv"]);
}

#[test]
fn stats_malformed_files_are_errors_naming_file_and_line() {
    let dir = scratch("stats_malformed");
    let cases = [
        ("empty.csv", "", "line 1"),
        ("dup.csv", "a,a\n1,2\n", "line 1"),
        ("short.csv", "a,b\n1,2\n3\n", "line 3"),
        ("text.csv", "a,b\n1,2\n3,x\n", "line 3"),
    ];
    for (name, text, at) in cases {
        let path = dir.join(name);
        fs::write(&path, text).unwrap();
        let err = read_stats(&path).unwrap_err();
        assert!(matches!(err, OutputError::Corrupt { .. }), "{name}: {err}");
        assert_names_file(&err, &path);
        assert!(err.to_string().contains(at), "{name}: {err}");
        assert!(StatsWriter::append(&path).is_err());
    }
}

// ---------------------------------------------------------------------------------------
// VTK, read back with roxmltree and a base64 decoder written here.

fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => u32::from(c - b'A'),
            b'a'..=b'z' => u32::from(c - b'a') + 26,
            b'0'..=b'9' => u32::from(c - b'0') + 52,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c}"),
        }
    };
    let clean: Vec<u8> = text.bytes().filter(|c| !c.is_ascii_whitespace()).collect();
    assert_eq!(clean.len() % 4, 0, "base64 length");
    let mut out = Vec::new();
    for quad in clean.chunks(4) {
        let pad = quad.iter().filter(|&&c| c == b'=').count();
        let mut v = 0u32;
        for &c in quad {
            v = (v << 6) | if c == b'=' { 0 } else { value(c) };
        }
        let bytes = [(v >> 16) as u8, (v >> 8) as u8, v as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    out
}

/// A DataArray's payload: format="binary" with a UInt32 byte count, checked here.
fn payload(array: roxmltree::Node) -> Vec<u8> {
    assert_eq!(array.attribute("format"), Some("binary"));
    let raw = base64_decode(array.text().unwrap_or(""));
    let count = u32::from_le_bytes(raw[..4].try_into().unwrap()) as usize;
    assert_eq!(count, raw.len() - 4, "the header's byte count");
    raw[4..].to_vec()
}

fn floats(array: roxmltree::Node) -> Vec<f32> {
    assert_eq!(array.attribute("type"), Some("Float32"));
    payload(array)
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn int64s(array: roxmltree::Node) -> Vec<i64> {
    assert_eq!(array.attribute("type"), Some("Int64"));
    payload(array)
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> roxmltree::Node<'a, 'i> {
    node.children()
        .find(|c| c.has_tag_name(tag))
        .unwrap_or_else(|| panic!("no <{tag}> in <{}>", node.tag_name().name()))
}

fn named<'a, 'i>(node: roxmltree::Node<'a, 'i>, name: &str) -> roxmltree::Node<'a, 'i> {
    node.children()
        .find(|c| c.has_tag_name("DataArray") && c.attribute("Name") == Some(name))
        .unwrap_or_else(|| panic!("no DataArray {name}"))
}

fn same_f32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// Writes a frame and checks everything in it against the input.
fn check_vtu(dim: usize, n: usize, tag: &str) {
    let dir = scratch(tag);
    let path = dir.join("frame.vtu");
    let positions: Vec<f64> = (0..n * dim).map(|i| 0.1 * i as f64 - 0.35 + 1e-9 * i as f64).collect();
    let mut velocity: Vec<f64> = (0..n * dim).map(|i| (i as f64 * 0.7).sin()).collect();
    let mut density: Vec<f64> = (0..n).map(|i| 1000.0 + 0.123_456_789 * i as f64).collect();
    if n > 2 {
        density[1] = f64::NAN;
        density[2] = f64::INFINITY;
        velocity[0] = -0.0;
    }
    let mass: Vec<f64> = vec![0.045_558; n];
    let fields = [
        ("density", VtkArray::Scalars(&density)),
        ("velocity", VtkArray::Vectors(&velocity)),
        ("mass", VtkArray::Scalars(&mass)),
        ("a<&\"b'>", VtkArray::Scalars(&mass)),
    ];
    write_vtu(&path, dim as u32, &positions, &fields).unwrap();
    assert_eq!(listing(&dir), ["frame.vtu"]);

    let text = fs::read_to_string(&path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "VTKFile");
    assert_eq!(root.attribute("type"), Some("UnstructuredGrid"));
    assert_eq!(root.attribute("byte_order"), Some("LittleEndian"));
    assert_eq!(root.attribute("header_type"), Some("UInt32"));
    let piece = child(child(root, "UnstructuredGrid"), "Piece");
    assert_eq!(piece.attribute("NumberOfPoints"), Some(n.to_string().as_str()));
    assert_eq!(piece.attribute("NumberOfCells"), Some(n.to_string().as_str()));

    let points = named(child(piece, "Points"), "Points");
    assert_eq!(points.attribute("NumberOfComponents"), Some("3"));
    let xyz = floats(points);
    assert_eq!(xyz.len(), 3 * n);
    for i in 0..n {
        for k in 0..3 {
            let want = if k < dim { positions[i * dim + k] as f32 } else { 0.0 };
            assert!(
                same_f32(xyz[3 * i + k], want),
                "point {i}.{k}: {} != {want}",
                xyz[3 * i + k]
            );
        }
    }

    let point_data = child(piece, "PointData");
    assert_eq!(point_data.attribute("Scalars"), Some("density"));
    assert_eq!(point_data.attribute("Vectors"), Some("velocity"));
    let d = floats(named(point_data, "density"));
    assert_eq!(d.len(), n);
    for i in 0..n {
        assert!(
            same_f32(d[i], density[i] as f32),
            "density {i}: {} != {}",
            d[i],
            density[i]
        );
    }
    let v_node = named(point_data, "velocity");
    assert_eq!(v_node.attribute("NumberOfComponents"), Some("3"));
    let v = floats(v_node);
    assert_eq!(v.len(), 3 * n);
    for i in 0..n {
        for k in 0..3 {
            let want = if k < dim { velocity[i * dim + k] as f32 } else { 0.0 };
            assert!(same_f32(v[3 * i + k], want), "velocity {i}.{k}");
        }
    }
    assert_eq!(floats(named(point_data, "mass")), vec![0.045_558_f32; n]);
    assert_eq!(floats(named(point_data, "a<&\"b'>")).len(), n, "escaped name");

    let cells = child(piece, "Cells");
    assert_eq!(int64s(named(cells, "connectivity")), (0..n as i64).collect::<Vec<_>>());
    assert_eq!(int64s(named(cells, "offsets")), (1..=n as i64).collect::<Vec<_>>());
    let types = named(cells, "types");
    assert_eq!(types.attribute("type"), Some("UInt8"));
    assert_eq!(payload(types), vec![1u8; n], "VTK_VERTEX");
}

#[test]
fn vtu_2d_reads_back_with_every_value() {
    check_vtu(2, 37, "vtu_2d");
}

#[test]
fn vtu_3d_reads_back_with_every_value() {
    check_vtu(3, 1000, "vtu_3d");
}

#[test]
fn vtu_with_no_points_reads_back() {
    check_vtu(3, 0, "vtu_empty");
}

#[test]
fn vtu_bad_input_is_refused_and_leaves_the_old_frame() {
    let dir = scratch("vtu_bad");
    let path = dir.join("frame.vtu");
    let p = [0.0, 1.0, 2.0, 3.0];
    write_vtu(&path, 2, &p, &[("rho", VtkArray::Scalars(&[1.0, 2.0]))]).unwrap();
    let before = fs::read(&path).unwrap();
    let short = [1.0];
    type Case<'a> = (u32, &'a [f64], Vec<(&'a str, VtkArray<'a>)>, &'a str);
    let cases: Vec<Case> = vec![
        (4, &p, vec![], "dimension 4"),
        (3, &p, vec![], "multiple of the dimension 3"),
        (
            2,
            &p,
            vec![("rho", VtkArray::Scalars(&short))],
            "`rho` has 1 values, 2 were needed",
        ),
        (
            2,
            &p,
            vec![("v", VtkArray::Vectors(&p[..3]))],
            "`v` has 3 values, 4 were needed",
        ),
        (
            2,
            &p,
            vec![("v", VtkArray::Vectors(&p)), ("v", VtkArray::Vectors(&p))],
            "twice",
        ),
        (2, &p, vec![("", VtkArray::Scalars(&p[..2]))], "empty"),
    ];
    for (dim, positions, fields, message) in cases {
        let err = write_vtu(&path, dim, positions, &fields).unwrap_err();
        assert!(matches!(err, OutputError::Invalid { .. }), "{err}");
        assert_names_file(&err, &path);
        assert!(err.to_string().contains(message), "{err} should say {message}");
    }
    assert_eq!(fs::read(&path).unwrap(), before);
    assert_eq!(listing(&dir), ["frame.vtu"]);
    let missing = dir.join("no").join("frame.vtu");
    let err = write_vtu(&missing, 2, &p, &[]).unwrap_err();
    assert!(matches!(err, OutputError::Io { .. }), "{err}");
    assert_names_file(&err, &missing);
}

#[test]
fn pvd_lists_the_frames_with_their_times() {
    let dir = scratch("pvd");
    let path = dir.join("run.pvd");
    let frames = vec![
        (0.0, "frame_00000.vtu".to_string()),
        (0.1, "frame_00001.vtu".to_string()),
        (1.0 / 3.0, "a&b <c>.vtu".to_string()),
    ];
    write_pvd(&path, &frames).unwrap();
    let text = fs::read_to_string(&path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let root = doc.root_element();
    assert_eq!(root.attribute("type"), Some("Collection"));
    let sets: Vec<(f64, String)> = child(root, "Collection")
        .children()
        .filter(|c| c.has_tag_name("DataSet"))
        .map(|c| {
            assert_eq!(c.attribute("part"), Some("0"));
            (
                c.attribute("timestep").unwrap().parse().unwrap(),
                c.attribute("file").unwrap().to_string(),
            )
        })
        .collect();
    assert_eq!(sets, frames);
    assert_eq!(read_pvd(&path).unwrap(), frames);

    let err = write_pvd(&path, &[(f64::NAN, "x.vtu".into())]).unwrap_err();
    assert!(matches!(err, OutputError::Invalid { .. }), "{err}");
    assert_names_file(&err, &path);
    assert_eq!(
        read_pvd(&path).unwrap(),
        frames,
        "a refused collection leaves the old one"
    );
    fs::write(dir.join("bad.pvd"), "<VTKFile/>").unwrap();
    assert!(matches!(
        read_pvd(dir.join("bad.pvd")),
        Err(OutputError::Corrupt { .. })
    ));
}

#[test]
fn vtk_series_writes_frames_and_resumes_after_a_checkpoint() {
    let dir = scratch("series");
    let p = [0.0, 0.0, 1.0, 1.0];
    let mut series = VtkSeries::new(&dir, "fluid");
    for t in [0.0, 0.1, 0.2] {
        let s = [t, t];
        series.write_frame(t, 2, &p, &[("t", VtkArray::Scalars(&s))]).unwrap();
    }
    assert_eq!(
        listing(&dir),
        ["fluid.pvd", "fluid_00000.vtu", "fluid_00001.vtu", "fluid_00002.vtu"]
    );
    assert_eq!(read_pvd(dir.join("fluid.pvd")).unwrap().len(), 3);
    let err = series.write_frame(0.3, 2, &p[..3], &[]).unwrap_err();
    assert_names_file(&err, &dir.join("fluid_00003.vtu"));
    assert_eq!(series.frames().len(), 3);

    let mut resumed = VtkSeries::resume(&dir, "fluid", 0.1).unwrap();
    assert_eq!(resumed.frames().len(), 2);
    assert_eq!(read_pvd(resumed.pvd_path()).unwrap().len(), 2);
    let next = resumed.write_frame(0.15, 2, &p, &[]).unwrap();
    assert_eq!(next, dir.join("fluid_00002.vtu"));
    let frames = read_pvd(dir.join("fluid.pvd")).unwrap();
    assert_eq!(frames.iter().map(|f| f.0).collect::<Vec<_>>(), [0.0, 0.1, 0.15]);
    assert_eq!(VtkSeries::resume(&dir, "other", 1.0).unwrap().frames().len(), 0);
}

// ---------------------------------------------------------------------------------------
// PNG pictures, decoded with the png crate.

struct Decoded {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Decoded {
    fn at(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y * self.width + x) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

fn decode(path: &Path) -> Decoded {
    let bytes = fs::read(path).unwrap();
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    buf.truncate(info.buffer_size());
    Decoded {
        width: info.width,
        height: info.height,
        rgb: buf,
    }
}

const WHITE: [u8; 3] = [255, 255, 255];
const VIRIDIS_0: [u8; 3] = [0x44, 0x01, 0x54];
const VIRIDIS_1: [u8; 3] = [0xfd, 0xe7, 0x25];

#[test]
fn viridis_runs_from_purple_to_yellow() {
    assert_eq!(viridis(0.0), VIRIDIS_0);
    assert_eq!(viridis(1.0), VIRIDIS_1);
    assert_eq!(viridis(-5.0), VIRIDIS_0);
    assert_eq!(viridis(7.0), VIRIDIS_1);
    assert_eq!(viridis(f64::NAN), VIRIDIS_0);
    let mid = viridis(0.5);
    assert!(mid[1] > mid[0] && mid[2] > mid[0], "teal in the middle: {mid:?}");
    // Lightness rises monotonically (a perceptual map).
    let luma = |c: [u8; 3]| 0.2126 * f64::from(c[0]) + 0.7152 * f64::from(c[1]) + 0.0722 * f64::from(c[2]);
    for i in 0..100 {
        assert!(luma(viridis((i + 1) as f64 / 100.0)) >= luma(viridis(i as f64 / 100.0)));
    }
}

#[test]
fn png_2d_particles_land_on_their_pixels_with_their_colours() {
    let dir = scratch("png_2d");
    let path = dir.join("last.png");
    // View 10 x 5 units, 100 px wide: 10 px per unit, 50 rows.
    let positions = [1.05, 4.05, 5.05, 2.55, 8.55, 0.55];
    let values = [0.0, 0.5, 1.0];
    let picture = Picture {
        dim: 2,
        positions: &positions,
        values: &values,
        view_min: [0.0, 0.0, 0.0],
        view_max: [10.0, 5.0, 0.0],
        width: 100,
        radius: Some(0.2),
        radii: None,
        range: None,
        colour_bar: true,
    };
    render_picture(&path, &picture).unwrap();
    assert_eq!(listing(&dir), ["last.png"]);
    let img = decode(&path);
    assert_eq!(img.width, 100);
    assert!(img.height > 50, "the colour bar lies below the 50 rows of the view");
    // (x, y) -> column floor(10 x), row floor(10 (5 - y)).
    let centres = [(10, 9), (50, 24), (85, 44)];
    let colours = [VIRIDIS_0, viridis(0.5), VIRIDIS_1];
    for (&(x, y), &c) in centres.iter().zip(&colours) {
        assert_eq!(img.at(x, y), c, "centre ({x}, {y})");
        // Radius 2 px: the neighbours within it are filled, those 3 px away are not.
        assert_eq!(img.at(x + 1, y), c);
        assert_eq!(img.at(x, y + 1), c);
        assert_eq!(img.at(x - 1, y - 1), c);
        assert_eq!(img.at(x + 3, y), WHITE);
        assert_eq!(img.at(x, y - 3), WHITE);
        assert_eq!(img.at(x + 2, y + 2), WHITE);
    }
    for (x, y) in [(0, 0), (99, 0), (30, 30), (70, 10), (99, 49)] {
        assert_eq!(img.at(x, y), WHITE, "background at ({x}, {y})");
    }
    // The bar runs from the low end to the high end of the map.
    let bar_row = (50..img.height).find(|&y| img.at(0, y) != WHITE).expect("a colour bar");
    assert_eq!(img.at(0, bar_row), VIRIDIS_0);
    assert_eq!(img.at(99, bar_row), VIRIDIS_1);

    // Without the bar the picture is exactly the view; a tiny radius still fills one pixel.
    let small = Picture {
        radius: Some(1e-6),
        radii: None,
        colour_bar: false,
        ..picture
    };
    render_picture(&path, &small).unwrap();
    let img = decode(&path);
    assert_eq!((img.width, img.height), (100, 50));
    assert_eq!(img.at(10, 9), VIRIDIS_0);
    assert_eq!(img.at(11, 9), WHITE);
    assert_eq!(img.at(85, 44), VIRIDIS_1);
}

#[test]
fn png_radii_per_particle_replace_the_common_radius() {
    let dir = scratch("png_radii");
    let path = dir.join("sizes.png");
    // 10 px per unit: particle 0 of radius 0.2 (2 px), particle 1 of radius 0.6 (6 px).
    let positions = [2.05, 2.55, 7.05, 2.55];
    let values = [0.0, 1.0];
    let radii = [0.2, 0.6];
    let picture = Picture {
        dim: 2,
        positions: &positions,
        values: &values,
        view_min: [0.0, 0.0, 0.0],
        view_max: [10.0, 5.0, 0.0],
        width: 100,
        radius: Some(0.4),
        radii: Some(&radii),
        range: None,
        colour_bar: false,
    };
    render_picture(&path, &picture).unwrap();
    let img = decode(&path);
    // Centres at pixels (20, 24) and (70, 24); 4 px from a centre only the large disc fills.
    assert_eq!(img.at(20, 24), VIRIDIS_0);
    assert_eq!(img.at(24, 24), WHITE);
    assert_eq!(img.at(23, 24), WHITE);
    assert_eq!(img.at(70, 24), VIRIDIS_1);
    assert_eq!(img.at(74, 24), VIRIDIS_1);
    assert_eq!(img.at(70, 29), VIRIDIS_1);
    assert_eq!(img.at(77, 24), WHITE);
    // One radius per particle, each finite and non-negative.
    let wrong: [(&[f64], &str); 2] = [
        (&[0.2], "1 radii were given for 2 particles"),
        (&[0.2, f64::NAN], "particle radius NaN"),
    ];
    for (radii, message) in wrong {
        let picture = Picture {
            radii: Some(radii),
            ..picture
        };
        let e = render_picture(&path, &picture).unwrap_err();
        assert!(e.to_string().contains(message), "{e}");
    }
}

#[test]
fn png_default_radius_follows_the_particle_spacing() {
    let dir = scratch("png_spacing");
    let path = dir.join("grid.png");
    // A 6 x 6 grid at spacing 1 in a 10 x 10 view, 100 px: discs of radius 0.5 (5 px).
    let mut positions = Vec::new();
    let mut values = Vec::new();
    for j in 0..6 {
        for i in 0..6 {
            positions.extend([2.05 + i as f64, 2.05 + j as f64]);
            values.push((i + j) as f64);
        }
    }
    render_png(&path, 2, &positions, &values, [0.0; 3], [10.0, 10.0, 0.0], 100).unwrap();
    let img = decode(&path);
    assert_eq!(img.width, 100);
    // Particle (0, 0) at (2.05, 2.05): column 20, row 79, lowest value.
    assert_eq!(img.at(20, 79), VIRIDIS_0);
    assert_eq!(img.at(23, 79), VIRIDIS_0, "3 px from the centre is inside the disc");
    assert_eq!(img.at(20, 76), VIRIDIS_0);
    // Particle (5, 5) at (7.05, 7.05): column 70, row 29, highest value.
    assert_eq!(img.at(70, 29), VIRIDIS_1);
    // Half-way between diagonal neighbours (0.71 spacing from both) is background.
    assert_eq!(img.at(25, 74), WHITE);
    assert_eq!(img.at(5, 5), WHITE);
}

#[test]
fn png_3d_block_is_covered_and_coloured_bottom_to_top() {
    let dir = scratch("png_block");
    let path = dir.join("block.png");
    // A 20^3 block at spacing 0.05 on [0, 0.95]^3, coloured by height, seen in a 2 x 2 view at
    // 200 px per unit: 10 px spacing, the estimated radius 5 px.
    let (n, s) = (20, 0.05);
    let mut positions = Vec::new();
    let mut values = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                positions.extend([i as f64 * s, j as f64 * s, k as f64 * s]);
                values.push(j as f64 * s);
            }
        }
    }
    render_png(&path, 3, &positions, &values, [-0.5; 3], [1.5; 3], 400).unwrap();
    let img = decode(&path);
    assert_eq!(img.width, 400);
    // The block projects onto columns 100..=290 and rows 110..=300 (y up).
    let mut covered = 0;
    let mut total = 0;
    for y in 100..300 {
        for x in 100..290 {
            total += 1;
            covered += usize::from(img.at(x, y) != WHITE);
        }
    }
    let fraction = covered as f64 / total as f64;
    assert!(fraction > 0.75, "discs cover {fraction} of the block");
    assert_eq!(img.at(100, 110), VIRIDIS_1, "top row: highest value");
    assert_eq!(img.at(100, 300), VIRIDIS_0, "bottom row: lowest value");
    assert_eq!(img.at(50, 50), WHITE);
    assert_eq!(img.at(350, 350), WHITE);
}

#[test]
fn png_3d_draws_the_front_particle_on_top() {
    let dir = scratch("png_3d");
    let path = dir.join("front.png");
    // Two particles at the same x, y: the one at larger z is in front, whatever the order.
    for (positions, values) in [
        ([5.05, 5.05, 1.0, 5.05, 5.05, -1.0], [1.0, 0.0]),
        ([5.05, 5.05, -1.0, 5.05, 5.05, 1.0], [0.0, 1.0]),
    ] {
        let picture = Picture {
            dim: 3,
            positions: &positions,
            values: &values,
            view_min: [0.0, 0.0, -5.0],
            view_max: [10.0, 10.0, 5.0],
            width: 100,
            radius: Some(0.3),
            radii: None,
            range: Some((0.0, 1.0)),
            colour_bar: false,
        };
        render_picture(&path, &picture).unwrap();
        let img = decode(&path);
        assert_eq!((img.width, img.height), (100, 100));
        assert_eq!(img.at(50, 49), VIRIDIS_1, "front particle (value 1) on top");
        assert_eq!(img.at(10, 10), WHITE);
    }
}

#[test]
fn png_bad_input_is_refused_and_odd_values_do_not_panic() {
    let dir = scratch("png_bad");
    let path = dir.join("p.png");
    let p = [1.0, 1.0, 2.0, 2.0];
    let v = [0.0, 1.0];
    let view = ([0.0; 3], [4.0, 4.0, 0.0]);
    type Case<'a> = (u32, &'a [f64], &'a [f64], [f64; 3], [f64; 3], u32, &'a str);
    let cases: Vec<Case> = vec![
        (1, &p, &v, view.0, view.1, 10, "dimension 1"),
        (2, &p[..3], &v, view.0, view.1, 10, "multiple"),
        (
            2,
            &p,
            &v[..1],
            view.0,
            view.1,
            10,
            "1 values were given for 2 particles",
        ),
        (2, &p, &v, view.0, view.1, 0, "width 0"),
        (2, &p, &v, view.1, view.0, 10, "empty"),
        (2, &p, &v, view.0, [f64::NAN, 4.0, 0.0], 10, "not finite"),
        (2, &p, &v, view.0, [4.0, 1e9, 0.0], 10, "pixels high"),
    ];
    for (dim, positions, values, lo, hi, width, message) in cases {
        let err = render_png(&path, dim, positions, values, lo, hi, width).unwrap_err();
        assert!(matches!(err, OutputError::Invalid { .. }), "{err}");
        assert_names_file(&err, &path);
        assert!(err.to_string().contains(message), "{err} should say {message}");
    }
    assert!(listing(&dir).is_empty());

    // NaN values, NaN positions, points outside the view, all-equal values, no points.
    let p = [1.0, 1.0, f64::NAN, 2.0, 100.0, -100.0, 3.0, 3.0];
    render_png(&path, 2, &p, &[f64::NAN, 1.0, 2.0, 3.0], view.0, view.1, 40).unwrap();
    render_png(&path, 2, &p, &[2.0; 4], view.0, view.1, 40).unwrap();
    render_png(&path, 3, &[], &[], view.0, view.1, 1).unwrap();
    let img = decode(&path);
    assert_eq!(img.width, 1);
}

// ---------------------------------------------------------------------------------------
// Checkpoints.

fn sample_checkpoint() -> Checkpoint {
    let nan_payload = f64::from_bits(0x7ff8_0000_dead_beef);
    let signalling = f64::from_bits(0x7ff0_0000_0000_0001);
    let reals = vec![
        0.1,
        -0.0,
        0.0,
        f64::MIN_POSITIVE,
        5e-324,
        1e308,
        -1e308,
        f64::INFINITY,
        f64::NEG_INFINITY,
        nan_payload,
        signalling,
        1.0 / 3.0,
    ];
    Checkpoint {
        step: 1234,
        time: 0.617_000_000_000_1,
        dt: 0.005,
        scalars: vec![("frame".into(), 7.0), ("nan".into(), nan_payload), ("μ".into(), -0.0)],
        sets: vec![
            (
                "fluid".into(),
                12,
                vec![
                    ("mass".into(), HostData::Real(reals.clone())),
                    ("x".into(), HostData::Vec(reals.iter().chain(&reals).copied().collect())),
                    (
                        "cell".into(),
                        HostData::U32(vec![0, 1, u32::MAX, 7, 8, 9, 10, 11, 12, 13, 14, 15]),
                    ),
                    (
                        "flag".into(),
                        HostData::I32(vec![i32::MIN, -1, 0, 1, i32::MAX, 5, 6, 7, 8, 9, 10, 11]),
                    ),
                ],
            ),
            ("boundary".into(), 0, vec![("volume".into(), HostData::Real(vec![]))]),
            ("empty".into(), 3, vec![]),
        ],
    }
}

fn bits(d: &HostData) -> Vec<u64> {
    match d {
        HostData::Real(v) | HostData::Vec(v) => v.iter().map(|x| x.to_bits()).collect(),
        HostData::U32(v) => v.iter().map(|&x| u64::from(x)).collect(),
        HostData::I32(v) => v.iter().map(|&x| x as u32 as u64).collect(),
    }
}

#[test]
fn checkpoint_round_trips_bit_for_bit() {
    let dir = scratch("checkpoint_round_trip");
    let path = dir.join("step_1234.ckpt");
    let c = sample_checkpoint();
    c.write(&path).unwrap();
    assert_eq!(listing(&dir), ["step_1234.ckpt"]);
    let bytes = fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], &CHECKPOINT_MAGIC);
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), CHECKPOINT_VERSION);
    let r = Checkpoint::read(&path).unwrap();
    assert_eq!(r.step, c.step);
    assert_eq!(r.time.to_bits(), c.time.to_bits());
    assert_eq!(r.dt.to_bits(), c.dt.to_bits());
    assert_eq!(r.scalars.len(), c.scalars.len());
    for ((na, va), (nb, vb)) in r.scalars.iter().zip(&c.scalars) {
        assert_eq!(na, nb);
        assert_eq!(va.to_bits(), vb.to_bits(), "scalar {na}");
    }
    assert_eq!(r.sets.len(), c.sets.len());
    for ((na, la, fa), (nb, lb, fb)) in r.sets.iter().zip(&c.sets) {
        assert_eq!((na, la), (nb, lb));
        assert_eq!(fa.len(), fb.len());
        for ((fna, da), (fnb, db)) in fa.iter().zip(fb) {
            assert_eq!(fna, fnb);
            assert_eq!(da.elem_type(), db.elem_type(), "{na}.{fna}");
            assert_eq!(bits(da), bits(db), "{na}.{fna}");
        }
    }
    assert_eq!(r.to_bytes(), bytes, "re-encoding gives the same bytes");
    assert_eq!(r.scalar("frame"), Some(7.0));
    assert_eq!(r.scalar("missing"), None);
    assert_eq!(r.set("fluid").unwrap().0, 12);
    assert_eq!(r.field("fluid", "cell"), c.field("fluid", "cell"));
    assert!(r.field("fluid", "nope").is_none() && r.field("nope", "cell").is_none());

    // Rewriting replaces the file whole and leaves no temporary file.
    let later = Checkpoint {
        step: 2000,
        ..Checkpoint::default()
    };
    later.write(&path).unwrap();
    assert_eq!(Checkpoint::read(&path).unwrap(), later);
    assert_eq!(listing(&dir), ["step_1234.ckpt"]);
}

#[test]
fn checkpoint_truncated_anywhere_is_a_clear_error() {
    let dir = scratch("checkpoint_truncated");
    let path = dir.join("c.ckpt");
    sample_checkpoint().write(&path).unwrap();
    let bytes = fs::read(&path).unwrap();
    let cut_path = dir.join("cut.ckpt");
    for len in 0..bytes.len() {
        fs::write(&cut_path, &bytes[..len]).unwrap();
        let err = Checkpoint::read(&cut_path).unwrap_err();
        assert!(matches!(err, OutputError::Truncated { .. }), "cut at {len}: {err}");
        assert_names_file(&err, &cut_path);
        assert!(err.to_string().contains("truncated"), "{err}");
    }
    let err = Checkpoint::read(dir.join("missing.ckpt")).unwrap_err();
    assert!(matches!(err, OutputError::Io { .. }), "{err}");
}

#[test]
fn checkpoint_wrong_magic_version_or_damage_is_a_clear_error() {
    let dir = scratch("checkpoint_corrupt");
    let good = sample_checkpoint().to_bytes();
    let path = dir.join("c.ckpt");
    let read = |bytes: &[u8]| {
        fs::write(&path, bytes).unwrap();
        let err = Checkpoint::read(&path).unwrap_err();
        assert_names_file(&err, &path);
        err
    };

    let mut b = good.clone();
    b[0] = b'X';
    let err = read(&b);
    assert!(matches!(err, OutputError::BadMagic { .. }), "{err}");
    assert!(err.to_string().contains("not an adasph checkpoint"), "{err}");
    assert!(matches!(read(b"PK\x03"), OutputError::BadMagic { .. }));
    assert!(matches!(read(b"<?xml version=\"1.0\"?>"), OutputError::BadMagic { .. }));

    let mut b = good.clone();
    b[8..12].copy_from_slice(&2u32.to_le_bytes());
    let err = read(&b);
    assert!(
        matches!(
            err,
            OutputError::BadVersion {
                found: 2,
                supported: CHECKPOINT_VERSION,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("version 2"), "{err}");

    // A flipped bit in a value: the checksum catches it.
    let mut b = good.clone();
    let at = b.len() - 20;
    b[at] ^= 0x10;
    let err = read(&b);
    assert!(matches!(err, OutputError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("checksum"), "{err}");

    let mut b = good.clone();
    b.extend_from_slice(&[0, 0]);
    let err = read(&b);
    assert!(matches!(err, OutputError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("after the checksum"), "{err}");

    // The number of scalars (right after step, time and dt) claims far more than the file.
    let mut b = good.clone();
    b[36..40].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(read(&b), OutputError::Truncated { .. }));

    // The first field's kind byte and its value count, made impossible.
    let kind_at = {
        let mut pos = 40;
        let c = sample_checkpoint();
        for (name, _) in &c.scalars {
            pos += 4 + name.len() + 8;
        }
        pos + 4 + (4 + "fluid".len()) + 8 + 4 + (4 + "mass".len())
    };
    assert_eq!(good[kind_at], 0, "the kind of fluid.mass (Real)");
    let mut b = good.clone();
    b[kind_at] = 9;
    let err = read(&b);
    assert!(matches!(err, OutputError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("fluid.mass"), "{err}");
    let mut b = good.clone();
    b[kind_at + 1..kind_at + 9].copy_from_slice(&u64::MAX.to_le_bytes());
    assert!(matches!(read(&b), OutputError::Truncated { .. }));

    // A name that is not UTF-8.
    let mut b = good.clone();
    b[44] = 0xff;
    let err = read(&b);
    assert!(matches!(err, OutputError::Corrupt { .. }), "{err}");
    assert!(err.to_string().contains("UTF-8"), "{err}");

    let missing = dir.join("no").join("c.ckpt");
    let err = sample_checkpoint().write(&missing).unwrap_err();
    assert!(matches!(err, OutputError::Io { .. }), "{err}");
    assert_names_file(&err, &missing);
}

#[test]
fn a_new_run_clears_only_the_files_of_an_earlier_run() {
    let dir = scratch("clear-previous-run");
    let earlier = [
        "stats.csv",
        "checkpoint.bin",
        "final.png",
        "frame.pvd",
        "frame_00000.vtu",
        "frame_00041.vtu",
        "frame_00041.png",
        "frame_123456.vtu",
    ];
    let others = [
        "scene.json",
        "frame_0001.vtu",
        "frame_00001.vtu.bak",
        "frame_0000x.vtu",
        "other_00001.vtu",
        "frame.pvd.old",
        "notes.txt",
    ];
    for name in earlier.iter().chain(&others) {
        fs::write(dir.join(name), b"x").unwrap();
    }
    fs::create_dir(dir.join("frame_00002.vtu")).unwrap();
    assert_eq!(clear_previous_run(&dir, "frame").unwrap(), earlier.len());
    let mut left: Vec<String> = others.iter().map(|s| s.to_string()).collect();
    left.push("frame_00002.vtu".into());
    left.sort();
    assert_eq!(listing(&dir), left);
    // Nothing left to remove; a missing folder has nothing either.
    assert_eq!(clear_previous_run(&dir, "frame").unwrap(), 0);
    assert_eq!(clear_previous_run(dir.join("missing"), "frame").unwrap(), 0);
}

#[test]
fn a_resume_clears_the_frames_after_its_checkpoint() {
    let dir = scratch("clear-frames-from");
    for k in 0..6 {
        fs::write(dir.join(format!("frame_{k:05}.vtu")), b"x").unwrap();
        fs::write(dir.join(format!("frame_{k:05}.png")), b"x").unwrap();
    }
    for name in ["frame.pvd", "checkpoint.bin", "stats.csv"] {
        fs::write(dir.join(name), b"x").unwrap();
    }
    assert_eq!(clear_frames_from(&dir, "frame", 4).unwrap(), 4);
    let mut expect: Vec<String> = (0..4)
        .flat_map(|k| [format!("frame_{k:05}.png"), format!("frame_{k:05}.vtu")])
        .collect();
    expect.extend(["checkpoint.bin", "frame.pvd", "stats.csv"].map(String::from));
    expect.sort();
    assert_eq!(listing(&dir), expect);
}
