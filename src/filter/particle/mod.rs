//! The particle filters (chapter 5.3): bootstrap (71)-(72) as SIR or SIS with
//! resampling, regularised (74), MCL-style likelihood injection (75),
//! auxiliary (76)-(77), and MAPR (reconstructed, see [`mapr`]), each on the
//! chapter's 10-state model or the 16-state model with gyro and
//! accelerometer bias states, running on the CPU reference backend
//! ([`crate::backend::cpu`]).
//!
//! | file | content |
//! |---|---|
//! | [`config`] | [`ParticleConfig`], [`ParticleKind`] |
//! | [`setup`] | sensor figures -> f32 kernel inputs, relative to `p_ref` |
//! | [`core`] | the shared population, weights and stages |
//! | [`depth_gate`] | the depth gate and reset of the bootstrap-type filters |
//! | [`gps_gate`] | the GPS gate and glitch logic (runs of agreeing fixes, undo) |
//! | [`bootstrap`], [`regularized`], [`mcl`], [`auxiliary`], [`mapr`] | each filter's stages |
//! | [`plan`] | [`plan::UpdatePlan`]: each kind's stages after the weighting, their order, streams and step values (one description, two engines) |
//! | [`staged`] | the CPU engine of a plan |
//! | [`filter`] | [`ParticleFilter`], the [`Filter`] implementation |
//! | [`stage_clock`] | the bench's optional clock of the filter's own stages |
//! | [`epf`], [`upf`] | the EPF and UPF of 5.3.6 (80): a Kalman filter per particle as its proposal ([`epf::HybridFilter`], f64, CPU) |
//! | [`epf_step`], [`epf_kalman`], [`epf_bank`] | their per-particle proposal draw and weight (f64, generic sizes), one particle's EKF step, the store of Gaussians and mixture moments |
//!
//! Build one with [`build_particle_filter`] (what `auvnav run --filter
//! bootstrap|regularized|mcl|auxiliary|mapr|rbpf` calls) or
//! [`ParticleFilter::new`]; the EPF and UPF with [`epf::build`] (`--filter
//! epf|upf`).

pub mod auxiliary;
pub mod bootstrap;
pub mod config;
pub mod core;
pub mod depth_gate;
pub mod epf;
pub mod epf_bank;
pub mod epf_kalman;
pub mod epf_step;
pub mod filter;
pub mod gps_gate;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod mapr;
pub mod mcl;
pub mod plan;
pub mod rbpf;
pub mod rbpf_stages;
pub mod regularized;
pub mod setup;
pub mod stage_clock;
pub mod staged;
pub mod upf;

pub use config::{
    EpfParams, ErrorSigmas, MaprParams, MaprRoughen, ParticleConfig, ParticleKind, RbpfParams,
    ResamplePolicy,
};
pub use filter::ParticleFilter;
#[cfg(feature = "gpu")]
pub use gpu::{GpuParticleBatch, GpuParticleFilter, GpuRbpfFilter};

use crate::filter::api::Filter;
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::log::MissionMeta;
use crate::Result;

/// Build the particle filter `kind` with the particle parameters `pcfg`, the
/// shared filter parameters `fcfg`, the initial state `init`, the log's
/// sensor figures `meta` and the Philox seed `seed`.
pub fn build_particle_filter(
    kind: ParticleKind,
    pcfg: &ParticleConfig,
    fcfg: &FilterConfig,
    init: &InitialState,
    meta: &MissionMeta,
    seed: u64,
) -> Result<Box<dyn Filter>> {
    Ok(Box::new(ParticleFilter::new(
        kind, pcfg, fcfg, init, meta, seed,
    )?))
}
