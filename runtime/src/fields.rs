//! Field planning: which per-particle columns one particle set needs.
//!
//! The scene's enabled modules name their kernels; the union of the kernels' metadata is the
//! set of fields that get allocated. A field that some kernel reads but that no kernel writes
//! and the scene does not initialise is an error at scene build ([`FieldPlan::validate`]),
//! never a zero at run time. Nothing that no kernel (and no initial condition) names is
//! planned, and [`FieldPlan::memory_report`] shows what is.

use crate::kernel_meta::{ElemType, KernelMeta, ParamKind, ParamMeta};
use std::collections::BTreeMap;
use std::fmt;

/// What the plan knows about one field of the set.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldInfo {
    pub name: String,
    pub ty: ElemType,
    /// The kernel that first declared the field (or [`INITIAL_CONDITIONS`]).
    pub declared_by: String,
    /// Kernels that read the field's value from before their launch, in the order added.
    pub readers: Vec<&'static str>,
    /// Kernels that write the field (`Out` or `InOut`), in the order added.
    pub writers: Vec<&'static str>,
    /// Kernels that bind the field without reading or writing it.
    pub bound_by: Vec<&'static str>,
    /// Modules whose kernels use the field, in the order the modules were added.
    pub modules: Vec<String>,
    /// Whether the scene's initial conditions set the field.
    pub initialised: bool,
}

/// The name under which initial conditions appear where a kernel name would.
pub const INITIAL_CONDITIONS: &str = "the scene's initial conditions";

#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum FieldError {
    #[error(
        "particle set `{set}`: field `{field}` is {} in `{first_kernel}` but {} in `{kernel}`",
        first_type.dsl_name(),
        ty.dsl_name()
    )]
    TypeConflict {
        set: String,
        field: String,
        first_kernel: String,
        first_type: ElemType,
        kernel: String,
        ty: ElemType,
    },
    #[error(
        "particle set `{set}`: field `{field}` is read by kernel `{kernel}` but no enabled kernel writes it and the scene does not initialise it"
    )]
    NeverWritten {
        set: String,
        field: String,
        kernel: &'static str,
    },
}

/// The per-particle fields of one particle set, planned from the kernels that run on it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FieldPlan {
    set: String,
    fields: BTreeMap<String, FieldInfo>,
    modules: Vec<String>,
}

/// Whether a parameter is a per-particle field (as opposed to an array or a uniform value).
fn is_field(p: &ParamMeta) -> bool {
    matches!(p.kind, ParamKind::Field | ParamKind::Out | ParamKind::InOut)
}

/// Whether the kernel reads the field's value from before the launch.
fn reads(p: &ParamMeta) -> bool {
    match p.kind {
        ParamKind::Field => p.read_at_i || p.read_at_other,
        ParamKind::InOut => true,
        _ => false,
    }
}

fn push_unique<T: PartialEq>(v: &mut Vec<T>, x: T) {
    if !v.contains(&x) {
        v.push(x);
    }
}

impl FieldPlan {
    pub fn new(set_name: impl Into<String>) -> Self {
        FieldPlan {
            set: set_name.into(),
            fields: BTreeMap::new(),
            modules: Vec::new(),
        }
    }

    pub fn set_name(&self) -> &str {
        &self.set
    }

    /// Add the kernels of `module` that run over this set: every `Field`, `Out` and `InOut`
    /// parameter of the kernel's own set (`set == None`) is a field of this set. Fields of
    /// other sets are added to those sets' plans with [`FieldPlan::add_foreign`].
    pub fn add_module(&mut self, module: &str, kernels: &[&'static KernelMeta]) -> Result<(), FieldError> {
        self.add_params(module, kernels, None)
    }

    /// Add the fields that kernels of another set read from this set through `tag`
    /// (`Field<T, Tag>` parameters with `set == Some(tag)`).
    pub fn add_foreign(&mut self, module: &str, kernels: &[&'static KernelMeta], tag: &str) -> Result<(), FieldError> {
        self.add_params(module, kernels, Some(tag))
    }

    fn add_params(
        &mut self,
        module: &str,
        kernels: &[&'static KernelMeta],
        tag: Option<&str>,
    ) -> Result<(), FieldError> {
        // Check every parameter first so that a failed call leaves the plan unchanged.
        let mut staged: BTreeMap<&str, (ElemType, &'static str)> = BTreeMap::new();
        for k in kernels {
            for p in k.params.iter().filter(|p| is_field(p) && p.set == tag) {
                let (first_kernel, first_type) = match (self.fields.get(p.name), staged.get(p.name)) {
                    (Some(f), _) => (f.declared_by.clone(), f.ty),
                    (None, Some((ty, kernel))) => (kernel.to_string(), *ty),
                    (None, None) => {
                        staged.insert(p.name, (p.ty, k.name));
                        continue;
                    }
                };
                if first_type != p.ty {
                    return Err(FieldError::TypeConflict {
                        set: self.set.clone(),
                        field: p.name.to_string(),
                        first_kernel,
                        first_type,
                        kernel: k.name.to_string(),
                        ty: p.ty,
                    });
                }
            }
        }
        push_unique(&mut self.modules, module.to_string());
        for k in kernels {
            for p in k.params.iter().filter(|p| is_field(p) && p.set == tag) {
                let info = self.fields.entry(p.name.to_string()).or_insert_with(|| FieldInfo {
                    name: p.name.to_string(),
                    ty: p.ty,
                    declared_by: k.name.to_string(),
                    readers: Vec::new(),
                    writers: Vec::new(),
                    bound_by: Vec::new(),
                    modules: Vec::new(),
                    initialised: false,
                });
                let read = reads(p);
                let written = matches!(p.kind, ParamKind::Out | ParamKind::InOut);
                if read {
                    push_unique(&mut info.readers, k.name);
                }
                if written {
                    push_unique(&mut info.writers, k.name);
                }
                if !read && !written {
                    push_unique(&mut info.bound_by, k.name);
                }
                push_unique(&mut info.modules, module.to_string());
            }
        }
        Ok(())
    }

    /// A field that the host sets (the scene's initial conditions: position, velocity, mass,
    /// support radius, ...). It is allocated even if no kernel uses it (output may).
    pub fn initialise(&mut self, name: &str, ty: ElemType) -> Result<(), FieldError> {
        match self.fields.get_mut(name) {
            Some(f) if f.ty != ty => Err(FieldError::TypeConflict {
                set: self.set.clone(),
                field: name.to_string(),
                first_kernel: f.declared_by.clone(),
                first_type: f.ty,
                kernel: INITIAL_CONDITIONS.to_string(),
                ty,
            }),
            Some(f) => {
                f.initialised = true;
                Ok(())
            }
            None => {
                self.fields.insert(
                    name.to_string(),
                    FieldInfo {
                        name: name.to_string(),
                        ty,
                        declared_by: INITIAL_CONDITIONS.to_string(),
                        readers: Vec::new(),
                        writers: Vec::new(),
                        bound_by: Vec::new(),
                        modules: Vec::new(),
                        initialised: true,
                    },
                );
                Ok(())
            }
        }
    }

    /// The first (by field name) field that is read but neither written nor initialised.
    pub fn validate(&self) -> Result<(), FieldError> {
        match self.unwritten().next() {
            Some(f) => Err(FieldError::NeverWritten {
                set: self.set.clone(),
                field: f.name.clone(),
                kernel: f.readers[0],
            }),
            None => Ok(()),
        }
    }

    /// Every field that is read but neither written by a kernel nor initialised, by name.
    pub fn unwritten(&self) -> impl Iterator<Item = &FieldInfo> {
        self.fields
            .values()
            .filter(|f| !f.readers.is_empty() && f.writers.is_empty() && !f.initialised)
    }

    /// The planned fields and their element types, sorted by name.
    pub fn fields(&self) -> impl Iterator<Item = (&str, ElemType)> {
        self.fields.values().map(|f| (f.name.as_str(), f.ty))
    }

    pub fn field(&self, name: &str) -> Option<&FieldInfo> {
        self.fields.get(name)
    }

    pub fn contains(&self, name: &str) -> bool {
        self.fields.contains_key(name)
    }

    pub fn len(&self) -> usize {
        self.fields.len()
    }

    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }

    /// The modules added so far, in order.
    pub fn modules(&self) -> &[String] {
        &self.modules
    }

    /// Memory of the planned fields for `particles` particles with scalars of
    /// `scalar_bytes` bytes in dimension `dim`.
    pub fn memory_report(&self, particles: usize, scalar_bytes: usize, dim: u32) -> MemoryReport {
        let fields: Vec<FieldMemory> = self
            .fields
            .values()
            .map(|f| {
                let bpp = f.ty.host_bytes(scalar_bytes, dim);
                FieldMemory {
                    name: f.name.clone(),
                    ty: f.ty,
                    bytes_per_particle: bpp,
                    total_bytes: bpp * particles,
                    modules: f.modules.clone(),
                    initialised: f.initialised,
                }
            })
            .collect();
        let modules = self
            .modules
            .iter()
            .map(|m| {
                let mine: Vec<&FieldMemory> = fields.iter().filter(|f| f.modules.contains(m)).collect();
                let bpp: usize = mine.iter().map(|f| f.bytes_per_particle).sum();
                ModuleMemory {
                    name: m.clone(),
                    fields: mine.iter().map(|f| f.name.clone()).collect(),
                    shared_fields: mine
                        .iter()
                        .filter(|f| f.modules.len() > 1)
                        .map(|f| f.name.clone())
                        .collect(),
                    bytes_per_particle: bpp,
                    total_bytes: bpp * particles,
                }
            })
            .collect();
        let bytes_per_particle: usize = fields.iter().map(|f| f.bytes_per_particle).sum();
        MemoryReport {
            set: self.set.clone(),
            particles,
            scalar_bytes,
            dim,
            fields,
            modules,
            bytes_per_particle,
            total_bytes: bytes_per_particle * particles,
        }
    }
}

/// One field's line of a [`MemoryReport`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldMemory {
    pub name: String,
    pub ty: ElemType,
    pub bytes_per_particle: usize,
    pub total_bytes: usize,
    /// Every module that uses the field (more than one: the field is shared).
    pub modules: Vec<String>,
    pub initialised: bool,
}

/// One module's line of a [`MemoryReport`]: a field counts toward every module that uses it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ModuleMemory {
    pub name: String,
    /// The fields the module uses, by name.
    pub fields: Vec<String>,
    /// Those of `fields` that other modules use too.
    pub shared_fields: Vec<String>,
    pub bytes_per_particle: usize,
    pub total_bytes: usize,
}

/// Bytes per particle, per field and per module of one particle set.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MemoryReport {
    pub set: String,
    pub particles: usize,
    pub scalar_bytes: usize,
    pub dim: u32,
    /// Sorted by field name.
    pub fields: Vec<FieldMemory>,
    /// In the order the modules were added.
    pub modules: Vec<ModuleMemory>,
    /// The sum over fields (a shared field counts once).
    pub bytes_per_particle: usize,
    pub total_bytes: usize,
}

impl MemoryReport {
    pub fn field(&self, name: &str) -> Option<&FieldMemory> {
        self.fields.iter().find(|f| f.name == name)
    }
    pub fn module(&self, name: &str) -> Option<&ModuleMemory> {
        self.modules.iter().find(|m| m.name == name)
    }
}

fn scalar_name(bytes: usize) -> String {
    match bytes {
        4 => "f32".to_string(),
        8 => "f64".to_string(),
        n => format!("{n}-byte scalar"),
    }
}

/// Write `rows` as left-aligned columns separated by two spaces, numbers right-aligned.
fn write_table(f: &mut fmt::Formatter<'_>, rows: &[Vec<String>], right: &[bool]) -> fmt::Result {
    let cols = rows.first().map_or(0, Vec::len);
    let widths: Vec<usize> = (0..cols)
        .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
        .collect();
    for r in rows {
        let mut line = String::new();
        for (c, cell) in r.iter().enumerate() {
            if c > 0 {
                line.push_str("  ");
            }
            let pad = widths[c] - cell.chars().count();
            if right[c] {
                line.extend(std::iter::repeat_n(' ', pad));
                line.push_str(cell);
            } else {
                line.push_str(cell);
                if c + 1 < cols {
                    line.extend(std::iter::repeat_n(' ', pad));
                }
            }
        }
        writeln!(f, "  {}", line.trim_end())?;
    }
    Ok(())
}

impl fmt::Display for MemoryReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "memory of particle set `{}`: {} particles, {}, {}-D",
            self.set,
            self.particles,
            scalar_name(self.scalar_bytes),
            self.dim
        )?;
        let mut rows = vec![vec![
            "field".to_string(),
            "type".to_string(),
            "bytes/particle".to_string(),
            "total bytes".to_string(),
            "modules".to_string(),
        ]];
        for fm in &self.fields {
            let mut users = fm.modules.join(", ");
            if fm.initialised {
                if !users.is_empty() {
                    users.push_str(", ");
                }
                users.push_str("initial conditions");
            }
            if fm.modules.len() > 1 {
                users.push_str(" (shared)");
            }
            rows.push(vec![
                fm.name.clone(),
                fm.ty.dsl_name().to_string(),
                fm.bytes_per_particle.to_string(),
                fm.total_bytes.to_string(),
                users,
            ]);
        }
        write_table(f, &rows, &[false, false, true, true, false])?;
        if !self.modules.is_empty() {
            let mut rows = vec![vec![
                "module".to_string(),
                "fields".to_string(),
                "bytes/particle".to_string(),
                "total bytes".to_string(),
                "shared fields".to_string(),
            ]];
            for m in &self.modules {
                rows.push(vec![
                    m.name.clone(),
                    m.fields.len().to_string(),
                    m.bytes_per_particle.to_string(),
                    m.total_bytes.to_string(),
                    m.shared_fields.join(", "),
                ]);
            }
            write_table(f, &rows, &[false, true, true, true, false])?;
        }
        writeln!(
            f,
            "  total: {} fields, {} bytes/particle, {} bytes",
            self.fields.len(),
            self.bytes_per_particle,
            self.total_bytes
        )
    }
}
