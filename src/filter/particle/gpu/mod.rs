//! The particle filters on the GPU: [`GpuParticleBatch`] (`B` filters x `N`
//! particles, state on the device) and [`GpuParticleFilter`], one filter of
//! it behind the [`crate::filter::Filter`] trait, and [`GpuRbpfFilter`], the
//! Rao-Blackwellised filter with its population on the device.

pub mod auxiliary;
pub mod batch;
pub mod build;
pub mod filter;
pub mod gate;
pub mod inject;
pub mod mapr;
pub mod rbpf;
pub mod rbpf_stages;
pub mod readback;
pub mod regularize;
pub mod snapshot;
pub mod transfer;

pub use batch::{DebugState, DeviceCounters, GpuParticleBatch};
pub use filter::GpuParticleFilter;
pub use rbpf::{gpu_filter, GpuRbpfFilter};
