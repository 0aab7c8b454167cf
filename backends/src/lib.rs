//! adasph-backends: the CPU backend (rayon; f32 and f64) and the GPU backend (wgpu 30, WGSL,
//! f32), both behind `adasph_runtime::Backend`, plus naga validation and translation of the
//! generated WGSL.

pub mod cpu;
pub mod gpu;
pub mod shader_translate;

use adasph_runtime::{Backend, BackendError, BackendSelector};

pub use cpu::CpuBackend;
pub use gpu::GpuBackend;

/// Create the backend a selector names, for a 2-D or 3-D scene.
pub fn create_backend(selector: BackendSelector, dim: u32) -> Result<Box<dyn Backend>, BackendError> {
    match (selector, dim) {
        (BackendSelector::Cpu, 2) => Ok(Box::new(CpuBackend::<f32, 2>::new())),
        (BackendSelector::Cpu, 3) => Ok(Box::new(CpuBackend::<f32, 3>::new())),
        (BackendSelector::CpuF64, 2) => Ok(Box::new(CpuBackend::<f64, 2>::new())),
        (BackendSelector::CpuF64, 3) => Ok(Box::new(CpuBackend::<f64, 3>::new())),
        (BackendSelector::Gpu, 2 | 3) => Ok(Box::new(GpuBackend::new(dim)?)),
        (_, d) => Err(BackendError::BadDimension(d)),
    }
}

/// The backends tests should run on: always `cpu-f64` and `cpu`, and `gpu` when an adapter
/// exists. Without one, GPU tests report themselves skipped, unless `ADASPH_REQUIRE_GPU=1`,
/// which turns a missing adapter into a failure (CI sets it).
pub fn test_backend(selector: BackendSelector, dim: u32) -> Option<Box<dyn Backend>> {
    match create_backend(selector, dim) {
        Ok(b) => {
            if selector == BackendSelector::Gpu {
                static ONCE: std::sync::Once = std::sync::Once::new();
                // Straight to the process's stderr: the test harness captures `eprintln!`, and
                // CI's log should name the adapter.
                ONCE.call_once(|| {
                    use std::io::Write;
                    let _ = writeln!(
                        std::io::stderr(),
                        "adasph: GPU tests run on adapter: {}",
                        b.device_name()
                    );
                });
            }
            Some(b)
        }
        Err(e) if selector == BackendSelector::Gpu && !gpu_required() => {
            use std::io::Write;
            let _ = writeln!(std::io::stderr(), "adasph: GPU test skipped: {e}");
            None
        }
        Err(e) => panic!("adasph: cannot create the {selector} backend: {e}"),
    }
}

/// Whether `ADASPH_REQUIRE_GPU=1` is set.
pub fn gpu_required() -> bool {
    std::env::var("ADASPH_REQUIRE_GPU").is_ok_and(|v| v == "1")
}
