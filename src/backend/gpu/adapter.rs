//! What the adapter is and what it allows, without wgpu types: the adapter
//! preference, the report printed and written into summary.json, the limits
//! the kernels plan with, the submission/round-trip counters, and the tests'
//! [`gpu_or_skip`].

use super::context::GpuContext;

/// Which adapter [`GpuContext::new`] may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdapterPreference {
    /// A hardware adapter (discrete, then integrated, then virtual GPU) if
    /// one exists, else the software adapter.
    #[default]
    Auto,
    /// A hardware adapter only; an error if there is none.
    Hardware,
    /// The software adapter (device type CPU, e.g. lavapipe) only.
    Software,
}

/// What the chosen adapter is, for logs and summary.json.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AdapterReport {
    /// Adapter name as the driver reports it (lavapipe: `llvmpipe (LLVM ..)`).
    pub name: String,
    /// Device type: `DiscreteGpu`, `IntegratedGpu`, `VirtualGpu`, `Cpu` or
    /// `Other`.
    pub device_type: String,
    /// Graphics API backend (`Vulkan`).
    pub backend: String,
    /// Driver name and version string.
    pub driver: String,
    /// True for a software adapter (device type CPU).
    pub software: bool,
}

impl std::fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {})", self.name, self.device_type, self.backend)
    }
}

/// The device limits the kernels plan with (requested from the adapter, so
/// they are the adapter's own, not WebGPU's defaults).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpuLimits {
    /// Largest storage buffer one binding may cover, bytes.
    pub max_storage_buffer_binding_size: u64,
    /// Largest buffer, bytes.
    pub max_buffer_size: u64,
    /// Largest uniform buffer one binding may cover, bytes.
    pub max_uniform_buffer_binding_size: u64,
    /// Largest workgroup along x, invocations.
    pub max_workgroup_size_x: u32,
    /// Largest workgroup, invocations in all.
    pub max_invocations_per_workgroup: u32,
    /// Most workgroups along one dispatch dimension.
    pub max_workgroups_per_dimension: u32,
    /// Storage buffers one shader stage may bind.
    pub max_storage_buffers_per_stage: u32,
    /// Workgroup (shared) memory per workgroup, bytes.
    pub max_workgroup_storage_size: u32,
}

/// Submissions and transfers since the context was built (all threads).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TransferCounts {
    /// Command buffers submitted to the queue (read-backs included).
    pub submissions: u64,
    /// Host waits for device results (each read-back is one round trip).
    pub round_trips: u64,
    /// Host-to-device uploads (`queue.write_buffer`), which do not wait.
    pub uploads: u64,
}

/// Whether the environment variable `name` is set to a true value (anything
/// but empty, `0` or `false`).
fn env_flag(name: &str) -> bool {
    std::env::var(name)
        .map(|v| !v.is_empty() && v != "0" && !v.eq_ignore_ascii_case("false"))
        .unwrap_or(false)
}

/// What [`gpu_or_skip`] does without an adapter, from the environment: fail
/// unless `AUVNAV_SKIP_GPU=1` is set, and fail under `CI` whatever
/// `AUVNAV_SKIP_GPU` says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoAdapterRule {
    /// The GPU test fails (the default, and always under `CI`).
    Fail,
    /// The GPU test returns early and says so on stderr
    /// (`AUVNAV_SKIP_GPU=1`, `CI` unset).
    Skip,
}

impl NoAdapterRule {
    /// The rule the environment asks for: `Skip` only with
    /// `AUVNAV_SKIP_GPU=1` and `CI` unset (or empty, `0`, `false`).
    pub fn from_env() -> NoAdapterRule {
        let skip = std::env::var("AUVNAV_SKIP_GPU").is_ok_and(|v| v == "1");
        if skip && !env_flag("CI") {
            NoAdapterRule::Skip
        } else {
            NoAdapterRule::Fail
        }
    }
}

/// For tests: the shared context. Without a usable adapter the calling test
/// fails (panics, naming the error and how to skip), unless
/// `AUVNAV_SKIP_GPU=1` is set and `CI` is not ([`NoAdapterRule`]); then it
/// returns `None` and writes `SKIPPED <test name>: ...` to the process's
/// stderr directly (not through `eprintln!`, which libtest captures and
/// shows only for failed tests), so a skipped run says so on the terminal.
/// Under `CI` a missing adapter fails even with `AUVNAV_SKIP_GPU=1`, so a
/// broken install cannot pass as skipped.
pub fn gpu_or_skip() -> Option<&'static GpuContext> {
    match GpuContext::shared() {
        Ok(ctx) => Some(ctx),
        Err(e) => match NoAdapterRule::from_env() {
            NoAdapterRule::Fail => panic!(
                "no GPU adapter is usable: {e}. The GPU tests need one (Mesa lavapipe will do); \
                 set AUVNAV_SKIP_GPU=1 to skip them (not honoured under CI)"
            ),
            NoAdapterRule::Skip => {
                use std::io::Write;
                let name = std::thread::current()
                    .name()
                    .unwrap_or("a GPU test")
                    .to_string();
                // Straight to fd 2: libtest's capture covers only the print
                // macros. One write per skip, so parallel tests do not
                // interleave within a line.
                let line = format!("SKIPPED {name}: no GPU adapter ({e}); AUVNAV_SKIP_GPU=1\n");
                let _ = std::io::stderr().write_all(line.as_bytes());
                None
            }
        },
    }
}
