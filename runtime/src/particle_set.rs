//! A named set of particles whose fields (SoA columns) live in a backend.

use crate::backend::{Backend, BackendError, BufferId, HostData, ParamValue};
use crate::fields::{FieldError, FieldPlan};
use crate::kernel_meta::ElemType;
use crate::launch_builder::BindError;
use std::collections::BTreeMap;

/// Errors of the runtime's host side: planning, allocation, transfers and launches.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum RuntimeError {
    #[error(transparent)]
    Backend(#[from] BackendError),
    #[error(transparent)]
    Field(#[from] FieldError),
    #[error(transparent)]
    Bind(#[from] BindError),
    #[error("particle set `{set}` has no field `{field}`")]
    NoSuchField { set: String, field: String },
    #[error(
        "particle set `{set}`: field `{field}` holds {}, {} data was given",
        have.dsl_name(),
        given.dsl_name()
    )]
    FieldType {
        set: String,
        field: String,
        have: ElemType,
        given: ElemType,
    },
    #[error("particle set `{set}`: field `{field}` has {want} particles, data for {have} was given")]
    FieldLength {
        set: String,
        field: String,
        have: usize,
        want: usize,
    },
    #[error(
        "particle set `{set}`: a `Vec` field in {dim}-D needs a multiple of {dim} values, {values} were given for `{field}`"
    )]
    RaggedVec {
        set: String,
        field: String,
        values: usize,
        dim: u32,
    },
    #[error("particle set `{set}`: the permutation {buffer:?} must be a u32 buffer of at least {want} elements")]
    BadPermutation { set: String, buffer: BufferId, want: usize },
    #[error("particle set `{set}`: {want} particles do not fit its capacity of {capacity}")]
    OverCapacity { set: String, want: usize, capacity: usize },
}

/// A named set of `len` particles: exactly the fields of its [`FieldPlan`], one buffer each.
/// The buffers hold `capacity >= len` elements, so that adaptivity can change the particle
/// count on the device without reallocating every step; launches run over `len`.
#[derive(Debug)]
pub struct ParticleSet {
    name: String,
    len: usize,
    capacity: usize,
    fields: BTreeMap<String, (ElemType, BufferId)>,
    /// One scratch column per element type for [`ParticleSet::gather_all`], allocated on
    /// first use and reused.
    scratch: Vec<(ElemType, BufferId)>,
    /// Values bound to every launch over this set whose kernel has a `Param` of that name
    /// and the launch gives none (see [`ParticleSet::set_param`]).
    params: Vec<(String, ParamValue)>,
}

/// The set parameter holding the periodic box: the period along each axis, 0 where the axis
/// is not periodic (the DSL's `min_image(r, period)`). Every set has it, zero by default.
pub const PERIOD_PARAM: &str = "period";

impl ParticleSet {
    /// Allocate every field of `plan` (and nothing else) for `len` particles, zero-filled.
    /// On an error the buffers allocated so far are freed again.
    pub fn allocate(backend: &mut dyn Backend, plan: &FieldPlan, len: usize) -> Result<Self, RuntimeError> {
        Self::allocate_with_capacity(backend, plan, len, len)
    }

    /// As [`ParticleSet::allocate`], with room for `capacity` particles (at least `len`).
    pub fn allocate_with_capacity(
        backend: &mut dyn Backend,
        plan: &FieldPlan,
        len: usize,
        capacity: usize,
    ) -> Result<Self, RuntimeError> {
        let capacity = capacity.max(len);
        let mut set = ParticleSet {
            name: plan.set_name().to_string(),
            len,
            capacity,
            fields: BTreeMap::new(),
            scratch: Vec::new(),
            params: vec![(PERIOD_PARAM.to_string(), ParamValue::Vec([0.0; 3]))],
        };
        for (name, ty) in plan.fields() {
            let id = match backend.alloc(ty, capacity) {
                Ok(id) => id,
                Err(e) => {
                    set.free(backend);
                    return Err(e.into());
                }
            };
            set.fields.insert(name.to_string(), (ty, id));
            if let Err(e) = backend.fill(id, zero(ty)) {
                set.free(backend);
                return Err(e.into());
            }
        }
        Ok(set)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The particles the buffers have room for.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Change the particle count (at most the capacity). The values of particles beyond the
    /// old count are whatever the buffers hold there.
    pub fn set_len(&mut self, len: usize) -> Result<(), RuntimeError> {
        if len > self.capacity {
            return Err(RuntimeError::OverCapacity {
                set: self.name.clone(),
                want: len,
                capacity: self.capacity,
            });
        }
        self.len = len;
        Ok(())
    }

    /// Make room for at least `capacity` particles, keeping the values of the first `len`.
    /// Growing copies every column through the host once; callers grow geometrically, so
    /// that this stays rare.
    pub fn reserve(&mut self, backend: &mut dyn Backend, capacity: usize) -> Result<(), RuntimeError> {
        if capacity <= self.capacity {
            return Ok(());
        }
        let dim = backend.dim();
        for (ty, id) in self.fields.values_mut() {
            let old = backend.download(*id)?;
            let grown = backend.alloc(*ty, capacity)?;
            backend.upload(grown, &resized(old, capacity, dim))?;
            backend.free(*id);
            *id = grown;
        }
        for (_, id) in self.scratch.drain(..) {
            backend.free(id);
        }
        self.capacity = capacity;
        Ok(())
    }

    /// Bind `value` to the `Param` named `name` of every later launch over this set that does
    /// not bind it itself (the periodic box [`PERIOD_PARAM`], for one).
    pub fn set_param(&mut self, name: &str, value: ParamValue) {
        match self.params.iter_mut().find(|(n, _)| n == name) {
            Some(slot) => slot.1 = value,
            None => self.params.push((name.to_string(), value)),
        }
    }

    /// The set's own value of the parameter `name`, if it has one.
    pub fn param(&self, name: &str) -> Option<ParamValue> {
        self.params.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    /// The periodic box: the period per axis, 0 for an axis that is not periodic.
    pub fn period(&self) -> [f64; 3] {
        match self.param(PERIOD_PARAM) {
            Some(ParamValue::Vec(p)) => p,
            _ => [0.0; 3],
        }
    }

    pub fn buffer(&self, name: &str) -> Option<BufferId> {
        self.fields.get(name).map(|(_, id)| *id)
    }

    pub fn field_type(&self, name: &str) -> Option<ElemType> {
        self.fields.get(name).map(|(ty, _)| *ty)
    }

    /// Field names, sorted.
    pub fn field_names(&self) -> impl Iterator<Item = &str> {
        self.fields.keys().map(String::as_str)
    }

    /// `(name, type, buffer)` of every field, sorted by name.
    pub fn fields(&self) -> impl Iterator<Item = (&str, ElemType, BufferId)> {
        self.fields.iter().map(|(n, (ty, id))| (n.as_str(), *ty, *id))
    }

    fn entry(&self, name: &str) -> Result<(ElemType, BufferId), RuntimeError> {
        self.fields.get(name).copied().ok_or_else(|| RuntimeError::NoSuchField {
            set: self.name.clone(),
            field: name.to_string(),
        })
    }

    /// Replace the whole column `name` (type and particle count must match).
    pub fn upload(&self, backend: &mut dyn Backend, name: &str, data: &HostData) -> Result<(), RuntimeError> {
        let (ty, id) = self.entry(name)?;
        if data.elem_type() != ty {
            return Err(RuntimeError::FieldType {
                set: self.name.clone(),
                field: name.to_string(),
                have: ty,
                given: data.elem_type(),
            });
        }
        let dim = backend.dim();
        if let HostData::Vec(v) = data
            && v.len() % dim as usize != 0
        {
            return Err(RuntimeError::RaggedVec {
                set: self.name.clone(),
                field: name.to_string(),
                values: v.len(),
                dim,
            });
        }
        if data.len(dim) != self.len {
            return Err(RuntimeError::FieldLength {
                set: self.name.clone(),
                field: name.to_string(),
                have: data.len(dim),
                want: self.len,
            });
        }
        if self.capacity > self.len {
            backend.upload(id, &resized(data.clone(), self.capacity, dim))?;
        } else {
            backend.upload(id, data)?;
        }
        Ok(())
    }

    /// The first `len` values of the column `name`.
    pub fn download(&self, backend: &mut dyn Backend, name: &str) -> Result<HostData, RuntimeError> {
        let (_, id) = self.entry(name)?;
        let data = backend.download(id)?;
        let dim = backend.dim();
        Ok(if data.len(dim) > self.len {
            resized(data, self.len, dim)
        } else {
            data
        })
    }

    /// Set every particle's value of `name` to `value`.
    pub fn fill(&self, backend: &mut dyn Backend, name: &str, value: ParamValue) -> Result<(), RuntimeError> {
        let (ty, id) = self.entry(name)?;
        if value.elem_type() != ty {
            return Err(RuntimeError::FieldType {
                set: self.name.clone(),
                field: name.to_string(),
                have: ty,
                given: value.elem_type(),
            });
        }
        backend.fill(id, value)?;
        Ok(())
    }

    /// Reorder every field by `perm` (a `u32` buffer of at least `len` elements):
    /// `field[k] = old_field[perm[k]]`. Each field is gathered into a scratch column of its
    /// element type, whose buffer then becomes the field's, the field's old buffer becoming
    /// the scratch: one extra column per element type, allocated once and reused.
    pub fn gather_all(&mut self, backend: &mut dyn Backend, perm: BufferId) -> Result<(), RuntimeError> {
        self.gather_all_into(backend, perm, self.len)
    }

    /// Rebuild the set as `new_len` particles, `field[k] = old_field[perm[k]]` for
    /// `k < new_len` (every `perm[k]` below the old count): adaptivity's removal and
    /// duplication of particles in one pass. `new_len` must fit the capacity.
    pub fn gather_all_into(
        &mut self,
        backend: &mut dyn Backend,
        perm: BufferId,
        new_len: usize,
    ) -> Result<(), RuntimeError> {
        if new_len > self.capacity {
            return Err(RuntimeError::OverCapacity {
                set: self.name.clone(),
                want: new_len,
                capacity: self.capacity,
            });
        }
        if backend.buffer_type(perm)? != ElemType::U32 || backend.buffer_len(perm)? < new_len {
            return Err(RuntimeError::BadPermutation {
                set: self.name.clone(),
                buffer: perm,
                want: new_len,
            });
        }
        for (ty, id) in self.fields.values_mut() {
            let slot = match self.scratch.iter().position(|(t, _)| t == ty) {
                Some(k) => k,
                None => {
                    let s = backend.alloc(*ty, self.capacity)?;
                    self.scratch.push((*ty, s));
                    self.scratch.len() - 1
                }
            };
            let dst = self.scratch[slot].1;
            backend.gather(*id, perm, dst, new_len)?;
            self.scratch[slot].1 = *id;
            *id = dst;
        }
        self.len = new_len;
        Ok(())
    }

    /// Free every field and scratch buffer.
    pub fn free(self, backend: &mut dyn Backend) {
        for (_, id) in self.fields.values() {
            backend.free(*id);
        }
        for (_, id) in &self.scratch {
            backend.free(*id);
        }
    }
}

/// `data` cut or zero-padded to `len` elements.
fn resized(data: HostData, len: usize, dim: u32) -> HostData {
    let d = dim as usize;
    match data {
        HostData::Real(mut v) => {
            v.resize(len, 0.0);
            HostData::Real(v)
        }
        HostData::Vec(mut v) => {
            v.resize(len * d, 0.0);
            HostData::Vec(v)
        }
        HostData::U32(mut v) => {
            v.resize(len, 0);
            HostData::U32(v)
        }
        HostData::I32(mut v) => {
            v.resize(len, 0);
            HostData::I32(v)
        }
    }
}

fn zero(ty: ElemType) -> ParamValue {
    match ty {
        ElemType::Real => ParamValue::Real(0.0),
        ElemType::Vec => ParamValue::Vec([0.0; 3]),
        ElemType::U32 => ParamValue::U32(0),
        ElemType::I32 => ParamValue::I32(0),
    }
}
