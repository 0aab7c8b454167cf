//! Typed storage of one CPU buffer and its conversions from and to the host's `f64` form.

use adasph_runtime::{BackendError, BufferId, ElemType, HostData, ParamValue, SVec, Scalar};
use rayon::prelude::*;

/// Below this many elements conversions run on the calling thread.
pub(crate) const PAR_MIN: usize = 1 << 14;

/// One buffer: a column of the scalar, the vector, `u32` or `i32`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Column<S, const D: usize> {
    Real(Vec<S>),
    Vec(Vec<SVec<S, D>>),
    U32(Vec<u32>),
    I32(Vec<i32>),
}

impl<S: Scalar, const D: usize> Column<S, D> {
    /// A zero-initialised column.
    pub(crate) fn zeroed(ty: ElemType, len: usize) -> Self {
        match ty {
            ElemType::Real => Column::Real(vec![S::ZERO; len]),
            ElemType::Vec => Column::Vec(vec![SVec::zero(); len]),
            ElemType::U32 => Column::U32(vec![0; len]),
            ElemType::I32 => Column::I32(vec![0; len]),
        }
    }

    pub(crate) fn elem_type(&self) -> ElemType {
        match self {
            Column::Real(_) => ElemType::Real,
            Column::Vec(_) => ElemType::Vec,
            Column::U32(_) => ElemType::U32,
            Column::I32(_) => ElemType::I32,
        }
    }

    pub(crate) fn len(&self) -> usize {
        match self {
            Column::Real(v) => v.len(),
            Column::Vec(v) => v.len(),
            Column::U32(v) => v.len(),
            Column::I32(v) => v.len(),
        }
    }

    /// Bytes of the column's elements.
    pub(crate) fn bytes(&self) -> usize {
        self.len() * self.elem_type().host_bytes(std::mem::size_of::<S>(), D as u32)
    }

    /// The column in the host's scalar-agnostic form (`Vec` flattened, `D` values each).
    pub(crate) fn to_host(&self) -> HostData {
        match self {
            Column::Real(v) => HostData::Real(v.par_iter().with_min_len(PAR_MIN).map(|s| s.to_f64()).collect()),
            Column::Vec(v) => {
                let mut flat = vec![0.0; v.len() * D];
                flat.par_chunks_mut(D.max(1))
                    .with_min_len(PAR_MIN)
                    .zip(v.par_iter())
                    .for_each(|(out, e)| {
                        for (o, s) in out.iter_mut().zip(e.0.iter()) {
                            *o = s.to_f64();
                        }
                    });
                HostData::Vec(flat)
            }
            Column::U32(v) => HostData::U32(v.clone()),
            Column::I32(v) => HostData::I32(v.clone()),
        }
    }

    /// Replace the content with `data`, which must have the column's type and length.
    pub(crate) fn assign_host(&mut self, id: BufferId, data: &HostData) -> Result<(), BackendError> {
        let have = self.elem_type();
        if data.elem_type() != have {
            return Err(BackendError::TypeMismatch {
                buffer: id,
                have,
                want: data.elem_type(),
            });
        }
        let want = self.len();
        let (given, fits) = match data {
            HostData::Vec(flat) => (flat.len().div_ceil(D), flat.len() == want * D),
            _ => (data.len(D as u32), data.len(D as u32) == want),
        };
        if !fits {
            return Err(BackendError::LengthMismatch {
                buffer: id,
                have: given,
                want,
            });
        }
        match (self, data) {
            (Column::Real(dst), HostData::Real(src)) => {
                dst.par_iter_mut()
                    .with_min_len(PAR_MIN)
                    .zip(src.par_iter())
                    .for_each(|(d, s)| *d = S::from_f64(*s));
            }
            (Column::Vec(dst), HostData::Vec(src)) => {
                dst.par_iter_mut()
                    .with_min_len(PAR_MIN)
                    .zip(src.par_chunks(D.max(1)))
                    .for_each(|(d, s)| *d = SVec::from_f64(s));
            }
            (Column::U32(dst), HostData::U32(src)) => dst.copy_from_slice(src),
            (Column::I32(dst), HostData::I32(src)) => dst.copy_from_slice(src),
            // The element types were compared above.
            (col, _) => {
                return Err(BackendError::TypeMismatch {
                    buffer: id,
                    have: col.elem_type(),
                    want: data.elem_type(),
                });
            }
        }
        Ok(())
    }

    /// Set every element to `value`, which must have the column's type.
    pub(crate) fn fill(&mut self, id: BufferId, value: ParamValue) -> Result<(), BackendError> {
        match (self, value) {
            (Column::Real(v), ParamValue::Real(x)) => fill_par(v, S::from_f64(x)),
            (Column::Vec(v), ParamValue::Vec(x)) => fill_par(v, SVec::from_f64(&x)),
            (Column::U32(v), ParamValue::U32(x)) => fill_par(v, x),
            (Column::I32(v), ParamValue::I32(x)) => fill_par(v, x),
            (col, value) => {
                return Err(BackendError::TypeMismatch {
                    buffer: id,
                    have: col.elem_type(),
                    want: value.elem_type(),
                });
            }
        }
        Ok(())
    }
}

fn fill_par<T: Copy + Send + Sync>(v: &mut [T], x: T) {
    v.par_iter_mut().with_min_len(PAR_MIN).for_each(|e| *e = x);
}

/// `dst[k] = src[perm[k]]` for every `k < dst.len()`; every `perm[k]` was checked in range.
pub(crate) fn gather_slice<T: Copy + Send + Sync>(src: &[T], perm: &[u32], dst: &mut [T]) {
    dst.par_iter_mut()
        .with_min_len(PAR_MIN)
        .zip(perm.par_iter())
        .for_each(|(d, &p)| *d = src[p as usize]);
}
