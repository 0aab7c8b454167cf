//! adasph: spatially adaptive, incompressible SPH written in a kernel DSL that compiles to a
//! rayon CPU loop and a WGSL compute kernel. This facade re-exports the crates:
//! [`runtime`] (fields, particle sets, the `Backend` trait), [`backends`] (CPU and GPU),
//! [`solvers`] (the physics modules) and the DSL attributes [`kernel`] and [`func`].

pub use adasph_backends as backends;
pub use adasph_macros::{func, kernel};
pub use adasph_runtime as runtime;
pub use adasph_solvers as solvers;

pub mod bench;
pub mod patterns;
pub mod stress;
pub mod validate;

/// What a scheme author needs: the DSL attributes and the runtime types to launch kernels.
pub mod prelude {
    pub use adasph_backends::{create_backend, test_backend};
    pub use adasph_macros::{func, kernel};
    pub use adasph_runtime::{
        Backend, BackendSelector, ElemType, FieldPlan, HostData, KernelLaunch, KernelMeta, NeighborBuffers, ParamValue,
        ParticleSet, ReduceValue, RuntimeError, SphKernelKind,
    };
    pub use adasph_solvers::neighbors::NeighborSearch;
}
