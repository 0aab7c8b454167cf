//! The machine a bench ran on: the CPU model (/proc/cpuinfo), the logical CPUs, rayon's
//! threads and the GPU adapter, if any. An adapter that is a CPU (Mesa's lavapipe) is
//! labelled as an emulation: its times are not GPU speeds.

use super::BenchError;
use adasph_backends::{create_backend, gpu_required};
use adasph_runtime::BackendSelector;

#[derive(Clone, Debug)]
pub struct Machine {
    pub cpu: String,
    /// Logical CPUs available to the process.
    pub cores: usize,
    pub rayon_threads: usize,
    /// The adapter's name (`Backend::device_name`), when one exists.
    pub gpu: Option<String>,
    /// Why there is no GPU backend.
    pub gpu_missing: Option<String>,
    /// /proc/loadavg's 1, 5 and 15 minute load averages when the bench started.
    pub load_start: String,
}

/// The 1, 5 and 15 minute load averages ("" where /proc/loadavg cannot be read).
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|t| t.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

impl Machine {
    /// Without an adapter the bench runs on the CPU only, unless `ADASPH_REQUIRE_GPU=1`.
    pub fn detect() -> Result<Machine, BenchError> {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown CPU".into());
        let (gpu, gpu_missing) = match create_backend(BackendSelector::Gpu, 2) {
            Ok(b) => (Some(b.device_name()), None),
            Err(e) if gpu_required() => return Err(BenchError::GpuRequired(e.to_string())),
            Err(e) => (None, Some(e.to_string())),
        };
        Ok(Machine {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            rayon_threads: rayon::current_num_threads(),
            gpu,
            gpu_missing,
            load_start: load_average(),
        })
    }

    /// Whether the GPU adapter is a CPU (lavapipe / llvmpipe, device type Cpu).
    pub fn gpu_is_emulated(&self) -> bool {
        self.gpu
            .as_deref()
            .is_some_and(|n| n.contains("llvmpipe") || n.contains("lavapipe") || n.contains(", Cpu,"))
    }

    /// The backend as the tables name it: `gpu (lavapipe)` for an emulated adapter.
    pub fn backend_label(&self, b: BackendSelector) -> String {
        if b == BackendSelector::Gpu && self.gpu_is_emulated() {
            "gpu (lavapipe)".into()
        } else {
            b.name().into()
        }
    }

    /// The lines printed at the top of the bench and of bench.md.
    pub fn lines(&self) -> Vec<String> {
        let mut v = vec![
            format!(
                "machine: {}, {} logical CPUs, load average {} (1, 5, 15 min) at the start",
                self.cpu, self.cores, self.load_start
            ),
            format!(
                "rayon threads: {} (RAYON_NUM_THREADS {})",
                self.rayon_threads,
                std::env::var("RAYON_NUM_THREADS").map_or("unset".into(), |v| format!("= {v}"))
            ),
        ];
        match (&self.gpu, &self.gpu_missing) {
            (Some(name), _) if self.gpu_is_emulated() => v.push(format!(
                "gpu adapter: {name}: a CPU emulation of Vulkan on the same cores, so the gpu times are not GPU speeds"
            )),
            (Some(name), _) => v.push(format!("gpu adapter: {name}")),
            (None, why) => v.push(format!(
                "gpu: none ({}); cpu only",
                why.as_deref().unwrap_or("no adapter")
            )),
        }
        v
    }
}
