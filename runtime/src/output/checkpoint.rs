//! Checkpoints: everything needed to resume a run, bit for bit.
//!
//! Format (all integers little-endian, every `f64` stored as its IEEE bits, so NaN payloads,
//! -0.0 and subnormals survive):
//!
//! ```text
//! magic    8 bytes  "ADASPHCK"
//! version  u32      CHECKPOINT_VERSION
//! step     u64
//! time     f64
//! dt       f64
//! scalars  u32 count, then per scalar: name (string), value (f64)
//! sets     u32 count, then per set: name (string), len (u64), u32 field count, then per
//!          field: name (string), kind (u8: 0 Real, 1 Vec, 2 U32, 3 I32), u64 value
//!          count, the values (f64 / f64 / u32 / i32)
//! checksum u64      FNV-1a 64 of every byte before it
//! string:  u32 byte length, UTF-8 bytes
//! ```

use super::{OutputError, corrupt, invalid, io_error, write_atomic};
use crate::backend::HostData;
use std::fs;
use std::path::Path;

/// The first bytes of every checkpoint file.
pub const CHECKPOINT_MAGIC: [u8; 8] = *b"ADASPHCK";
/// The format version this build writes and reads.
pub const CHECKPOINT_VERSION: u32 = 1;

/// A particle set in a checkpoint: `(name, number of particles, named field columns)`.
pub type CheckpointSet = (String, usize, Vec<(String, HostData)>);

/// A snapshot of a run: its clock, named scalars (solver state such as warm-start factors,
/// frame counters) and particle sets, each with its length and named field columns.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Checkpoint {
    pub step: u64,
    pub time: f64,
    pub dt: f64,
    pub scalars: Vec<(String, f64)>,
    /// `(set name, number of particles, fields)`.
    pub sets: Vec<CheckpointSet>,
}

impl Checkpoint {
    /// The scalar called `name`.
    pub fn scalar(&self, name: &str) -> Option<f64> {
        self.scalars.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    /// The number of particles and the fields of the set called `name`.
    pub fn set(&self, name: &str) -> Option<(usize, &[(String, HostData)])> {
        self.sets
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, len, fields)| (*len, fields.as_slice()))
    }

    /// Field `field` of set `set`.
    pub fn field(&self, set: &str, field: &str) -> Option<&HostData> {
        self.set(set)?.1.iter().find(|(n, _)| n == field).map(|(_, d)| d)
    }

    /// The file's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&CHECKPOINT_MAGIC);
        out.extend(CHECKPOINT_VERSION.to_le_bytes());
        out.extend(self.step.to_le_bytes());
        out.extend(self.time.to_bits().to_le_bytes());
        out.extend(self.dt.to_bits().to_le_bytes());
        out.extend((self.scalars.len() as u32).to_le_bytes());
        for (name, value) in &self.scalars {
            put_str(&mut out, name);
            out.extend(value.to_bits().to_le_bytes());
        }
        out.extend((self.sets.len() as u32).to_le_bytes());
        for (name, len, fields) in &self.sets {
            put_str(&mut out, name);
            out.extend((*len as u64).to_le_bytes());
            out.extend((fields.len() as u32).to_le_bytes());
            for (field, data) in fields {
                put_str(&mut out, field);
                let (kind, count) = match data {
                    HostData::Real(v) => (0u8, v.len()),
                    HostData::Vec(v) => (1, v.len()),
                    HostData::U32(v) => (2, v.len()),
                    HostData::I32(v) => (3, v.len()),
                };
                out.push(kind);
                out.extend((count as u64).to_le_bytes());
                match data {
                    HostData::Real(v) | HostData::Vec(v) => {
                        out.extend(v.iter().flat_map(|x| x.to_bits().to_le_bytes()))
                    }
                    HostData::U32(v) => out.extend(v.iter().flat_map(|x| x.to_le_bytes())),
                    HostData::I32(v) => out.extend(v.iter().flat_map(|x| x.to_le_bytes())),
                }
            }
        }
        let checksum = fnv1a(&out);
        out.extend(checksum.to_le_bytes());
        out
    }

    /// Writes the checkpoint to `path` (to a temporary file first, synced, then renamed, so
    /// an earlier checkpoint there stays whole until the new one is).
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), OutputError> {
        let path = path.as_ref();
        let too_long = |what: &str| invalid(path, format!("{what} is too long for a checkpoint"));
        let name_ok = |s: &str| u32::try_from(s.len()).is_ok();
        if u32::try_from(self.scalars.len()).is_err() || u32::try_from(self.sets.len()).is_err() {
            return Err(too_long("the list of scalars or sets"));
        }
        for (name, _) in &self.scalars {
            if !name_ok(name) {
                return Err(too_long("a scalar name"));
            }
        }
        for (name, _, fields) in &self.sets {
            if !name_ok(name) || u32::try_from(fields.len()).is_err() {
                return Err(too_long(&format!(
                    "set `{}`",
                    name.chars().take(40).collect::<String>()
                )));
            }
            if fields.iter().any(|(f, _)| !name_ok(f)) {
                return Err(too_long("a field name"));
            }
        }
        write_atomic(path, &self.to_bytes(), true)
    }

    /// Reads a checkpoint written by [`write`](Self::write).
    pub fn read(path: impl AsRef<Path>) -> Result<Checkpoint, OutputError> {
        let path = path.as_ref();
        let bytes = fs::read(path).map_err(|e| io_error(path, e))?;
        Checkpoint::from_bytes(&bytes, path)
    }

    /// Parses a checkpoint's bytes; `path` names the file in errors.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Checkpoint, OutputError> {
        let magic_len = CHECKPOINT_MAGIC.len();
        if bytes.len() < magic_len {
            return Err(if bytes == &CHECKPOINT_MAGIC[..bytes.len()] {
                OutputError::Truncated {
                    path: path.to_path_buf(),
                    message: format!("{} bytes, not even the magic bytes", bytes.len()),
                }
            } else {
                OutputError::BadMagic {
                    path: path.to_path_buf(),
                }
            });
        }
        if bytes[..magic_len] != CHECKPOINT_MAGIC {
            return Err(OutputError::BadMagic {
                path: path.to_path_buf(),
            });
        }
        let mut r = Reader {
            bytes,
            pos: magic_len,
            path,
        };
        let version = r.u32("the format version")?;
        if version != CHECKPOINT_VERSION {
            return Err(OutputError::BadVersion {
                path: path.to_path_buf(),
                found: version,
                supported: CHECKPOINT_VERSION,
            });
        }
        let step = r.u64("the step")?;
        let time = r.f64("the time")?;
        let dt = r.f64("the time step")?;
        let n_scalars = r.u32("the number of scalars")?;
        let mut scalars = Vec::new();
        for _ in 0..n_scalars {
            let name = r.string("a scalar name")?;
            let value = r.f64(&format!("scalar `{name}`"))?;
            scalars.push((name, value));
        }
        let n_sets = r.u32("the number of particle sets")?;
        let mut sets = Vec::new();
        for _ in 0..n_sets {
            let name = r.string("a particle-set name")?;
            let len = r.u64(&format!("the length of set `{name}`"))?;
            let len = usize::try_from(len).map_err(|_| {
                corrupt(
                    path,
                    format!("set `{name}` has {len} particles, too many for this machine"),
                )
            })?;
            let n_fields = r.u32(&format!("the number of fields of set `{name}`"))?;
            let mut fields = Vec::new();
            for _ in 0..n_fields {
                let field = r.string(&format!("a field name of set `{name}`"))?;
                let what = format!("field `{name}.{field}`");
                let kind = r.take(1, &what)?[0];
                let count = r.u64(&what)?;
                let size = match kind {
                    0 | 1 => 8,
                    2 | 3 => 4,
                    other => {
                        return Err(corrupt(
                            path,
                            format!("{what} has the unknown kind {other} at byte {}", r.pos - 9),
                        ));
                    }
                };
                let n_bytes = count
                    .checked_mul(size)
                    .and_then(|b| usize::try_from(b).ok())
                    .ok_or_else(|| r.truncated(usize::MAX, &what))?;
                let raw = r.take(n_bytes, &what)?;
                let data = match kind {
                    0 | 1 => {
                        let v: Vec<f64> = raw
                            .chunks_exact(8)
                            .map(|c| f64::from_bits(u64::from_le_bytes(c.try_into().unwrap())))
                            .collect();
                        if kind == 0 { HostData::Real(v) } else { HostData::Vec(v) }
                    }
                    2 => HostData::U32(
                        raw.chunks_exact(4)
                            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
                            .collect(),
                    ),
                    _ => HostData::I32(
                        raw.chunks_exact(4)
                            .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
                            .collect(),
                    ),
                };
                fields.push((field, data));
            }
            sets.push((name, len, fields));
        }
        let body_end = r.pos;
        let stored = r.u64("the checksum")?;
        if r.pos != bytes.len() {
            return Err(corrupt(
                path,
                format!("{} unexpected bytes after the checksum", bytes.len() - r.pos),
            ));
        }
        if fnv1a(&bytes[..body_end]) != stored {
            return Err(corrupt(path, "checksum mismatch: the file is damaged"));
        }
        Ok(Checkpoint {
            step,
            time,
            dt,
            scalars,
            sets,
        })
    }
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend((s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// FNV-1a, 64 bits.
fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn truncated(&self, need: usize, what: &str) -> OutputError {
        let left = self.bytes.len() - self.pos;
        OutputError::Truncated {
            path: self.path.to_path_buf(),
            message: if need == usize::MAX {
                format!("{what} at byte {} claims more data than any file holds", self.pos)
            } else {
                format!("{what} at byte {} needs {need} bytes, {left} are left", self.pos)
            },
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], OutputError> {
        if self.bytes.len() - self.pos < n {
            return Err(self.truncated(n, what));
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn u32(&mut self, what: &str) -> Result<u32, OutputError> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap()))
    }

    fn u64(&mut self, what: &str) -> Result<u64, OutputError> {
        Ok(u64::from_le_bytes(self.take(8, what)?.try_into().unwrap()))
    }

    fn f64(&mut self, what: &str) -> Result<f64, OutputError> {
        Ok(f64::from_bits(self.u64(what)?))
    }

    fn string(&mut self, what: &str) -> Result<String, OutputError> {
        let len = self.u32(what)? as usize;
        let start = self.pos;
        let raw = self.take(len, what)?;
        String::from_utf8(raw.to_vec()).map_err(|_| corrupt(self.path, format!("{what} at byte {start} is not UTF-8")))
    }
}
