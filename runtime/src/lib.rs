//! adasph-runtime: what kernels, backends and solvers share.
//!
//! - [`kernel_meta`]: the facts `#[kernel]` emits about a kernel's data flow;
//! - [`cpu_launch`]: the interface of generated CPU code;
//! - [`backend`]: the `Backend` trait that CPU and GPU implement;
//! - [`wgsl_module`]: assembly of a kernel's complete WGSL module;
//! - [`sph_kernel`], [`sdf`], [`sdf_grid`]: SPH kernel functions and boundary distance functions;
//! - [`mesh`]: triangle meshes (OBJ files) as boundary solids: exact distances, distance grids;
//! - [`scalar`], [`svec`]: the scalar and vector types of generated CPU code.

extern crate self as adasph_runtime;

pub mod backend;
pub mod candidate_compaction;
pub mod cpu_launch;
pub mod dsl;
pub mod fields;
pub mod kernel_meta;
pub mod launch_builder;
pub mod mesh;
pub mod output;
pub mod particle_set;
pub mod point_grid;
pub mod scalar;
pub mod scene;
pub mod sdf;
pub mod sdf_grid;
pub mod sph_kernel;
pub mod svec;
pub mod wgsl_module;

pub use adasph_macros::{func, kernel};
pub use backend::*;
pub use cpu_launch::{CpuKernelFn, CpuLaunch, Reduced};
pub use fields::{FieldError, FieldPlan, MemoryReport};
pub use kernel_meta::*;
pub use launch_builder::{BindError, KernelLaunch};
pub use mesh::TriangleMesh;
pub use particle_set::{PERIOD_PARAM, ParticleSet, RuntimeError};
pub use scalar::{Scalar, ScalarKind};
pub use sdf::{SdfPrimitive, SdfScene};
pub use sdf_grid::SdfGrid;
pub use sph_kernel::{CubicSpline, SphKernelFn, SphKernelKind, WendlandC4};
pub use svec::SVec;
