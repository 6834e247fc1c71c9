//! The GPU path: WGSL compute shaders (`shaders/`) on wgpu. [`context`] is
//! the only module that calls wgpu; the stage modules plan buffers and
//! dispatches through it and mirror the CPU twins in `backend/cpu`.
pub mod adapter;
pub mod context;
pub mod error_moments;
pub mod kernel_clock;
pub mod kernels;
pub mod layout;
pub mod oneshot;
pub mod propagate;
pub mod rbpf;
pub mod rbpf_measurement;
pub mod reduce;
pub mod resample;
pub mod residual;
pub mod scan;
pub mod shaders;
pub mod weight;

pub use adapter::{
    gpu_or_skip, AdapterPreference, AdapterReport, GpuLimits, NoAdapterRule, TransferCounts,
};
pub use context::GpuContext;
pub use kernels::Kernels;
pub use oneshot::GpuOps;
