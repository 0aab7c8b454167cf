//! The wgpu device and the command stream of the GPU backend.
//!
//! Work is recorded into one pending command encoder and submitted in batches: at a
//! readback, before a host write into a buffer (`queue.write_buffer` takes effect at the next
//! submit, ahead of every command in it), when the uniform arena is full, and after
//! [`MAX_PENDING_DISPATCHES`] dispatches. Every dispatch gets its own slot of the uniform
//! arena, so many launches of the same kernel with different parameters can share one
//! submission. Nothing blocks on the device unless something is read back.
//!
//! Device errors that wgpu reports asynchronously (validation of submitted commands) are
//! collected by an uncaptured-error handler and returned from the next call that checks them.

use adasph_runtime::BackendError;
use std::num::NonZeroU64;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

/// Bytes of the uniform arena (one slot per dispatch of a batch).
const ARENA_BYTES: u64 = 64 * 1024;
/// Dispatches recorded before the batch is submitted without waiting.
const MAX_PENDING_DISPATCHES: usize = 512;
/// Usage of every storage buffer.
pub const STORAGE_USAGE: wgpu::BufferUsages = wgpu::BufferUsages::STORAGE
    .union(wgpu::BufferUsages::COPY_SRC)
    .union(wgpu::BufferUsages::COPY_DST);

/// A compute pipeline with its bind group layout: binding 0 is a uniform block, bindings
/// 1.. are storage buffers.
#[derive(Clone, Debug)]
pub struct Pipe {
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

pub struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: wgpu::Limits,
    errors: Arc<Mutex<Vec<String>>>,
    encoder: Option<wgpu::CommandEncoder>,
    arena: wgpu::Buffer,
    arena_data: Vec<u8>,
    uniform_align: u64,
    pending: usize,
}

fn device_err(what: &str, e: impl std::fmt::Display) -> BackendError {
    BackendError::Device(format!("{what}: {e}"))
}

impl Gpu {
    /// A high-performance adapter (no surface) from the backends `WGPU_BACKEND` names (all by
    /// default), and a device with the adapter's full limits and no optional features.
    pub fn new() -> Result<Self, BackendError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|_| BackendError::NoAdapter)?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("adasph"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| device_err("request_device", e))?;
        let errors: Arc<Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));
        let arena = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("adasph uniform arena"),
            size: ARENA_BYTES,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let uniform_align = u64::from(limits.min_uniform_buffer_offset_alignment.max(16));
        Ok(Gpu {
            device,
            queue,
            info,
            limits,
            errors,
            encoder: None,
            arena,
            arena_data: Vec::new(),
            uniform_align,
            pending: 0,
        })
    }

    /// Returns (and clears) the device errors reported since the last check.
    pub fn check_errors(&self) -> Result<(), BackendError> {
        let mut errs = self
            .errors
            .lock()
            .map_err(|_| BackendError::Device("error log poisoned".into()))?;
        if errs.is_empty() {
            return Ok(());
        }
        let msg = errs.join("; ");
        errs.clear();
        Err(BackendError::Device(msg))
    }

    /// A storage buffer of at least `bytes` bytes (16 at least: empty bindings are invalid).
    pub fn storage_buffer(&self, label: &str, bytes: u64) -> Result<wgpu::Buffer, BackendError> {
        let size = bytes.max(16).next_multiple_of(4);
        let max = self
            .limits
            .max_buffer_size
            .min(self.limits.max_storage_buffer_binding_size);
        if size > max {
            return Err(BackendError::Device(format!(
                "buffer `{label}` of {size} bytes exceeds the device limit of {max} bytes"
            )));
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: STORAGE_USAGE,
            mapped_at_creation: false,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(device_err(&format!("allocating {size} bytes for `{label}`"), e));
        }
        Ok(buf)
    }

    /// Compile `src` and build its pipeline: binding 0 a uniform block, binding `1 + k` a
    /// storage buffer, read-only where `read_only[k]`. `zero_init`: whether wgpu zeroes
    /// workgroup memory first (the internal kernels initialise theirs). Errors carry wgpu's
    /// message.
    pub fn build_pipe(&self, label: &str, src: &str, read_only: &[bool], zero_init: bool) -> Result<Pipe, String> {
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let internal = self.device.push_error_scope(wgpu::ErrorFilter::Internal);
        let mut entries = vec![wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }];
        for (k, &ro) in read_only.iter().enumerate() {
            entries.push(wgpu::BindGroupLayoutEntry {
                binding: 1 + k as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: ro },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            });
        }
        let layout = self.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(label),
            entries: &entries,
        });
        let pipeline_layout = self.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(label),
            source: wgpu::ShaderSource::Wgsl(src.into()),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(label),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("main"),
            compilation_options: wgpu::PipelineCompilationOptions {
                zero_initialize_workgroup_memory: zero_init,
                ..Default::default()
            },
            cache: None,
        });
        let internal_err = pollster::block_on(internal.pop());
        let validation_err = pollster::block_on(validation.pop());
        if let Some(e) = validation_err.or(internal_err) {
            return Err(e.to_string());
        }
        Ok(Pipe { pipeline, layout })
    }

    /// The pending command encoder.
    pub fn encoder(&mut self) -> &mut wgpu::CommandEncoder {
        self.encoder.get_or_insert_with(|| {
            self.device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("adasph") })
        })
    }

    /// Workgroup counts for `groups` workgroups: one row while within the per-dimension limit,
    /// else rows of the maximal width (shaders linearise `wid.x + wid.y * nwg.x`).
    pub fn grid(&self, groups: u32) -> Result<(u32, u32), BackendError> {
        let max = self.limits.max_compute_workgroups_per_dimension.max(1);
        if groups <= max {
            return Ok((groups, 1));
        }
        let y = groups.div_ceil(max);
        if y > max {
            return Err(BackendError::Unsupported(format!(
                "{groups} workgroups exceed the device's {max} x {max} grid"
            )));
        }
        Ok((max, y))
    }

    /// Record one dispatch of `groups` workgroups of `pipe`, with `uniform` as its parameter
    /// block and `buffers` at bindings 1, 2, ...
    pub fn dispatch(
        &mut self,
        pipe: &Pipe,
        uniform: &[u8],
        buffers: &[&wgpu::Buffer],
        groups: u32,
    ) -> Result<(), BackendError> {
        if groups == 0 {
            return Ok(());
        }
        let (x, y) = self.grid(groups)?;
        let size = (uniform.len() as u64).max(16).next_multiple_of(16);
        let slot = size.next_multiple_of(self.uniform_align);
        if slot > ARENA_BYTES || slot > self.limits.max_uniform_buffer_binding_size {
            return Err(BackendError::Unsupported(format!("a uniform block of {size} bytes")));
        }
        if self.arena_data.len() as u64 + slot > ARENA_BYTES {
            self.flush();
        }
        let offset = self.arena_data.len() as u64;
        self.arena_data.extend_from_slice(uniform);
        self.arena_data.resize((offset + slot) as usize, 0);
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &self.arena,
                offset,
                size: NonZeroU64::new(size),
            }),
        }];
        for (k, b) in buffers.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: 1 + k as u32,
                resource: b.as_entire_binding(),
            });
        }
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: None,
            layout: &pipe.layout,
            entries: &entries,
        });
        {
            let mut pass = self.encoder().begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: None,
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipe.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(x, y, 1);
        }
        self.pending += 1;
        if self.pending >= MAX_PENDING_DISPATCHES {
            self.flush();
        }
        Ok(())
    }

    /// Submit the pending commands (without waiting for them).
    pub fn flush(&mut self) {
        if let Some(enc) = self.encoder.take() {
            if !self.arena_data.is_empty() {
                self.queue.write_buffer(&self.arena, 0, &self.arena_data);
                self.arena_data.clear();
            }
            self.queue.submit([enc.finish()]);
            self.pending = 0;
            // Let finished submissions release their resources; never blocks.
            let _ = self.device.poll(wgpu::PollType::Poll);
        }
    }

    /// Host data into `buf` at `offset`, ordered after everything recorded so far.
    pub fn write(&mut self, buf: &wgpu::Buffer, offset: u64, data: &[u8]) -> Result<(), BackendError> {
        if data.is_empty() {
            return Ok(());
        }
        self.flush();
        self.queue.write_buffer(buf, offset, data);
        self.check_errors()
    }

    /// `size` bytes of `src` from `offset`, after everything recorded so far has run.
    pub fn read(&mut self, src: &wgpu::Buffer, offset: u64, size: u64) -> Result<Vec<u8>, BackendError> {
        if size == 0 {
            self.flush();
            return self.check_errors().map(|_| Vec::new());
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("adasph readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.encoder().copy_buffer_to_buffer(src, offset, &staging, 0, size);
        self.flush();
        let (tx, rx) = mpsc::channel();
        let slice = staging.slice(..);
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let mut mapped = None;
        for _ in 0..100 {
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| device_err("waiting for the device", e))?;
            if let Ok(r) = rx.recv_timeout(Duration::from_millis(100)) {
                mapped = Some(r);
                break;
            }
        }
        self.check_errors()?;
        match mapped {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(device_err("mapping a readback buffer", e)),
            None => return Err(BackendError::Device("a readback buffer was never mapped".into())),
        }
        let data = slice
            .get_mapped_range()
            .map_err(|e| device_err("reading a mapped buffer", e))?
            .to_vec();
        staging.unmap();
        Ok(data)
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        self.flush();
    }
}
