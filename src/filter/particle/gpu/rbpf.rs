//! [`GpuRbpfFilter`]: the Rao-Blackwellised particle filter
//! ([`crate::filter::particle::rbpf`]) with its population resident on the
//! GPU.
//!
//! The prediction is the filter's cost: every IMU step moves each
//! particle's attitude and Kalman mean and its 45-element covariance
//! (`shaders/rbpf_propagate.wgsl`, about 600 flops per particle and step at
//! 100 Hz). It runs on the device, batched: the IMU steps between two
//! measurements (or estimates) are queued on the host
//! ([`ParticleCore::deferred`]) and propagated in one submission per
//! [`super::batch::IMU_CAPACITY`] steps. The measurement-rate stages are
//! the CPU filter's own update logic ([`ParticleFilter::update_with`])
//! over the device's per-particle stages ([`DeviceStages`]: the gate's dry
//! run and the Kalman updates by `rbpf_update.wgsl`, the compass
//! likelihood by `weight.wgsl`, both stores' gather by the host's
//! ancestors, the Liu-West move by `rbpf_kernel.wgsl`, the population's
//! error-space moments (the Liu-West kernel's constants, the estimate) by
//! `error_moments.wgsl` and `reduce.wgsl`, the estimate's mean covariance
//! by `reduce.wgsl`), so the population stays on the device and the host
//! sees N-word vectors (log-weights, weights, NIS, likelihoods, ancestors)
//! and the moments' 141 words ([`DeviceStages`]'s module docs say what
//! moves when; on a software adapter the moments are reduced on the host
//! by default, [`GpuRbpfFilter::set_moments_on_device`]).
//!
//! Same Philox streams and step counters as the CPU filter (the host's
//! [`ParticleCore`] numbers the IMU steps, the kernels draw them), and the
//! kernels do the CPU's f32 operations in its order, so the two filters
//! agree to the bit on a driver that fuses no multiply-add (lavapipe;
//! `tests/gpu_rbpf_kernels.rs`, `tests/gpu_error_moments.rs`,
//! `tests/gpu_rbpf_mission.rs`).
//!
//! Not yet on the device: the resampling's ancestors (drawn on the host
//! from the N weights), the compass's tempering exponents (over the N
//! likelihoods read back), the GPS
//! glitch test's position moments (the state read back on a rejected fix);
//! B > 1 batches.

use std::sync::Mutex;

use super::rbpf_stages::{DeviceStages, Traffic};
use crate::backend::gpu::kernels::Kernels;
use crate::backend::gpu::layout::SegmentKeys;
use crate::filter::api::ParticleStats;
use crate::filter::api::{Estimate, Filter, FilterStats, Measurement, Snapshot, UpdateOutcome};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::filter::particle::config::{ParticleConfig, ParticleKind};
use crate::filter::particle::core::ParticleCore;
use crate::filter::particle::filter::ParticleFilter;
use crate::log::{ImuRow, MissionMeta};
use crate::{Error, Result};

/// The snapshot kind of [`GpuRbpfFilter`].
const SNAPSHOT_KIND: &str = "rbpf@gpu";

#[derive(Debug)]
struct Inner {
    cpu: ParticleFilter,
    dev: DeviceStages,
}

/// The Rao-Blackwellised filter with its population on the GPU (see the
/// module docs).
#[derive(Debug)]
pub struct GpuRbpfFilter {
    inner: Mutex<Inner>,
    /// The CPU filter's counters as of the last call that changed them.
    stats: FilterStats,
    t: f64,
}

impl Inner {
    fn core(&mut self) -> &mut ParticleCore {
        self.cpu.core_mut()
    }

    /// Propagates the queued IMU steps on the device (nothing to do
    /// without queued steps).
    fn flush(&mut self) -> Result<()> {
        let steps = match self.core().deferred.as_mut() {
            Some(q) if !q.is_empty() => std::mem::take(q),
            _ => return Ok(()),
        };
        let g = self.cpu.core().setup.g as f32;
        self.dev.propagate(self.cpu.core(), &steps, g)
    }

    /// Before a call that applies the reference moves an estimate decided
    /// to the host's particle store: the same moves on the device's.
    fn before_settle(&mut self) -> Result<()> {
        let moves = self.cpu.pending_shifts();
        self.dev.shift_reference(&moves)
    }

    /// The estimate: the population's moments and the mean Kalman
    /// covariance, both reduced on the device.
    fn estimate(&mut self) -> Result<Estimate> {
        self.flush()?;
        let Inner { cpu, dev } = self;
        if !cpu.pending_shifts().is_empty() {
            // the move is then decided on the host's store (rare: two
            // estimates with no call between)
            crate::filter::particle::rbpf_stages::RbpfStages::state_to_host(dev, cpu.core_mut())?;
        }
        let (m, mean_p) = dev.estimate_reads(cpu.core_mut())?;
        Ok(cpu.estimate_from(m, &mean_p))
    }

    /// The population and covariances current on the host (the snapshot's
    /// reads).
    fn read_back(&mut self) -> Result<()> {
        self.flush()?;
        let Inner { cpu, dev } = self;
        let core = cpu.core_mut();
        crate::filter::particle::rbpf_stages::RbpfStages::state_to_host(dev, core)?;
        dev.pull_covariances(core)
    }
}

impl GpuRbpfFilter {
    /// The Rao-Blackwellised filter with `pcfg`, `fcfg`, starting at
    /// `init`, sensor figures `meta`, Philox seed `seed` (the CPU
    /// filter's arguments), on the shared GPU context. Errors without an
    /// adapter.
    pub fn new(
        pcfg: &ParticleConfig,
        fcfg: &FilterConfig,
        init: &InitialState,
        meta: &MissionMeta,
        seed: u64,
    ) -> Result<GpuRbpfFilter> {
        let mut cpu = ParticleFilter::new(ParticleKind::Rbpf, pcfg, fcfg, init, meta, seed)?;
        cpu.core_mut().move_to_device();
        let (ctx, k) = Kernels::shared()?;
        let n = u32::try_from(pcfg.particles)
            .map_err(|_| Error::param("particles", "more than 2^32 - 1 particles"))?;
        let keys = SegmentKeys::filters(seed, pcfg.filter_index);
        let dev = DeviceStages::new(ctx, k, n, keys)?;
        let stats = cpu.stats().clone();
        let t = cpu.time();
        Ok(GpuRbpfFilter {
            inner: Mutex::new(Inner { cpu, dev }),
            stats,
            t,
        })
    }

    fn inner(&mut self) -> &mut Inner {
        self.inner.get_mut().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `f` on the CPU half, then copies its counters and clock.
    fn with_cpu<R>(&mut self, f: impl FnOnce(&mut Inner) -> Result<R>) -> Result<R> {
        let inner = self.inner();
        let r = f(inner);
        let (stats, t) = (inner.cpu.stats().clone(), inner.cpu.time());
        self.stats = stats;
        self.t = t;
        r
    }

    fn locked(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Where the population's moments are reduced (see
    /// [`DeviceStages::set_moments_on_device`]; on by default on a
    /// hardware GPU, off on a software adapter).
    pub fn set_moments_on_device(&mut self, on: bool) {
        self.inner().dev.set_moments_on_device(on);
    }

    /// The words moved between host and device and the round trips so far
    /// ([`Traffic`]).
    pub fn traffic(&self) -> Traffic {
        self.locked().dev.traffic()
    }
}

impl Filter for GpuRbpfFilter {
    fn name(&self) -> &str {
        ParticleKind::Rbpf.name()
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn predict(&mut self, imu: &ImuRow, dt: f64) -> Result<()> {
        self.predict_batch(&[(*imu, dt)])
    }

    fn predict_batch(&mut self, imu: &[(ImuRow, f64)]) -> Result<()> {
        self.with_cpu(|i| {
            i.before_settle()?;
            i.cpu.predict_batch(imu)
        })
    }

    fn predict_across(&mut self, imu: &[(ImuRow, f64)], from: f64, to: f64) -> Result<()> {
        self.with_cpu(|i| {
            i.before_settle()?;
            i.cpu.predict_across(imu, from, to)
        })
    }

    fn update(&mut self, m: &Measurement<'_>) -> Result<UpdateOutcome> {
        self.with_cpu(|i| {
            i.flush()?;
            i.before_settle()?;
            let Inner { cpu, dev } = i;
            cpu.update_with(m, dev)
        })
    }

    /// The estimate after propagating the queued steps: the particle
    /// state read back, the mean Kalman covariance reduced on the device;
    /// a failed device round trip is noted in the counters and the estimate
    /// is the one of the population as last read back.
    fn estimate(&self) -> Estimate {
        let mut inner = self.locked();
        match inner.estimate() {
            Ok(e) => e,
            Err(e) => {
                inner
                    .core()
                    .stats
                    .note(format!("rbpf@gpu: estimate read-back failed: {e}"));
                inner.cpu.estimate()
            }
        }
    }

    fn stats(&self) -> &FilterStats {
        &self.stats
    }

    fn particle_stats(&self) -> Option<ParticleStats> {
        Some(self.locked().cpu.particle_stats().clone())
    }

    /// The CPU filter's snapshot payload after propagating the queued
    /// steps, kind `rbpf@gpu` (as the other GPU filters', a CPU filter
    /// refuses it and this one refuses a CPU snapshot, though here the
    /// populations are the same bits on lavapipe).
    fn snapshot(&self) -> Result<Snapshot> {
        let mut inner = self.locked();
        inner.read_back()?;
        let s = inner.cpu.snapshot()?;
        Ok(Snapshot {
            kind: SNAPSHOT_KIND.to_string(),
            ..s
        })
    }

    fn restore(&mut self, s: &Snapshot) -> Result<()> {
        if s.kind != SNAPSHOT_KIND {
            return Err(Error::param(
                "snapshot",
                format!(
                    "a `{}` snapshot; this filter restores `{SNAPSHOT_KIND}` snapshots only",
                    s.kind
                ),
            ));
        }
        let cpu_kind = Snapshot {
            kind: ParticleKind::Rbpf.name().to_string(),
            ..s.clone()
        };
        self.with_cpu(|i| {
            i.flush()?;
            i.cpu.restore(&cpu_kind)?;
            i.core().move_to_device();
            i.dev.host_replaced();
            Ok(())
        })
    }

    fn fork(&self) -> Result<Box<dyn Filter>> {
        Err(Error::param(
            "fork",
            "the GPU particle filter cannot be forked (its state is on the device)",
        ))
    }
}

/// The GPU filter of `kind` behind the [`Filter`] trait, as `auvnav run
/// --backend gpu` builds it: [`GpuRbpfFilter`] for the Rao-Blackwellised
/// filter, [`super::GpuParticleFilter`] for the others (an error for a kind
/// without a GPU path).
pub fn gpu_filter(
    kind: ParticleKind,
    pcfg: &ParticleConfig,
    fcfg: &FilterConfig,
    init: &InitialState,
    meta: &MissionMeta,
    seed: u64,
) -> Result<Box<dyn Filter>> {
    Ok(match kind {
        ParticleKind::Rbpf => Box::new(GpuRbpfFilter::new(pcfg, fcfg, init, meta, seed)?),
        _ => Box::new(super::GpuParticleFilter::new(
            kind, pcfg, fcfg, init, meta, seed,
        )?),
    })
}
