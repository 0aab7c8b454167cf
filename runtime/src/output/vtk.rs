//! VTK XML output: an UnstructuredGrid (`.vtu`) per frame, one VTK_VERTEX cell per particle,
//! and a ParaView collection (`.pvd`) of the frames with their times.
//!
//! Data arrays use the XML format's inline `binary` encoding: base64 of a little-endian
//! `UInt32` byte count followed by the little-endian values, one base64 block per array
//! (`header_type="UInt32"`, no compression). Unlike ASCII this keeps NaN and infinities
//! readable and needs about a third of the space.

use super::{OutputError, corrupt, invalid, io_error, write_atomic};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// One point-data array of a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VtkArray<'a> {
    /// One value per point.
    Scalars(&'a [f64]),
    /// `dim` values per point; written with 3 components (z = 0 in 2-D).
    Vectors(&'a [f64]),
}

const VTK_VERTEX: u8 = 1;

/// Writes one frame as a `.vtu` file: `positions` holds `dim` values per point, each
/// `point_data` array one value (scalars) or `dim` values (vectors) per point. Points and
/// arrays are written as `Float32`; vectors and, in 2-D, points get a zero z component.
pub fn write_vtu(
    path: impl AsRef<Path>,
    dim: u32,
    positions: &[f64],
    point_data: &[(&str, VtkArray)],
) -> Result<(), OutputError> {
    let path = path.as_ref();
    let d = check_dim(path, dim)?;
    if !positions.len().is_multiple_of(d) {
        return Err(invalid(
            path,
            format!(
                "{} position values are not a multiple of the dimension {dim}",
                positions.len()
            ),
        ));
    }
    let n = positions.len() / d;
    for (i, (name, array)) in point_data.iter().enumerate() {
        if name.is_empty() || name.chars().any(char::is_control) {
            return Err(invalid(
                path,
                format!("point-data array name {name:?} is empty or has control characters"),
            ));
        }
        if point_data[..i].iter().any(|(other, _)| other == name) {
            return Err(invalid(path, format!("point-data array `{name}` appears twice")));
        }
        let (have, want, what) = match array {
            VtkArray::Scalars(v) => (v.len(), n, "scalar"),
            VtkArray::Vectors(v) => (v.len(), n * d, "vector"),
        };
        if have != want {
            return Err(invalid(
                path,
                format!("{what} array `{name}` has {have} values, {want} were needed for {n} points in {dim}-D"),
            ));
        }
    }
    if n.checked_mul(12).is_none_or(|bytes| bytes > u32::MAX as usize) {
        return Err(invalid(path, format!("{n} points are too many for one VTK file")));
    }

    let mut xml = String::with_capacity(64 * 1024 + n * 16 * (2 + point_data.len()));
    xml.push_str("<?xml version=\"1.0\"?>\n");
    xml.push_str(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt32\">\n",
    );
    xml.push_str("  <UnstructuredGrid>\n");
    let _ = writeln!(xml, "    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">");
    xml.push_str("      <PointData");
    if let Some((name, _)) = point_data.iter().find(|(_, a)| matches!(a, VtkArray::Scalars(_))) {
        let _ = write!(xml, " Scalars=\"{}\"", escape(name));
    }
    if let Some((name, _)) = point_data.iter().find(|(_, a)| matches!(a, VtkArray::Vectors(_))) {
        let _ = write!(xml, " Vectors=\"{}\"", escape(name));
    }
    xml.push_str(">\n");
    let mut bytes = Vec::new();
    for (name, array) in point_data {
        bytes.clear();
        let components = match array {
            VtkArray::Scalars(v) => {
                bytes.extend(v.iter().flat_map(|x| (*x as f32).to_le_bytes()));
                1
            }
            VtkArray::Vectors(v) => {
                push_padded(&mut bytes, v, d);
                3
            }
        };
        data_array(&mut xml, "Float32", name, components, &bytes);
    }
    xml.push_str("      </PointData>\n");
    xml.push_str("      <Points>\n");
    bytes.clear();
    push_padded(&mut bytes, positions, d);
    data_array(&mut xml, "Float32", "Points", 3, &bytes);
    xml.push_str("      </Points>\n");
    xml.push_str("      <Cells>\n");
    bytes.clear();
    bytes.extend((0..n as i64).flat_map(i64::to_le_bytes));
    data_array(&mut xml, "Int64", "connectivity", 1, &bytes);
    bytes.clear();
    bytes.extend((1..=n as i64).flat_map(i64::to_le_bytes));
    data_array(&mut xml, "Int64", "offsets", 1, &bytes);
    bytes.clear();
    bytes.resize(n, VTK_VERTEX);
    data_array(&mut xml, "UInt8", "types", 1, &bytes);
    xml.push_str("      </Cells>\n");
    xml.push_str("    </Piece>\n");
    xml.push_str("  </UnstructuredGrid>\n");
    xml.push_str("</VTKFile>\n");
    write_atomic(path, xml.as_bytes(), false)
}

fn check_dim(path: &Path, dim: u32) -> Result<usize, OutputError> {
    match dim {
        2 | 3 => Ok(dim as usize),
        _ => Err(invalid(path, format!("dimension {dim} is not supported (2 or 3)"))),
    }
}

/// `dim` values per point as `Float32` triples.
fn push_padded(bytes: &mut Vec<u8>, values: &[f64], d: usize) {
    for point in values.chunks_exact(d) {
        for &x in point {
            bytes.extend((x as f32).to_le_bytes());
        }
        for _ in d..3 {
            bytes.extend(0f32.to_le_bytes());
        }
    }
}

fn data_array(xml: &mut String, ty: &str, name: &str, components: usize, data: &[u8]) {
    let _ = write!(xml, "        <DataArray type=\"{ty}\" Name=\"{}\"", escape(name));
    if components != 1 {
        let _ = write!(xml, " NumberOfComponents=\"{components}\"");
    }
    xml.push_str(" format=\"binary\">\n          ");
    // The caller checked that every array fits the UInt32 byte count.
    let mut block = Vec::with_capacity(4 + data.len());
    block.extend((data.len() as u32).to_le_bytes());
    block.extend_from_slice(data);
    base64(xml, &block);
    xml.push_str("\n        </DataArray>\n");
}

fn base64(out: &mut String, data: &[u8]) {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    out.reserve(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let v = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        out.push(ALPHABET[(v >> 18) as usize & 63] as char);
        out.push(ALPHABET[(v >> 12) as usize & 63] as char);
        out.push(if chunk.len() > 1 {
            ALPHABET[(v >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if chunk.len() > 2 {
            ALPHABET[v as usize & 63] as char
        } else {
            '='
        });
    }
}

/// Escapes text for an XML attribute value.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

fn unescape(s: &str) -> Option<String> {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let end = rest[i..].find(';')? + i;
        let entity = &rest[i + 1..end];
        match entity {
            "amp" => out.push('&'),
            "lt" => out.push('<'),
            "gt" => out.push('>'),
            "quot" => out.push('"'),
            "apos" => out.push('\''),
            _ => {
                let code = if let Some(hex) = entity.strip_prefix("#x") {
                    u32::from_str_radix(hex, 16).ok()?
                } else {
                    entity.strip_prefix('#')?.parse().ok()?
                };
                out.push(char::from_u32(code)?);
            }
        }
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    Some(out)
}

/// Writes a ParaView collection of frames: `(time, file)` pairs, file names relative to the
/// collection's folder.
pub fn write_pvd(path: impl AsRef<Path>, frames: &[(f64, String)]) -> Result<(), OutputError> {
    let path = path.as_ref();
    let mut xml = String::new();
    xml.push_str("<?xml version=\"1.0\"?>\n");
    xml.push_str("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
    xml.push_str("  <Collection>\n");
    for (time, file) in frames {
        if !time.is_finite() {
            return Err(invalid(path, format!("frame `{file}` has the time {time}")));
        }
        if file.is_empty() || file.chars().any(char::is_control) {
            return Err(invalid(
                path,
                format!("frame file name {file:?} is empty or has control characters"),
            ));
        }
        let _ = writeln!(
            xml,
            "    <DataSet timestep=\"{time:?}\" group=\"\" part=\"0\" file=\"{}\"/>",
            escape(file)
        );
    }
    xml.push_str("  </Collection>\n");
    xml.push_str("</VTKFile>\n");
    write_atomic(path, xml.as_bytes(), false)
}

/// Reads the `(time, file)` pairs of a collection written by [`write_pvd`].
pub fn read_pvd(path: impl AsRef<Path>) -> Result<Vec<(f64, String)>, OutputError> {
    let path = path.as_ref();
    let text = fs::read_to_string(path).map_err(|e| io_error(path, e))?;
    if !text.contains("type=\"Collection\"") {
        return Err(corrupt(path, "not a VTK collection (no type=\"Collection\")"));
    }
    let mut frames = Vec::new();
    let mut rest = text.as_str();
    while let Some(start) = rest.find("<DataSet") {
        let after = &rest[start + "<DataSet".len()..];
        let end = after
            .find('>')
            .ok_or_else(|| corrupt(path, "a DataSet element is not closed"))?;
        let element = &after[..end];
        let time = attribute(element, "timestep")
            .and_then(|t| t.trim().parse::<f64>().ok())
            .ok_or_else(|| corrupt(path, format!("DataSet without a numeric timestep: <DataSet{element}>")))?;
        let file = attribute(element, "file")
            .ok_or_else(|| corrupt(path, format!("DataSet without a file: <DataSet{element}>")))?;
        frames.push((time, file));
        rest = &after[end..];
    }
    Ok(frames)
}

/// The unescaped value of attribute `name` in the text of an element's start tag.
fn attribute(element: &str, name: &str) -> Option<String> {
    let mut rest = element;
    loop {
        let i = rest.find(name)?;
        let before_ok = rest[..i].chars().next_back().is_none_or(char::is_whitespace);
        let after = rest[i + name.len()..].trim_start();
        if before_ok && let Some(value) = after.strip_prefix('=') {
            let value = value.trim_start();
            let quote = value.chars().next()?;
            if quote != '"' && quote != '\'' {
                return None;
            }
            let end = value[1..].find(quote)?;
            return unescape(&value[1..1 + end]);
        }
        rest = &rest[i + name.len()..];
    }
}

/// A time series of `.vtu` frames `PREFIX_NNNNN.vtu` in a folder and their collection
/// `PREFIX.pvd`, rewritten after every frame so that it always lists the frames on disk.
#[derive(Clone, Debug)]
pub struct VtkSeries {
    dir: PathBuf,
    prefix: String,
    frames: Vec<(f64, String)>,
}

impl VtkSeries {
    /// A new, empty series (nothing is written until the first frame).
    pub fn new(dir: impl AsRef<Path>, prefix: &str) -> VtkSeries {
        VtkSeries {
            dir: dir.as_ref().to_path_buf(),
            prefix: prefix.to_string(),
            frames: Vec::new(),
        }
    }

    /// Continues a series after a restart at time `time`: the frames of the existing
    /// collection up to `time` are kept (none if there is no collection), later ones are
    /// dropped from it and their files will be overwritten by the new frames.
    pub fn resume(dir: impl AsRef<Path>, prefix: &str, time: f64) -> Result<VtkSeries, OutputError> {
        let mut series = VtkSeries::new(dir, prefix);
        let pvd = series.pvd_path();
        if pvd.exists() {
            series.frames = read_pvd(&pvd)?;
            series.frames.retain(|(t, _)| *t <= time);
            write_pvd(&pvd, &series.frames)?;
        }
        Ok(series)
    }

    /// The collection file, `DIR/PREFIX.pvd`.
    pub fn pvd_path(&self) -> PathBuf {
        self.dir.join(format!("{}.pvd", self.prefix))
    }

    /// The frames written so far: `(time, file name)`.
    pub fn frames(&self) -> &[(f64, String)] {
        &self.frames
    }

    /// Writes the next frame and the updated collection; returns the frame's path.
    pub fn write_frame(
        &mut self,
        time: f64,
        dim: u32,
        positions: &[f64],
        point_data: &[(&str, VtkArray)],
    ) -> Result<PathBuf, OutputError> {
        let name = format!("{}_{:05}.vtu", self.prefix, self.frames.len());
        let path = self.dir.join(&name);
        if !time.is_finite() {
            return Err(invalid(&path, format!("frame time {time} is not finite")));
        }
        write_vtu(&path, dim, positions, point_data)?;
        self.frames.push((time, name));
        if let Err(e) = write_pvd(self.pvd_path(), &self.frames) {
            self.frames.pop();
            return Err(e);
        }
        Ok(path)
    }
}
