//! The GPU context: the one module that calls wgpu. It picks an adapter (a
//! hardware GPU if there is one, else the software adapter, Mesa lavapipe),
//! requests the adapter's own limits, records a lost device or an uncaptured
//! error so a run ends with a clear [`Error`] instead of a panic, and wraps
//! the handful of wgpu operations the kernels need: storage and uniform
//! buffers, compute pipelines with their bind groups, one command buffer of
//! dispatches per submission, uploads and read-backs. It counts submissions
//! and host-device round trips so a design can be checked against "no round
//! trip per 100 Hz step".

use std::borrow::Cow;
use std::num::NonZeroU64;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use super::kernel_clock::KernelClock;
use std::sync::{mpsc, Arc, Mutex, OnceLock};

pub use super::adapter::{AdapterPreference, AdapterReport, GpuLimits, TransferCounts};
use crate::{Error, Result};

/// How a kernel binding is used (its `var<..>` declaration in group 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// `var<uniform>`.
    Uniform,
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    ReadWrite,
}

/// A device buffer of `len` elements of 4 bytes (f32 or u32, or 16-byte
/// uniform structs counted in words).
#[derive(Debug)]
pub struct GpuBuffer {
    raw: wgpu::Buffer,
    bytes: u64,
}

impl GpuBuffer {
    /// Size in bytes.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }
}

/// A compiled compute pipeline and its bind-group layout.
#[derive(Debug)]
pub struct Kernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    bindings: Vec<(u32, Access)>,
    label: String,
}

impl Kernel {
    /// The kernel's label (`file::entry`).
    pub fn label(&self) -> &str {
        &self.label
    }
}

/// A kernel's buffers, bound once and reused for every dispatch.
#[derive(Debug)]
pub struct Bindings {
    group: wgpu::BindGroup,
}

/// One command buffer being recorded: dispatches and copies, submitted by
/// [`GpuContext::submit`].
#[derive(Debug)]
pub struct Recorder {
    encoder: wgpu::CommandEncoder,
    dispatches: u32,
}

impl Recorder {
    /// Dispatches recorded so far.
    pub fn dispatches(&self) -> u32 {
        self.dispatches
    }
}

/// Adapter, device and queue, built once and reused by every kernel.
pub struct GpuContext {
    _instance: wgpu::Instance,
    _adapter: wgpu::Adapter,
    device: wgpu::Device,
    queue: wgpu::Queue,
    report: AdapterReport,
    limits: GpuLimits,
    fault: Arc<Mutex<Option<String>>>,
    submissions: AtomicU64,
    round_trips: AtomicU64,
    uploads: AtomicU64,
    /// The bench's per-kernel clock ([`KernelClock`]), on when `Some`.
    clock: Mutex<Option<KernelClock>>,
    clock_on: AtomicBool,
    timestamp_query: bool,
}

impl std::fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuContext")
            .field("adapter", &self.report)
            .field("limits", &self.limits)
            .finish_non_exhaustive()
    }
}

/// Rank of a device type for [`AdapterPreference::Auto`]: lower is better.
fn rank(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

fn gpu_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Other(format!("GPU: {what}: {e}"))
}

impl GpuContext {
    /// Builds a context on the adapter `pref` allows: with `Auto`, the best
    /// hardware adapter, else the software one. Errors (never panics) when no
    /// Vulkan adapter fits or the device cannot be created.
    pub fn new(pref: AdapterPreference) -> Result<GpuContext> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::VULKAN));
        let adapter = adapters
            .into_iter()
            .filter(|a| {
                let software = a.get_info().device_type == wgpu::DeviceType::Cpu;
                match pref {
                    AdapterPreference::Auto => true,
                    AdapterPreference::Hardware => !software,
                    AdapterPreference::Software => software,
                }
            })
            .min_by_key(|a| rank(a.get_info().device_type))
            .ok_or_else(|| {
                Error::Other(format!(
                    "GPU: no {} Vulkan adapter found (install a GPU driver, or \
                     mesa-vulkan-drivers for the software adapter)",
                    match pref {
                        AdapterPreference::Auto => "usable",
                        AdapterPreference::Hardware => "hardware",
                        AdapterPreference::Software => "software",
                    }
                ))
            })?;
        let info = adapter.get_info();
        let report = AdapterReport {
            name: info.name.clone(),
            device_type: format!("{:?}", info.device_type),
            backend: format!("{:?}", info.backend),
            driver: format!("{} {}", info.driver, info.driver_info)
                .trim()
                .to_string(),
            software: info.device_type == wgpu::DeviceType::Cpu,
        };
        let wanted = adapter.limits();
        let timestamp_query = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("auvnav"),
            required_features: wgpu::Features::empty(),
            required_limits: wanted.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| gpu_err(&format!("cannot open a device on {report}"), e))?;
        let l = device.limits();
        let limits = GpuLimits {
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_uniform_buffer_binding_size: l.max_uniform_buffer_binding_size,
            max_workgroup_size_x: l.max_compute_workgroup_size_x,
            max_invocations_per_workgroup: l.max_compute_invocations_per_workgroup,
            max_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            max_storage_buffers_per_stage: l.max_storage_buffers_per_shader_stage,
            max_workgroup_storage_size: l.max_compute_workgroup_storage_size,
        };
        let fault = Arc::new(Mutex::new(None::<String>));
        let lost = Arc::clone(&fault);
        device.set_device_lost_callback(move |reason, message| {
            if let Ok(mut f) = lost.lock() {
                f.get_or_insert(format!("device lost ({reason:?}): {message}"));
            }
        });
        let uncaptured = Arc::clone(&fault);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut f) = uncaptured.lock() {
                f.get_or_insert(format!("uncaptured error: {e}"));
            }
        }));
        Ok(GpuContext {
            _instance: instance,
            _adapter: adapter,
            device,
            queue,
            report,
            limits,
            fault,
            submissions: AtomicU64::new(0),
            round_trips: AtomicU64::new(0),
            uploads: AtomicU64::new(0),
            clock: Mutex::new(None),
            clock_on: AtomicBool::new(false),
            timestamp_query,
        })
    }

    /// The process-wide context (`Auto` preference), built on first use and
    /// reused; the error is kept and returned again on later calls.
    pub fn shared() -> Result<&'static GpuContext> {
        static SHARED: OnceLock<std::result::Result<GpuContext, String>> = OnceLock::new();
        SHARED
            .get_or_init(|| GpuContext::new(AdapterPreference::Auto).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| Error::Other(e.clone()))
    }

    /// The adapter in use.
    pub fn adapter_info(&self) -> &AdapterReport {
        &self.report
    }

    /// The device's limits.
    pub fn limits(&self) -> &GpuLimits {
        &self.limits
    }

    /// Submissions, round trips and uploads so far.
    pub fn counts(&self) -> TransferCounts {
        TransferCounts {
            submissions: self.submissions.load(Ordering::Relaxed),
            round_trips: self.round_trips.load(Ordering::Relaxed),
            uploads: self.uploads.load(Ordering::Relaxed),
        }
    }

    /// `Ok` while the device is alive and no uncaptured error was raised;
    /// otherwise the recorded fault as an error (the run should end, keeping
    /// its last estimate).
    pub fn check(&self) -> Result<()> {
        match self.fault.lock() {
            Ok(f) => match f.as_ref() {
                Some(msg) => Err(Error::Other(format!("GPU: {msg}"))),
                None => Ok(()),
            },
            Err(_) => Err(Error::Other("GPU: fault record poisoned".into())),
        }
    }

    /// Destroys the device (shutdown, or a test of the lost-device path):
    /// the lost-device callback records it and every later call that checks
    /// returns an error.
    pub fn destroy(&self) {
        self.device.destroy();
        // Let the callback run.
        let _ = self.device.poll(wgpu::PollType::Poll);
    }

    /// Checks a buffer size against the binding and buffer limits.
    fn check_size(&self, label: &str, bytes: u64) -> Result<()> {
        let max = self
            .limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size);
        if bytes > max {
            return Err(Error::param(
                "particles",
                format!(
                    "buffer `{label}` needs {bytes} bytes, over the adapter's storage \
                     binding limit of {max} bytes ({}); use fewer particles or filters \
                     per batch",
                    self.report
                ),
            ));
        }
        Ok(())
    }

    /// A zeroed storage buffer of `words` 4-byte elements (at least one),
    /// usable as a copy source and destination. Errors over the limits.
    pub fn storage(&self, label: &str, words: u64) -> Result<GpuBuffer> {
        let bytes = words.max(1).checked_mul(4).ok_or_else(|| {
            Error::param(
                "particles",
                format!("buffer `{label}`: {words} words overflow"),
            )
        })?;
        self.check_size(label, bytes)?;
        let raw = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(GpuBuffer { raw, bytes })
    }

    /// A storage buffer holding `data`.
    pub fn storage_from<T: bytemuck::Pod>(&self, label: &str, data: &[T]) -> Result<GpuBuffer> {
        let bytes = std::mem::size_of_val(data) as u64;
        let buf = self.storage(label, bytes.div_ceil(4))?;
        self.write(&buf, 0, data)?;
        Ok(buf)
    }

    /// A uniform buffer holding one parameter struct (a multiple of 16
    /// bytes), writable later with [`GpuContext::write`].
    pub fn uniform<T: bytemuck::Pod>(&self, label: &str, value: &T) -> Result<GpuBuffer> {
        let bytes = std::mem::size_of::<T>() as u64;
        if bytes == 0
            || !bytes.is_multiple_of(16)
            || bytes > self.limits.max_uniform_buffer_binding_size
        {
            return Err(Error::Other(format!(
                "GPU: uniform `{label}` of {bytes} bytes (need a positive multiple of 16)"
            )));
        }
        let raw = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let buf = GpuBuffer { raw, bytes };
        self.write(&buf, 0, std::slice::from_ref(value))?;
        Ok(buf)
    }

    /// Uploads `data` at byte offset `offset` (a multiple of 4); it lands
    /// before the next submitted command buffer runs. No wait.
    pub fn write<T: bytemuck::Pod>(&self, buf: &GpuBuffer, offset: u64, data: &[T]) -> Result<()> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.is_empty() {
            return Ok(());
        }
        if !offset.is_multiple_of(4)
            || !bytes.len().is_multiple_of(4)
            || offset + bytes.len() as u64 > buf.bytes
        {
            return Err(Error::Other(format!(
                "GPU: write of {} bytes at {offset} into a {}-byte buffer",
                bytes.len(),
                buf.bytes
            )));
        }
        self.queue.write_buffer(&buf.raw, offset, bytes);
        self.uploads.fetch_add(1, Ordering::Relaxed);
        self.check()
    }

    /// Compiles `entry` of the WGSL `source` (already expanded) into a
    /// pipeline whose group-0 layout holds `bindings` (binding number and
    /// use; the entry point may use a subset of the module's declarations).
    /// Shader or layout errors come back as [`Error`], not a panic.
    pub fn kernel(
        &self,
        label: &str,
        source: &str,
        entry: &str,
        bindings: &[(u32, Access)],
    ) -> Result<Kernel> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(source)),
            });
        let entries: Vec<wgpu::BindGroupLayoutEntry> = bindings
            .iter()
            .map(|&(binding, a)| wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match a {
                        Access::Uniform => wgpu::BufferBindingType::Uniform,
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = self
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &entries,
            });
        let pipeline_layout = self
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        let pipeline = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_err(&format!("kernel `{label}`"), e));
        }
        self.check()?;
        Ok(Kernel {
            pipeline,
            layout,
            bindings: bindings.to_vec(),
            label: label.to_string(),
        })
    }

    /// Binds `buffers`, one per binding of `kernel` in the order it was
    /// built with.
    pub fn bind(&self, kernel: &Kernel, buffers: &[&GpuBuffer]) -> Result<Bindings> {
        if buffers.len() != kernel.bindings.len() {
            return Err(Error::Other(format!(
                "GPU: kernel `{}` has {} bindings, {} buffers given",
                kernel.label,
                kernel.bindings.len(),
                buffers.len()
            )));
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .zip(&kernel.bindings)
            .map(|(b, &(binding, _))| wgpu::BindGroupEntry {
                binding,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &b.raw,
                    offset: 0,
                    size: NonZeroU64::new(b.bytes),
                }),
            })
            .collect();
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&kernel.label),
            layout: &kernel.layout,
            entries: &entries,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(gpu_err(&format!("bindings of `{}`", kernel.label), e));
        }
        Ok(Bindings { group })
    }

    /// True when the adapter offers `TIMESTAMP_QUERY` (not requested: the
    /// bench's kernel clock uses submissions, [`KernelClock`]).
    pub fn timestamp_query(&self) -> bool {
        self.timestamp_query
    }

    /// Turns the bench's per-kernel clock on (fresh) or off; off returns
    /// what it measured.
    pub fn set_kernel_clock(&self, on: bool) -> Option<KernelClock> {
        let mut c = self.clock.lock().unwrap_or_else(|p| p.into_inner());
        self.clock_on.store(on, Ordering::SeqCst);
        std::mem::replace(&mut *c, on.then(KernelClock::default))
    }

    /// Submits what `rec` holds and waits (the kernel clock's fence).
    fn flush(&self, rec: &mut Recorder) -> Result<()> {
        let full = std::mem::replace(rec, self.recorder());
        self.submit(full)?;
        self.wait()
    }

    /// A new command buffer to record into.
    pub fn recorder(&self) -> Recorder {
        Recorder {
            encoder: self
                .device
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("auvnav"),
                }),
            dispatches: 0,
        }
    }

    /// The dispatch grid for `workgroups` workgroups: `(x, y)` with `x` at
    /// most the per-dimension limit and `x * y >= workgroups` (2-D above the
    /// limit). Kernels linearise `id.x + id.y * num_workgroups.x` and skip
    /// ids past the count they are given.
    pub fn grid(&self, workgroups: u32) -> Result<(u32, u32)> {
        let max = self.limits.max_workgroups_per_dimension.max(1);
        let x = workgroups.clamp(1, max);
        let y = workgroups.div_ceil(x).max(1);
        if y > max {
            return Err(Error::param(
                "particles",
                format!("{workgroups} workgroups exceed a {max} x {max} dispatch grid"),
            ));
        }
        Ok((x, y))
    }

    /// Records one dispatch of `kernel` with `bindings` over `workgroups`
    /// workgroups (2-D above the per-dimension limit). Zero workgroups
    /// records nothing.
    pub fn dispatch(
        &self,
        rec: &mut Recorder,
        kernel: &Kernel,
        bindings: &Bindings,
        workgroups: u32,
    ) -> Result<()> {
        if workgroups == 0 {
            return Ok(());
        }
        let (x, y) = self.grid(workgroups)?;
        let timed = self.clock_on.load(Ordering::Relaxed);
        if timed {
            self.flush(rec)?;
        }
        let t0 = Instant::now();
        let mut pass = rec
            .encoder
            .begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(&kernel.label),
                timestamp_writes: None,
            });
        pass.set_pipeline(&kernel.pipeline);
        pass.set_bind_group(0, &bindings.group, &[]);
        pass.dispatch_workgroups(x, y, 1);
        drop(pass);
        rec.dispatches += 1;
        if timed {
            self.flush(rec)?;
            let d = t0.elapsed();
            if let Some(c) = self
                .clock
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .as_mut()
            {
                c.add(&kernel.label, d, workgroups);
            }
        }
        Ok(())
    }

    /// Records a copy of `bytes` bytes between buffers (offsets and size
    /// multiples of 4).
    pub fn copy(
        &self,
        rec: &mut Recorder,
        src: &GpuBuffer,
        src_offset: u64,
        dst: &GpuBuffer,
        dst_offset: u64,
        bytes: u64,
    ) -> Result<()> {
        if src_offset + bytes > src.bytes
            || dst_offset + bytes > dst.bytes
            || !bytes.is_multiple_of(4)
        {
            return Err(Error::Other(format!(
                "GPU: copy of {bytes} bytes from {src_offset}/{} to {dst_offset}/{}",
                src.bytes, dst.bytes
            )));
        }
        if bytes > 0 {
            rec.encoder
                .copy_buffer_to_buffer(&src.raw, src_offset, &dst.raw, dst_offset, bytes);
        }
        Ok(())
    }

    /// Records the zeroing of the whole of `buf` (no upload).
    pub fn clear(&self, rec: &mut Recorder, buf: &GpuBuffer) {
        rec.encoder.clear_buffer(&buf.raw, 0, None);
    }

    /// Submits the recorded command buffer (no wait).
    pub fn submit(&self, rec: Recorder) -> Result<()> {
        self.check()?;
        self.queue.submit([rec.encoder.finish()]);
        self.submissions.fetch_add(1, Ordering::Relaxed);
        self.check()
    }

    /// Waits until all submitted work has finished (one round trip).
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| gpu_err("wait", e))?;
        self.round_trips.fetch_add(1, Ordering::Relaxed);
        self.check()
    }

    /// Records the copy of `count` elements of `T` from `buf` at element
    /// `start` into a staging buffer, submits `rec` with it, waits and
    /// returns the elements: one submission, one round trip.
    pub fn submit_and_read<T: bytemuck::Pod>(
        &self,
        mut rec: Recorder,
        buf: &GpuBuffer,
        start: u64,
        count: u64,
    ) -> Result<Vec<T>> {
        let size = std::mem::size_of::<T>() as u64;
        let bytes = count * size;
        let offset = start * size;
        if bytes == 0 {
            self.submit(rec)?;
            return Ok(Vec::new());
        }
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.copy(
            &mut rec,
            buf,
            offset,
            &GpuBuffer {
                raw: staging.clone(),
                bytes,
            },
            0,
            bytes,
        )?;
        self.submit(rec)?;
        let (tx, rx) = mpsc::channel();
        staging.map_async(wgpu::MapMode::Read, .., move |r| {
            // The receiver lives until recv below; a failed send cannot happen.
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| gpu_err("read-back", e))?
            .map_err(|e| gpu_err("read-back map", e))?;
        let out = {
            let view = staging
                .get_mapped_range(..)
                .map_err(|e| gpu_err("read-back view", e))?;
            bytemuck::pod_collect_to_vec::<u8, T>(&view)
        };
        staging.unmap();
        Ok(out)
    }

    /// Reads `count` elements of `T` from `buf` at element `start` (one
    /// submission, one round trip).
    pub fn read<T: bytemuck::Pod>(
        &self,
        buf: &GpuBuffer,
        start: u64,
        count: u64,
    ) -> Result<Vec<T>> {
        self.submit_and_read(self.recorder(), buf, start, count)
    }
}
