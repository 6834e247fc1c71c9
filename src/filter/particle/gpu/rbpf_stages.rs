//! [`DeviceStages`]: the Rao-Blackwellised filter's per-particle stages
//! ([`RbpfStages`]) on the GPU, with the population resident on the device.
//!
//! What lives where:
//! - the Kalman covariances (45 words a particle) stay on the device: the
//!   propagation (`rbpf_propagate.wgsl`), the gate's dry run with the
//!   Kalman update (`rbpf_update.wgsl`, one pass, undone from the spare
//!   buffers when the gate rejects) and the resampling's gather
//!   (`resample.wgsl`'s `gather`, by the host's ancestors) change them
//!   there; an estimate reads back only their weighted mean
//!   (`gpu::reduce::WeightedMeans`, 46 words), a snapshot or an edit on
//!   the host the whole store;
//! - the particle state (16 words: attitude, gyro bias, Kalman means) is
//!   changed on the device by those stages, the reference moves
//!   (`shift_positions`) and the Liu-West move (`rbpf_kernel.wgsl`), and
//!   read there by the compass likelihood (`weight.wgsl`) and by the
//!   error-space moments (`gpu::error_moments`, twin of
//!   `cpu::error_moments`: the Liu-West kernel's constants and the
//!   estimate take its 141 words, and the estimate's reference move its
//!   mean position; on a software adapter they are reduced on the host
//!   by default instead, over the state read back, see
//!   [`DeviceStages::set_moments_on_device`]); it comes to the host (16
//!   words a particle) only when
//!   the host reads it otherwise (the GPS glitch test on a rejected fix,
//!   an estimate's reference move with an earlier one pending, a
//!   snapshot) or edits it (a reset), and an edit goes back before the
//!   next device stage;
//! - the log-weights, weights and ancestors (N words each) are the host's:
//!   an update reads back the N NIS values and N log-likelihoods (one round
//!   trip), the compass the N log-likelihoods, a resampling uploads the N
//!   ancestors, the moments (at an estimate, before a Liu-West move) the N
//!   weights.
//!
//! So the update logic (gate decision, tempering exponents, normalisation,
//! resampling decision and ancestors, Liu-West kernel constants) is the
//! CPU filter's own code on N-word vectors, and the device's kernels are
//! the CPU twins' operations in their order: on a driver that fuses no
//! multiply-add (lavapipe) the GPU filter gives the CPU filter's bits.
//! Before this engine every measurement moved the whole population both
//! ways (61 N words each way); [`Traffic`] counts what moves now (about
//! 2.6 N words a measurement on the quick mission, `tests/gpu_rbpf_mission.rs`).
//!
//! Pseudo-range epochs run on the device too (`rbpf_update_pseudoranges`:
//! each particle linearised at its Kalman mean in the kernel); an epoch of
//! more satellites than the kernel holds (12) runs on the host: the
//! population comes back, the host's stages update it, and it goes back
//! before the next device stage.

use crate::backend::cpu::error_moments::assemble;
use crate::backend::cpu::estimate::{argmax, tree_reduce, Moments};
use crate::backend::cpu::kf::NSYM;
use crate::backend::cpu::kf_store::weighted_mean_from;
use crate::backend::cpu::propagate::ImuStep;
use crate::backend::cpu::rbpf_kernel::RbpfKernel;
use crate::backend::cpu::rbpf_update::RbpfObs;
use crate::backend::cpu::weight::WeightInput;
use crate::backend::gpu::context::{GpuBuffer, GpuContext};
use crate::backend::gpu::error_moments::ErrorMoments;
use crate::backend::gpu::kernels::{KernelId, Kernels, Step};
use crate::backend::gpu::layout::{Dims, KernelParams, SegmentKeys};
use crate::backend::gpu::rbpf::{
    RbpfKernelMove, RbpfMeasurement, RbpfMove, RbpfPropagate, RbpfUpdate, RBPF_COMPONENTS,
};
use crate::backend::gpu::reduce::{ReduceOp, Reduction, WeightedMeans};
use crate::backend::gpu::resample::Gather;
use crate::backend::gpu::weight::Weight;
use crate::filter::particle::core::ParticleCore;
use crate::filter::particle::rbpf_stages::{no_covariances, HostStages, RbpfStages};
use crate::particles::state::IQ;
use crate::{Error, Result};

use super::batch::IMU_CAPACITY;
use super::transfer::Mirror;
pub use super::transfer::Traffic;

/// A Kalman update the device applied with the gate's dry run, before the
/// gate decided (see [`DeviceStages`]'s `min_nis`): the measurement's rows
/// and each particle's log-likelihood; the population before it is in the
/// spare buffers.
#[derive(Debug)]
struct Speculation {
    rows: RbpfMeasurement,
    loglik: Vec<f32>,
}

/// The Rao-Blackwellised filter's stages on the device (see the module
/// docs), for one filter of `n` particles.
#[derive(Debug)]
pub struct DeviceStages {
    ctx: &'static GpuContext,
    k: &'static Kernels,
    n: u32,
    state: GpuBuffer,
    cov: GpuBuffer,
    cov_spare: GpuBuffer,
    /// Each particle's log-likelihood of the latest measurement (cleared
    /// before each; the Kalman update's `logw` binding and the compass
    /// weight's), read back for the host to add.
    loglik: GpuBuffer,
    ancestors: GpuBuffer,
    weights: GpuBuffer,
    wsum: Reduction,
    kf_means: WeightedMeans,
    /// The population's error-space moments under `weights`.
    moments: ErrorMoments,
    /// Whether [`Self::set_moments_on_device`] is on.
    moments_on_device: bool,
    /// Read-back staging on the device: the gate's NIS and likelihoods
    /// (2 N), or the moments' words (weight sum, reference quaternion,
    /// means, error covariance; with an estimate the Kalman covariances'
    /// mean: 5 + 16 + 120 + 45), or on the host route the Kalman words and
    /// the state (46 + 16 N).
    out: GpuBuffer,
    state_spare: GpuBuffer,
    speculation: Option<Speculation>,
    prop: RbpfPropagate,
    update: RbpfUpdate,
    weight: Weight,
    gather: Gather,
    gather_state: Gather,
    kernel: RbpfKernelMove,
    shift: Step,
    shifts: GpuBuffer,
    state_at: Mirror,
    cov_at: Mirror,
    traffic: Traffic,
}

impl DeviceStages {
    /// The device's buffers and planned stages for `n` particles keyed
    /// `keys` (the CPU filter's seed and index); the population comes from
    /// the host before the first stage.
    pub fn new(
        ctx: &'static GpuContext,
        k: &'static Kernels,
        n: u32,
        keys: SegmentKeys,
    ) -> Result<DeviceStages> {
        let words = u64::from(n);
        let state = ctx.storage("rbpf state", words * u64::from(RBPF_COMPONENTS))?;
        let cov = ctx.storage("rbpf covariances", words * NSYM as u64)?;
        let cov_spare = ctx.storage("rbpf covariances (gathered)", words * NSYM as u64)?;
        let loglik = ctx.storage("rbpf log-likelihoods", words)?;
        let ancestors = ctx.storage("rbpf ancestors", words)?;
        let weights = ctx.storage("rbpf weights", words)?;
        let wsum = Reduction::new(ctx, k, ReduceOp::Sum, &weights, n, 1)?;
        let kf_means = WeightedMeans::new(
            ctx,
            k,
            &weights,
            wsum.result_or(&weights),
            &cov,
            n,
            1,
            NSYM as u32,
        )?;
        let moments = ErrorMoments::new(
            ctx,
            k,
            &weights,
            wsum.result_or(&weights),
            &state,
            n,
            1,
            RBPF_COMPONENTS,
        )?;
        let (m, pairs) = moments.words();
        let out = ctx.storage(
            "rbpf read-back",
            (2 * words)
                .max(u64::from(5 + m + pairs) + NSYM as u64)
                .max(NSYM as u64 + 1 + words * u64::from(RBPF_COMPONENTS)),
        )?;
        let state_spare = ctx.storage(
            "rbpf state (before the update)",
            words * u64::from(RBPF_COMPONENTS),
        )?;
        let shifts = ctx.storage("rbpf reference shift", 3)?;
        let shift = Step::new(
            ctx,
            k,
            KernelId::ShiftPositions,
            KernelParams::particle_move(Dims::elementwise(n, 1)?, keys, 0, RBPF_COMPONENTS),
            &[&state, &shifts],
        )?;
        let prop = RbpfPropagate::new(ctx, k, &state, &cov, n, 1, keys, IMU_CAPACITY as u32)?;
        let update = RbpfUpdate::new(ctx, k, &state, &cov, &loglik, n, 1)?;
        let weight = Weight::new(ctx, k, &state, &loglik, n, 1)?;
        let gather = Gather::new(ctx, k, &ancestors, &cov, &cov_spare, n, 1, NSYM as u32)?;
        let gather_state = Gather::new(
            ctx,
            k,
            &ancestors,
            &state,
            &state_spare,
            n,
            1,
            RBPF_COMPONENTS,
        )?;
        let kernel = RbpfKernelMove::new(ctx, k, &state, n, 1, keys)?;
        Ok(DeviceStages {
            ctx,
            k,
            n,
            state,
            cov,
            cov_spare,
            loglik,
            ancestors,
            weights,
            wsum,
            kf_means,
            moments,
            moments_on_device: !ctx.adapter_info().software,
            out,
            state_spare,
            speculation: None,
            prop,
            update,
            weight,
            gather,
            gather_state,
            kernel,
            shift,
            shifts,
            state_at: Mirror::HOST,
            cov_at: Mirror::HOST,
            traffic: Traffic::default(),
        })
    }

    /// The words moved and round trips waited for so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }

    /// The host's population and covariances are the filter's (after a
    /// restore): the device gets them before its next stage.
    pub fn host_replaced(&mut self) {
        self.state_at = Mirror::HOST;
        self.cov_at = Mirror::HOST;
    }

    /// The reference moves `moves` (m, NED, in order) that the host is
    /// about to apply to its particle store (`position += -d`, f32): the
    /// device's positions move by the same operations
    /// (`jitter.wgsl::shift_positions`, twin `Particles::shift_positions`),
    /// 3 words up a move, unless the host's store is the newer one (then
    /// it goes up shifted). A stale host copy may be shifted too: a
    /// read-back replaces it whole.
    pub fn shift_reference(&mut self, moves: &[[f32; 3]]) -> Result<()> {
        self.settle()?;
        if self.state_at.host_newer {
            return Ok(());
        }
        for d in moves {
            self.traffic
                .write(self.ctx, &self.shifts, &[-d[0], -d[1], -d[2]])?;
            let mut rec = self.ctx.recorder();
            self.shift.record(self.ctx, self.k, &mut rec)?;
            self.ctx.submit(rec)?;
        }
        Ok(())
    }

    fn len(&self) -> usize {
        self.n as usize
    }

    /// Uploads what the host changed since the device last had it.
    fn push(&mut self, core: &ParticleCore) -> Result<()> {
        self.settle()?;
        if self.state_at.host_newer {
            let rows: Vec<f32> = (0..RBPF_COMPONENTS as usize)
                .flat_map(|c| core.p.comp(c).iter().copied())
                .collect();
            self.traffic.write(self.ctx, &self.state, &rows)?;
            self.state_at.host_newer = false;
        }
        if self.cov_at.host_newer {
            let (kf, _) = core.kf.as_ref().ok_or_else(|| no_covariances("upload"))?;
            let rows: Vec<f32> = (0..NSYM).flat_map(|e| kf.elem(e).iter().copied()).collect();
            self.traffic.write(self.ctx, &self.cov, &rows)?;
            self.cov_at.host_newer = false;
        }
        Ok(())
    }

    /// Reads the particle store back when the device's is newer.
    fn pull_state(&mut self, core: &mut ParticleCore) -> Result<()> {
        self.settle()?;
        if self.state_at.host_current {
            return Ok(());
        }
        let n = self.len();
        let rec = self.ctx.recorder();
        let rows: Vec<f32> =
            self.traffic
                .read(self.ctx, rec, &self.state, n * RBPF_COMPONENTS as usize)?;
        self.state_read_back(core, &rows);
        Ok(())
    }

    /// The device's state rows `rows` (16 of N) into the host's store,
    /// which is then current.
    fn state_read_back(&mut self, core: &mut ParticleCore, rows: &[f32]) {
        for (c, row) in rows.chunks_exact(self.len()).enumerate() {
            core.p.comp_mut(c).copy_from_slice(row);
        }
        self.state_at.host_current = true;
    }

    /// Reads the covariances back when the device's are newer (an
    /// estimate, a snapshot, an edit on the host).
    pub fn pull_covariances(&mut self, core: &mut ParticleCore) -> Result<()> {
        self.settle()?;
        if self.cov_at.host_current {
            return Ok(());
        }
        let n = self.len();
        let rec = self.ctx.recorder();
        let rows: Vec<f32> = self.traffic.read(self.ctx, rec, &self.cov, n * NSYM)?;
        let (kf, _) = core
            .kf
            .as_mut()
            .ok_or_else(|| no_covariances("read-back"))?;
        for (dst, row) in kf.elements_mut().into_iter().zip(rows.chunks_exact(n)) {
            dst.copy_from_slice(row);
        }
        self.cov_at.host_current = true;
        Ok(())
    }

    /// The population's moments (and, for an estimate, the weighted mean
    /// of the Kalman covariances, twin of
    /// [`crate::backend::cpu::kf_store::KfStore::weighted_mean`]) reduced
    /// on the device under `core.w`, in one round trip: the N weights and
    /// the reference particle's index up; the weight sum, the reference's
    /// quaternion, the means, the error covariance (and the 45 Kalman
    /// words) down, `gpu::error_moments::ErrorMoments`, twin of
    /// [`ParticleCore::error_moments`]. The state stays on the device.
    fn read_moments(
        &mut self,
        core: &mut ParticleCore,
        kalman: bool,
    ) -> Result<(Moments, Option<[f32; NSYM]>)> {
        self.push(core)?;
        if !self.moments_on_device {
            return self.read_moments_on_host(core, kalman);
        }
        self.traffic.write(self.ctx, &self.weights, &core.w)?;
        let best = argmax(&core.w);
        self.traffic
            .write(self.ctx, self.moments.reference(), &[best as u32])?;
        let mut rec = self.ctx.recorder();
        self.wsum.record(self.ctx, self.k, &mut rec)?;
        self.moments.record(self.ctx, self.k, &mut rec)?;
        let (m, pairs) = self.moments.words();
        let (m, pairs) = (m as usize, pairs as usize);
        // out: [wsum][reference quaternion (4)][means (m)][pairs][Kalman (45)]
        let wsum = self.wsum.result_or(&self.weights);
        self.ctx.copy(&mut rec, wsum, 0, &self.out, 0, 4)?;
        let n = self.n as u64;
        for k in 0..4u64 {
            let at = 4 * ((IQ as u64 + k) * n + best as u64);
            self.ctx
                .copy(&mut rec, &self.state, at, &self.out, 4 * (1 + k), 4)?;
        }
        let means_at = 5usize;
        let cov_at = means_at + m;
        let kf_at = cov_at + pairs;
        self.ctx.copy(
            &mut rec,
            self.moments.means(),
            0,
            &self.out,
            4 * means_at as u64,
            4 * m as u64,
        )?;
        self.ctx.copy(
            &mut rec,
            self.moments.cov(),
            0,
            &self.out,
            4 * cov_at as u64,
            4 * pairs as u64,
        )?;
        let mut words = kf_at;
        if kalman {
            self.kf_means.record(self.ctx, self.k, &mut rec)?;
            let bytes = 4 * NSYM as u64;
            self.ctx.copy(
                &mut rec,
                self.kf_means.means(),
                0,
                &self.out,
                4 * kf_at as u64,
                bytes,
            )?;
            words += NSYM;
        }
        let out: Vec<f32> = self.traffic.read(self.ctx, rec, &self.out, words)?;
        let q_ref = [out[1], out[2], out[3], out[4]];
        let moments = assemble(out[0], &out[means_at..cov_at], &out[cov_at..kf_at], q_ref);
        let kalman_mean =
            kalman.then(|| weighted_mean_from(&out[..1], || out[kf_at..kf_at + NSYM].to_vec()));
        Ok((moments, kalman_mean))
    }

    /// `read_moments` with the moments reduced on the host
    /// ([`ParticleCore::error_moments`], the same bits): the state rows
    /// come back (16 N words, unless the host's are current) with, for an
    /// estimate, the Kalman covariances' weighted mean, in one round trip.
    fn read_moments_on_host(
        &mut self,
        core: &mut ParticleCore,
        kalman: bool,
    ) -> Result<(Moments, Option<[f32; NSYM]>)> {
        let pull = !self.state_at.host_current;
        let mut rec = self.ctx.recorder();
        let mut words = 0usize;
        if kalman {
            self.traffic.write(self.ctx, &self.weights, &core.w)?;
            self.wsum.record(self.ctx, self.k, &mut rec)?;
            self.kf_means.record(self.ctx, self.k, &mut rec)?;
            let bytes = 4 * NSYM as u64;
            self.ctx
                .copy(&mut rec, self.kf_means.means(), 0, &self.out, 0, bytes)?;
            let wsum = self.wsum.result_or(&self.weights);
            self.ctx.copy(&mut rec, wsum, 0, &self.out, bytes, 4)?;
            words = NSYM + 1;
        }
        let head = words;
        if pull {
            let state_bytes = self.state.bytes();
            self.ctx.copy(
                &mut rec,
                &self.state,
                0,
                &self.out,
                4 * head as u64,
                state_bytes,
            )?;
            words += self.len() * RBPF_COMPONENTS as usize;
        }
        if words == 0 {
            return Ok((core.error_moments(), None));
        }
        let out: Vec<f32> = self.traffic.read(self.ctx, rec, &self.out, words)?;
        if pull {
            self.state_read_back(core, &out[head..]);
        }
        let kalman_mean =
            kalman.then(|| weighted_mean_from(&out[NSYM..NSYM + 1], || out[..NSYM].to_vec()));
        Ok((core.error_moments(), kalman_mean))
    }

    /// Where the population's moments are reduced: on the device (the
    /// default on a hardware GPU: 141 words come back instead of the 16 N
    /// state words) or on the host over the state read back (the default
    /// on a software adapter, whose device memory is host memory, so the
    /// read-back is a copy, and whose workgroup barriers make the
    /// reduction's kernels slow: measured on lavapipe at N = 1000, 5-8 ms a
    /// reduction on the device against a fraction of a millisecond for the
    /// read-back and the host's). The same bits either way where the
    /// kernels round as their twins (lavapipe).
    pub fn set_moments_on_device(&mut self, on: bool) {
        self.moments_on_device = on;
    }

    /// What an estimate needs from the device, in one round trip: the
    /// population's moments and the weighted mean of the Kalman
    /// covariances (packed), both under `core.w` (see `read_moments`).
    pub fn estimate_reads(&mut self, core: &mut ParticleCore) -> Result<(Moments, [f32; NSYM])> {
        let (m, kalman) = self.read_moments(core, true)?;
        let kalman = kalman.ok_or_else(|| no_covariances("estimate"))?;
        Ok((m, kalman))
    }

    /// Undoes a Kalman update applied ahead of a gate that then did not
    /// take it (the population back from the spare buffers, no wait).
    fn settle(&mut self) -> Result<()> {
        if self.speculation.take().is_none() {
            return Ok(());
        }
        let mut rec = self.ctx.recorder();
        let (sb, cb) = (self.state.bytes(), self.cov.bytes());
        self.ctx
            .copy(&mut rec, &self.state_spare, 0, &self.state, 0, sb)?;
        self.ctx
            .copy(&mut rec, &self.cov_spare, 0, &self.cov, 0, cb)?;
        self.ctx.submit(rec)
    }

    /// Records the Kalman update of the rows last set into the cleared
    /// log-likelihood buffer (the kernel adds each particle's
    /// log-likelihood to it; the host then adds it to its log-weights as
    /// the CPU twin does), and the
    /// copies of the NIS and likelihoods into the read-back buffer; with
    /// `backup`, the population is first copied to the spare buffers.
    fn record_update(&self, backup: bool) -> Result<crate::backend::gpu::context::Recorder> {
        let mut rec = self.ctx.recorder();
        if backup {
            let (sb, cb) = (self.state.bytes(), self.cov.bytes());
            self.ctx
                .copy(&mut rec, &self.state, 0, &self.state_spare, 0, sb)?;
            self.ctx
                .copy(&mut rec, &self.cov, 0, &self.cov_spare, 0, cb)?;
        }
        self.ctx.clear(&mut rec, &self.loglik);
        self.update.record(self.ctx, self.k, &mut rec)?;
        let nb = self.loglik.bytes();
        self.ctx
            .copy(&mut rec, self.update.nis(), 0, &self.out, 0, nb)?;
        self.ctx
            .copy(&mut rec, &self.loglik, 0, &self.out, nb, nb)?;
        Ok(rec)
    }

    /// Propagates `steps` (sigmas already scaled) on the device, in
    /// dispatches of [`IMU_CAPACITY`] steps, gravity `g` (m/s^2).
    pub fn propagate(&mut self, core: &ParticleCore, steps: &[ImuStep], g: f32) -> Result<()> {
        if steps.is_empty() {
            return Ok(());
        }
        self.push(core)?;
        for batch in steps.chunks(IMU_CAPACITY) {
            self.prop.set_batch(self.ctx, batch, false, g)?;
            let mut rec = self.ctx.recorder();
            self.prop.record(self.ctx, self.k, &mut rec)?;
            self.ctx.submit(rec)?;
        }
        self.state_at.device_wrote();
        self.cov_at.device_wrote();
        Ok(())
    }
}

impl RbpfStages for DeviceStages {
    /// The gate's dry run and the update in one pass and one round trip:
    /// the device applies the Kalman update with the population copied to
    /// the spare buffers first and returns the N NIS values and the N
    /// likelihoods; [`RbpfStages::kalman_update`] of the same rows then
    /// only adds the likelihoods, and any other stage first puts the
    /// population back (the gate rejected it).
    fn min_nis(&mut self, core: &mut ParticleCore, obs: &RbpfObs) -> Result<f32> {
        let Some(rows) = RbpfMeasurement::from_obs(obs)? else {
            self.edit_on_host(core)?;
            return HostStages.min_nis(core, obs);
        };
        self.push(core)?;
        self.update.set(self.ctx, std::slice::from_ref(&rows))?;
        let rec = self.record_update(true)?;
        let n = self.len();
        let mut out: Vec<f32> = self.traffic.read(self.ctx, rec, &self.out, 2 * n)?;
        self.state_at.device_wrote();
        self.cov_at.device_wrote();
        let loglik = out.split_off(n);
        self.speculation = Some(Speculation { rows, loglik });
        // the host's reduction of rbpf_min_nis over the device's values
        Ok(tree_reduce(n, f32::INFINITY, f32::min, |i| out[i]))
    }

    fn kalman_update(&mut self, core: &mut ParticleCore, obs: &RbpfObs) -> Result<()> {
        let Some(rows) = RbpfMeasurement::from_obs(obs)? else {
            self.edit_on_host(core)?;
            return HostStages.kalman_update(core, obs);
        };
        let loglik = match self.speculation.take() {
            Some(s) if s.rows == rows => s.loglik,
            other => {
                self.speculation = other;
                self.push(core)?;
                self.update.set(self.ctx, std::slice::from_ref(&rows))?;
                let rec = self.record_update(false)?;
                let n = self.len();
                let out: Vec<f32> = self.traffic.read(self.ctx, rec, &self.out, 2 * n)?;
                self.state_at.device_wrote();
                self.cov_at.device_wrote();
                out[n..].to_vec()
            }
        };
        // the CPU twin's `logw[j] += ll`
        for (w, l) in core.logw.iter_mut().zip(&loglik) {
            *w += l;
        }
        Ok(())
    }

    fn loglik(&mut self, core: &mut ParticleCore, inp: &WeightInput) -> Result<Vec<f32>> {
        self.push(core)?;
        self.weight.set(self.ctx, std::slice::from_ref(inp))?;
        let n = self.len();
        let mut rec = self.ctx.recorder();
        self.ctx.clear(&mut rec, &self.loglik);
        self.weight.record(self.ctx, self.k, &mut rec)?;
        self.traffic.read(self.ctx, rec, &self.loglik, n)
    }

    fn state_to_host(&mut self, core: &mut ParticleCore) -> Result<()> {
        self.pull_state(core)
    }

    fn edit_on_host(&mut self, core: &mut ParticleCore) -> Result<()> {
        self.pull_state(core)?;
        self.pull_covariances(core)?;
        self.state_at.host_newer = true;
        self.cov_at.host_newer = true;
        Ok(())
    }

    /// The ancestors drawn on the host from `core.w` (N words up), both
    /// stores gathered by them on the device (into the spare buffers and
    /// copied back); nothing comes back.
    fn resample(&mut self, core: &mut ParticleCore) -> Result<()> {
        if !core.population_on_device() {
            return Err(Error::Other(
                "rbpf@gpu: the population is not marked as the device's".into(),
            ));
        }
        // both stores must be on the device before they are gathered
        self.push(core)?;
        core.resample_all()?;
        self.traffic
            .write(self.ctx, &self.ancestors, &core.ancestors)?;
        let mut rec = self.ctx.recorder();
        self.gather.record(self.ctx, self.k, &mut rec, true)?;
        self.gather_state.record(self.ctx, self.k, &mut rec, true)?;
        let (cb, sb) = (self.cov.bytes(), self.state.bytes());
        self.ctx
            .copy(&mut rec, &self.cov_spare, 0, &self.cov, 0, cb)?;
        self.ctx
            .copy(&mut rec, &self.state_spare, 0, &self.state, 0, sb)?;
        self.ctx.submit(rec)?;
        self.state_at.device_wrote();
        self.cov_at.device_wrote();
        Ok(())
    }

    /// Reduced on the device, see `read_moments` (N + 1 words up, 5 +
    /// nx + pairs down).
    fn moments(&mut self, core: &mut ParticleCore) -> Result<Moments> {
        Ok(self.read_moments(core, false)?.0)
    }

    /// The kernel's constants up (48 words), the move on the device.
    fn kernel_move(&mut self, core: &mut ParticleCore, k: &RbpfKernel, step: u32) -> Result<()> {
        self.push(core)?;
        self.traffic.words_up += (std::mem::size_of::<RbpfMove>() / 4) as u64;
        self.kernel.set(self.ctx, std::slice::from_ref(k), step)?;
        let mut rec = self.ctx.recorder();
        self.kernel.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        self.state_at.device_wrote();
        Ok(())
    }
}
