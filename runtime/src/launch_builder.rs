//! Binding a kernel's parameters by name and launching it.
//!
//! ```ignore
//! KernelLaunch::new(&DENSITY, &fluid)
//!     .other_set("boundary", &boundary)
//!     .neighbors(None, fluid_neighbors)
//!     .neighbors(Some("boundary"), boundary_neighbors)
//!     .real("rho0", 1000.0)
//!     .run(backend)?;
//! ```
//!
//! Fields of the kernel's own set come from the set, fields of a second set (`set == Some(tag)`)
//! from the set given for the tag, both by parameter name; arrays, scatter targets and
//! uniform values are given by name. Every argument is checked (presence, element type,
//! length) before the backend sees the launch; a missing or wrong binding is a [`BindError`]
//! naming the kernel and the parameter.

use crate::backend::{Backend, BufferId, Launch, LaunchArg, NeighborBuffers, ParamValue, ReduceValue};
use crate::kernel_meta::{ElemType, KernelMeta, ParamKind, ParamMeta};
use crate::particle_set::{ParticleSet, RuntimeError};

fn kind_name(kind: ParamKind) -> &'static str {
    match kind {
        ParamKind::Field => "Field",
        ParamKind::Out => "Out",
        ParamKind::InOut => "InOut",
        ParamKind::Param => "Param",
        ParamKind::Array => "Array",
        ParamKind::Scatter => "Scatter",
        ParamKind::Pair => "Pair",
        ParamKind::PairOut => "PairOut",
    }
}

fn set_label(tag: &Option<String>) -> String {
    match tag {
        None => "its own set (`neighbors()`)".to_string(),
        Some(t) => format!("set `{t}`"),
    }
}

/// A parameter binding that is missing, unknown or of the wrong type.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum BindError {
    #[error("kernel `{kernel}`: set `{set}` has no field `{field}`")]
    MissingField {
        kernel: &'static str,
        set: String,
        field: &'static str,
    },
    #[error(
        "kernel `{kernel}`: parameter `{param}` reads set `{tag}`, which was not given (`.other_set(\"{tag}\", ..)`)"
    )]
    MissingSet {
        kernel: &'static str,
        param: &'static str,
        tag: &'static str,
    },
    #[error("kernel `{kernel}`: parameter `{param}` was not given")]
    MissingParam { kernel: &'static str, param: &'static str },
    #[error("kernel `{kernel}`: buffer for {} parameter `{param}` was not given (`.buffer(\"{param}\", ..)`)", kind_name(*kind))]
    MissingBuffer {
        kernel: &'static str,
        param: &'static str,
        kind: ParamKind,
    },
    #[error("kernel `{kernel}`: the neighbour list of {} was not given", set_label(set))]
    MissingNeighbors { kernel: &'static str, set: Option<String> },
    #[error(
        "kernel `{kernel}` does not iterate the neighbours of {}, but a neighbour list was given for it",
        set_label(set)
    )]
    UnexpectedNeighbors { kernel: &'static str, set: Option<String> },
    #[error("kernel `{kernel}` has no parameter `{name}`")]
    UnknownParam { kernel: &'static str, name: String },
    #[error("kernel `{kernel}`: parameter `{param}` is a {} parameter and is bound with {expected}, not {given}", kind_name(*kind))]
    WrongBinding {
        kernel: &'static str,
        param: &'static str,
        kind: ParamKind,
        expected: &'static str,
        given: &'static str,
    },
    #[error(
        "kernel `{kernel}`: parameter `{param}` is {}, a {} value was given",
        want.dsl_name(),
        given.dsl_name()
    )]
    ValueType {
        kernel: &'static str,
        param: &'static str,
        want: ElemType,
        given: ElemType,
    },
    #[error(
        "kernel `{kernel}`: parameter `{param}` is {}, but {source_desc} holds {}",
        want.dsl_name(),
        have.dsl_name()
    )]
    BufferType {
        kernel: &'static str,
        param: &'static str,
        want: ElemType,
        have: ElemType,
        source_desc: String,
    },
    #[error(
        "kernel `{kernel}` runs over {n} particles, but parameter `{param}` is bound to {source_desc}, which has {len} elements"
    )]
    BufferTooShort {
        kernel: &'static str,
        param: &'static str,
        n: usize,
        len: usize,
        source_desc: String,
    },
    #[error(
        "kernel `{kernel}`: pair parameter `{param}` is bound to a buffer of {len} elements, but the neighbour list holds {list_len}"
    )]
    PairBufferTooShort {
        kernel: &'static str,
        param: &'static str,
        len: usize,
        list_len: usize,
    },
    #[error("kernel `{kernel}`: the {part} buffer {buffer:?} of the neighbour list of {} must be a u32 buffer{}", set_label(set), if *min_len > 0 { format!(" of at least {min_len} elements") } else { String::new() })]
    BadNeighbors {
        kernel: &'static str,
        set: Option<String>,
        part: &'static str,
        buffer: BufferId,
        min_len: usize,
    },
}

/// The arguments of one launch, resolved and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedLaunch {
    pub n: usize,
    /// One per `kernel.params`, in order.
    pub args: Vec<LaunchArg>,
    /// One per `kernel.neighbor_sets`, in order.
    pub neighbors: Vec<NeighborBuffers>,
}

/// A kernel launch whose parameters are bound by name; see the module documentation.
#[derive(Clone, Debug)]
pub struct KernelLaunch<'s> {
    kernel: &'static KernelMeta,
    set: &'s ParticleSet,
    others: Vec<(String, &'s ParticleSet)>,
    buffers: Vec<(String, BufferId)>,
    values: Vec<(String, ParamValue)>,
    neighbors: Vec<(Option<String>, NeighborBuffers)>,
    count: Option<usize>,
}

/// Replace the binding of `name` or add it (a later binding overrides an earlier one).
fn bind<K: PartialEq, V>(list: &mut Vec<(K, V)>, key: K, value: V) {
    match list.iter_mut().find(|(k, _)| *k == key) {
        Some(slot) => slot.1 = value,
        None => list.push((key, value)),
    }
}

fn lookup<'a, K: PartialEq + ?Sized, V>(list: &'a [(impl std::borrow::Borrow<K>, V)], key: &K) -> Option<&'a V> {
    list.iter().find(|(k, _)| k.borrow() == key).map(|(_, v)| v)
}

impl<'s> KernelLaunch<'s> {
    /// A launch of `kernel` over the particles of `set`.
    pub fn new(kernel: &'static KernelMeta, set: &'s ParticleSet) -> Self {
        KernelLaunch {
            kernel,
            set,
            others: Vec::new(),
            buffers: Vec::new(),
            values: Vec::new(),
            neighbors: Vec::new(),
            count: None,
        }
    }

    /// Bind the parameters of set `tag` (`set == Some(tag)`) to `set`'s fields of the same name.
    pub fn other_set(mut self, tag: &str, set: &'s ParticleSet) -> Self {
        bind(&mut self.others, tag.to_string(), set);
        self
    }

    /// Bind an `Array`, `Scatter`, `Pair` or `PairOut` parameter, or override a field with
    /// another buffer.
    pub fn buffer(mut self, name: &str, id: BufferId) -> Self {
        bind(&mut self.buffers, name.to_string(), id);
        self
    }

    /// Bind a `Param` parameter.
    pub fn param(mut self, name: &str, value: ParamValue) -> Self {
        bind(&mut self.values, name.to_string(), value);
        self
    }

    pub fn real(self, name: &str, v: f64) -> Self {
        self.param(name, ParamValue::Real(v))
    }

    /// A `Vec` parameter; a 2-D scene uses the first two components.
    pub fn vec(self, name: &str, v: [f64; 3]) -> Self {
        self.param(name, ParamValue::Vec(v))
    }

    pub fn u32(self, name: &str, v: u32) -> Self {
        self.param(name, ParamValue::U32(v))
    }

    pub fn i32(self, name: &str, v: i32) -> Self {
        self.param(name, ParamValue::I32(v))
    }

    /// The neighbour list of particle set `set_tag` (`None`: the kernel's own set).
    pub fn neighbors(mut self, set_tag: Option<&str>, lists: NeighborBuffers) -> Self {
        bind(&mut self.neighbors, set_tag.map(str::to_string), lists);
        self
    }

    /// Number of particles (iterations) to run; by default the set's length.
    pub fn count(mut self, n: usize) -> Self {
        self.count = Some(n);
        self
    }

    pub fn kernel(&self) -> &'static KernelMeta {
        self.kernel
    }

    fn err(&self) -> &'static str {
        self.kernel.name
    }

    /// Resolve every binding into launch arguments, checking names, types and lengths.
    pub fn resolve(&self, backend: &dyn Backend) -> Result<ResolvedLaunch, RuntimeError> {
        let k = self.kernel;
        let n = self.count.unwrap_or(self.set.len());
        self.check_names()?;
        let mut args = Vec::with_capacity(k.params.len());
        for p in k.params {
            args.push(self.resolve_param(backend, p, n)?);
        }
        let mut neighbors = Vec::with_capacity(k.neighbor_sets.len());
        for tag in k.neighbor_sets {
            let key = tag.map(str::to_string);
            let lists = *lookup(&self.neighbors, &key).ok_or_else(|| BindError::MissingNeighbors {
                kernel: k.name,
                set: key.clone(),
            })?;
            // The offsets of particle i are offsets[i] and offsets[i + 1].
            self.check_neighbor_part(backend, &key, "offsets", lists.offsets, n + 1)?;
            self.check_neighbor_part(backend, &key, "list", lists.list, 0)?;
            neighbors.push(lists);
        }
        // A pair column runs parallel to the kernel's own neighbour list.
        if let Some(s) = k.neighbor_sets.iter().position(Option::is_none) {
            let list_len = backend.buffer_len(neighbors[s].list)?;
            for (p, a) in k.params.iter().zip(&args) {
                if let (ParamKind::Pair | ParamKind::PairOut, LaunchArg::Buffer(id)) = (p.kind, a) {
                    let len = backend.buffer_len(*id)?;
                    if len < list_len {
                        return Err(BindError::PairBufferTooShort {
                            kernel: k.name,
                            param: p.name,
                            len,
                            list_len,
                        }
                        .into());
                    }
                }
            }
        }
        Ok(ResolvedLaunch { n, args, neighbors })
    }

    /// Resolve the bindings and launch the kernel; a reduction returns its value.
    pub fn run(&self, backend: &mut dyn Backend) -> Result<ReduceValue, RuntimeError> {
        let r = self.resolve(backend)?;
        let launch = Launch {
            kernel: self.kernel,
            n: r.n,
            args: &r.args,
            neighbors: &r.neighbors,
        };
        Ok(backend.launch(&launch)?)
    }

    /// Every name given must be a parameter of the kernel, bound the way its kind is.
    fn check_names(&self) -> Result<(), BindError> {
        let k = self.kernel;
        for (name, _) in &self.buffers {
            let (_, p) = k.param(name).ok_or_else(|| BindError::UnknownParam {
                kernel: k.name,
                name: name.clone(),
            })?;
            if p.kind == ParamKind::Param {
                return Err(BindError::WrongBinding {
                    kernel: k.name,
                    param: p.name,
                    kind: p.kind,
                    expected: "`.param(..)`",
                    given: "`.buffer(..)`",
                });
            }
        }
        for (name, _) in &self.values {
            let (_, p) = k.param(name).ok_or_else(|| BindError::UnknownParam {
                kernel: k.name,
                name: name.clone(),
            })?;
            if p.kind != ParamKind::Param {
                return Err(BindError::WrongBinding {
                    kernel: k.name,
                    param: p.name,
                    kind: p.kind,
                    expected: "`.buffer(..)` or the particle set's field",
                    given: "`.param(..)`",
                });
            }
        }
        for (tag, _) in &self.neighbors {
            if !k.neighbor_sets.iter().any(|s| s.map(str::to_string) == *tag) {
                return Err(BindError::UnexpectedNeighbors {
                    kernel: k.name,
                    set: tag.clone(),
                });
            }
        }
        Ok(())
    }

    fn resolve_param(&self, backend: &dyn Backend, p: &ParamMeta, n: usize) -> Result<LaunchArg, RuntimeError> {
        let kernel = self.err();
        if p.kind == ParamKind::Param {
            // The launch's own value, else the set's (`ParticleSet::set_param`).
            let v = lookup(&self.values, p.name)
                .copied()
                .or_else(|| self.set.param(p.name))
                .ok_or(BindError::MissingParam { kernel, param: p.name })?;
            if v.elem_type() != p.ty {
                return Err(BindError::ValueType {
                    kernel,
                    param: p.name,
                    want: p.ty,
                    given: v.elem_type(),
                }
                .into());
            }
            return Ok(LaunchArg::Value(v));
        }
        let (id, source_desc) = if let Some(id) = lookup(&self.buffers, p.name) {
            (*id, format!("buffer {id:?}"))
        } else {
            match p.kind {
                ParamKind::Array | ParamKind::Scatter | ParamKind::Pair | ParamKind::PairOut => {
                    return Err(BindError::MissingBuffer {
                        kernel,
                        param: p.name,
                        kind: p.kind,
                    }
                    .into());
                }
                _ => {
                    let set = match p.set {
                        None => self.set,
                        Some(tag) => *lookup(&self.others, tag).ok_or(BindError::MissingSet {
                            kernel,
                            param: p.name,
                            tag,
                        })?,
                    };
                    let id = set.buffer(p.name).ok_or_else(|| BindError::MissingField {
                        kernel,
                        set: set.name().to_string(),
                        field: p.name,
                    })?;
                    (id, format!("field `{}` of set `{}`", p.name, set.name()))
                }
            }
        };
        let have = backend.buffer_type(id)?;
        if have != p.ty {
            return Err(BindError::BufferType {
                kernel,
                param: p.name,
                want: p.ty,
                have,
                source_desc,
            }
            .into());
        }
        // A column of the launched set that is read or written at `i` needs `n` elements.
        let at_i = p.set.is_none()
            && match p.kind {
                ParamKind::Field => p.read_at_i,
                ParamKind::Out | ParamKind::InOut => true,
                _ => false,
            };
        if at_i {
            let len = backend.buffer_len(id)?;
            if len < n {
                return Err(BindError::BufferTooShort {
                    kernel,
                    param: p.name,
                    n,
                    len,
                    source_desc,
                }
                .into());
            }
        }
        Ok(LaunchArg::Buffer(id))
    }

    fn check_neighbor_part(
        &self,
        backend: &dyn Backend,
        set: &Option<String>,
        part: &'static str,
        id: BufferId,
        min_len: usize,
    ) -> Result<(), RuntimeError> {
        let ok = backend.buffer_type(id)? == ElemType::U32 && backend.buffer_len(id)? >= min_len;
        if ok {
            Ok(())
        } else {
            Err(BindError::BadNeighbors {
                kernel: self.kernel.name,
                set: set.clone(),
                part,
                buffer: id,
                min_len,
            }
            .into())
        }
    }
}
