//! What every particle filter shares: the population and its weights, the
//! position reference, the step counter, and the stages strung together
//! (propagate a batch, weigh, normalise, resample, roughen, jitter, inject,
//! re-centre, estimate). The filters ([`super::bootstrap`], ...) differ only
//! in what they do between weighing and the next prediction.
//!
//! The step counter `step` (Philox counter word 1) advances once per IMU
//! step and once per random stage of an update, so no two draws share a
//! counter; step 0 is the initial population. Each measurement update
//! reserves a block of [`UPDATE_STEPS`] values (`base + 1 ..`, its stages
//! take them in order, the unused rest is skipped), so the step after an
//! update does not depend on what the update decided (resample or not):
//! the GPU filter, which decides on the device, numbers its IMU steps on
//! the host without reading anything back.

use nalgebra::{Matrix3, SMatrix, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use super::auxiliary::AuxiliaryState;
use super::config::{ParticleConfig, ParticleKind, ResamplePolicy};
use super::setup::ParticleSetup;
use super::stage_clock::{self, FilterStage, StageClock};
use crate::backend::cpu::error_moments::error_moments;
use crate::backend::cpu::estimate::{argmax, weighted_moments, Moments};
use crate::backend::cpu::gather::gather;
use crate::backend::cpu::jitter::{gather_jitter, h_opt, jitter, Kernel};
use crate::backend::cpu::kf::NSYM;
use crate::backend::cpu::kf_store::KfStore;
use crate::backend::cpu::normalize::{normalize, normalize_ess};
use crate::backend::cpu::propagate::{propagate, ImuStep, PropagateParams};
use crate::backend::cpu::rbpf_propagate::{rbpf_propagate, RbpfPropagateParams};
use crate::backend::cpu::regularize::KernelScales;
use crate::backend::cpu::resample::{resample, ResampleParams, ResampleScratch};
use crate::backend::cpu::store::{Particles, ParticlesBits};
use crate::backend::cpu::weight::{weight, WeightInput};
use crate::backend::cpu::RngKey;
use crate::filter::api::{Estimate, FilterStats, ParticleStats};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::filter::kalman::glitch::GlitchState;
use crate::log::{ImuRow, MissionMeta};
use crate::particles::state::{IBA, IBG, IP, IQ, IV};
use crate::{Error, Result};

/// Step-counter values reserved by every measurement update (see the
/// module docs); no filter's update uses more than 4.
pub const UPDATE_STEPS: u32 = 16;

/// The shared state of a particle filter (see the module docs).
#[derive(Debug, Clone)]
pub struct ParticleCore {
    /// Which filter.
    pub kind: ParticleKind,
    /// Its parameters.
    pub pcfg: ParticleConfig,
    /// Sensor figures and the shared config.
    pub setup: ParticleSetup,
    /// Philox key material.
    pub key: RngKey,
    /// The population.
    pub p: Particles,
    /// The other (ping-pong) store.
    pub spare: Particles,
    /// Log-weights, normalised (logs of weights summing to 1).
    pub logw: Vec<f32>,
    /// Normalised weights.
    pub w: Vec<f32>,
    /// Position reference (m, NED): particle positions are offsets from it.
    pub p_ref: Vector3<f64>,
    /// Filter time (s).
    pub t: f64,
    /// Step counter (see the module docs).
    pub step: u32,
    /// Shared counters.
    pub stats: FilterStats,
    /// Particle counters.
    pub pstats: ParticleStats,
    /// The auxiliary filter's anchor and IMU steps since
    /// ([`super::auxiliary::AuxiliaryState`]); `None` for every other kind.
    pub aux: Option<AuxiliaryState>,
    /// Resampling buffers.
    pub scratch: ResampleScratch,
    /// Ancestor buffer.
    pub ancestors: Vec<u32>,
    /// Rao-Blackwellised filter: each particle's Kalman covariance (the
    /// means are in `p`'s velocity, position and accelerometer-bias slots),
    /// and its ping-pong store.
    pub kf: Option<(KfStore, KfStore)>,
    /// Rao-Blackwellised filter: per sensor name, the time of the first of
    /// the current run of gated rejections.
    pub rejected_since: std::collections::BTreeMap<String, f64>,
    /// The GPS glitch tracker ([`super::gps_gate`]).
    pub glitch: GlitchState,
    /// The bench's stage clock, `None` (off) unless asked for
    /// ([`super::stage_clock`]).
    pub clock: Option<StageClock>,
    /// True (the default): the CPU engine fuses a resampling with the move
    /// after it ([`super::staged`]); false runs the GPU's staged order.
    /// The results are the same bits either way.
    pub fused: bool,
    /// Rao-Blackwellised filter whose propagation runs on a device
    /// ([`super::gpu::GpuRbpfFilter`]): the IMU steps (sigmas scaled)
    /// queued for it instead of propagated here; `None` (the default)
    /// propagates on the CPU.
    pub deferred: Option<Vec<ImuStep>>,
}

/// The error-space covariance (`n_err x n_err`, row-major, over `[dv, dp,
/// dtheta (, db_g, db_a)]`) of an initial population: `init`'s covariance
/// in the blocks `v, p, theta` and `[initial]`'s bias sigmas in the bias
/// blocks (16-state model), each block only where `blocks` (in that order)
/// says so, zero elsewhere.
pub fn initial_error_covariance(
    model: crate::particles::state::StateModel,
    init: &InitialState,
    fcfg: &FilterConfig,
    blocks: [bool; 5],
) -> Vec<f32> {
    let n_err = model.n_err();
    let mut cov = vec![0.0f32; n_err * n_err];
    for a in 0..9 {
        for b in 0..9 {
            if blocks[a / 3] && blocks[b / 3] {
                cov[a * n_err + b] = init.cov[(a, b)] as f32;
            }
        }
    }
    if model.has_bias() {
        let si = &fcfg.initial;
        for k in 0..3 {
            if blocks[3] {
                cov[(9 + k) * n_err + 9 + k] = (si.sigma_gyro_bias * si.sigma_gyro_bias) as f32;
            }
            if blocks[4] {
                cov[(12 + k) * n_err + 12 + k] = (si.sigma_accel_bias * si.sigma_accel_bias) as f32;
            }
        }
    }
    cov
}

/// `n` particles at `init`'s velocity and attitude (position offsets zero,
/// biases zero) spread by the jitter stage at step 0 with the error
/// covariance `cov` (see [`initial_error_covariance`]).
pub fn spread_population(
    model: crate::particles::state::StateModel,
    n: usize,
    init: &InitialState,
    cov: &[f32],
    key: &RngKey,
) -> Particles {
    let mut p = Particles::zeros(model, n);
    let q = crate::attitude::quat_normalize(&init.q);
    let mut s0 = [0.0f32; 16];
    for k in 0..3 {
        s0[IV + k] = init.vel[k] as f32;
    }
    for k in 0..4 {
        s0[IQ + k] = q[k] as f32;
    }
    for i in 0..n {
        p.set(i, &s0);
    }
    let kernel = Kernel::from_covariance(cov, model.n_err(), 1.0, &[]);
    jitter(&mut p, None, &kernel, key, 0);
    p
}

/// The serialisable dynamic state (snapshot payload).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoreState {
    kind: ParticleKind,
    pcfg: ParticleConfig,
    seed: u64,
    p: ParticlesBits,
    logw: Vec<u32>,
    p_ref: [f64; 3],
    t: f64,
    step: u32,
    stats: FilterStats,
    pstats: ParticleStats,
    anchor: Option<(ParticlesBits, Vec<u32>)>,
    pending: Vec<[u32; 16]>,
    /// Reference moves decided at estimates and not yet applied.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    shifts: Vec<[u32; 3]>,
    /// Rao-Blackwellised filter: the Kalman covariances' bits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kf: Option<Vec<u32>>,
    /// Rao-Blackwellised filter: the gate's runs of rejections.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    rejected_since: std::collections::BTreeMap<String, f64>,
    /// The GPS glitch tracker.
    #[serde(default, skip_serializing_if = "is_clear")]
    glitch: GlitchState,
}

fn is_clear(g: &GlitchState) -> bool {
    *g == GlitchState::default()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn unbits(v: &[u32]) -> Vec<f32> {
    v.iter().map(|&x| f32::from_bits(x)).collect()
}

impl ParticleCore {
    /// A population of `pcfg.particles` drawn from `init` (its covariance of
    /// `[dv, dp, dtheta]`; biases, in the 16-state model, from zero with
    /// `[initial]`'s bias sigmas) with the jitter stage at step 0.
    pub fn new(
        kind: ParticleKind,
        pcfg: &ParticleConfig,
        fcfg: &FilterConfig,
        init: &InitialState,
        meta: &MissionMeta,
        seed: u64,
    ) -> Result<Self> {
        pcfg.validate()?;
        init.validate()?;
        let setup = ParticleSetup::new(meta, fcfg)?;
        let n = pcfg.particles;
        let key = RngKey {
            seed,
            filter: pcfg.filter_index,
        };
        let (p, kf) = if kind == ParticleKind::Rbpf {
            let (p, kf) = super::rbpf::initial_population(pcfg, fcfg, init, &key);
            let spare = KfStore::filled(n, &[0.0; crate::backend::cpu::kf::NSYM]);
            (p, Some((kf, spare)))
        } else {
            let cov = initial_error_covariance(pcfg.model, init, fcfg, [true; 5]);
            (spread_population(pcfg.model, n, init, &cov, &key), None)
        };
        let model = p.model();
        let lw = -(n as f32).ln();
        let mut core = ParticleCore {
            kind,
            pcfg: *pcfg,
            setup,
            key,
            spare: Particles::zeros(model, n),
            p,
            logw: vec![lw; n],
            w: vec![1.0 / n as f32; n],
            p_ref: init.pos,
            t: init.t,
            step: 0,
            stats: FilterStats::default(),
            pstats: ParticleStats::default(),
            aux: (kind == ParticleKind::Auxiliary).then(AuxiliaryState::default),
            scratch: ResampleScratch::default(),
            ancestors: vec![0; n],
            kf,
            rejected_since: Default::default(),
            glitch: GlitchState::default(),
            clock: None,
            fused: true,
            deferred: None,
        };
        core.set_anchor();
        Ok(core)
    }

    /// Starts a measurement update: returns the block's base (the step
    /// before its first value); [`ParticleCore::end_update`] skips the
    /// block's unused values.
    pub fn begin_update(&self) -> u32 {
        self.step
    }

    /// Ends the update begun at `base`: the counter moves to
    /// `base + UPDATE_STEPS` (or stays, if the update used more).
    pub fn end_update(&mut self, base: u32) {
        if self.step.wrapping_sub(base) < UPDATE_STEPS {
            self.step = base.wrapping_add(UPDATE_STEPS);
        }
    }

    /// True for a Rao-Blackwellised filter whose propagation is deferred
    /// to a device ([`Self::deferred`]): its population (particle store and
    /// Kalman covariances) lives there
    /// ([`super::gpu::rbpf_stages::DeviceStages`]), `p` and `kf` on the
    /// host are mirrors refreshed when read, and a resampling draws the
    /// ancestors and resets the weights but gathers nothing (the device
    /// gathers both stores by those ancestors).
    pub fn population_on_device(&self) -> bool {
        self.deferred.is_some()
    }

    /// Marks the population as a device's (the IMU steps queued for it,
    /// [`Self::deferred`]) and releases the host's spare stores, the
    /// gather's targets, which a device's resampling never uses (16 + 45
    /// words a particle for the Rao-Blackwellised filter).
    pub fn move_to_device(&mut self) {
        self.deferred = Some(Vec::new());
        self.spare = Particles::zeros(self.p.model(), 0);
        if let Some((_, spare)) = self.kf.as_mut() {
            *spare = KfStore::filled(0, &[0.0; crate::backend::cpu::kf::NSYM]);
        }
    }

    /// The next step counter value.
    pub fn next_step(&mut self) -> u32 {
        self.step = self.step.wrapping_add(1);
        self.step
    }

    /// Number of particles.
    pub fn n(&self) -> usize {
        self.p.len()
    }

    /// The propagation parameters.
    pub fn propagate_params(&self, noise: bool) -> PropagateParams {
        PropagateParams {
            key: self.key,
            g: self.setup.g as f32,
            noise,
        }
    }

    /// Propagate the population through an IMU batch (one kernel call).
    pub fn predict_batch(&mut self, batch: &[(ImuRow, f64)]) -> Result<()> {
        let t0 = stage_clock::start(&self.clock);
        let first = self.step.wrapping_add(1);
        let mut steps = self.setup.imu_steps(batch, first, &mut self.stats)?;
        self.step = self.step.wrapping_add(steps.len() as u32);
        if let Some((kf, _)) = self.kf.as_mut() {
            super::rbpf::adjust_steps(&mut steps, &self.pcfg.rbpf);
            let prm = RbpfPropagateParams {
                key: self.key,
                g: self.setup.g as f32,
            };
            match self.deferred.as_mut() {
                Some(queue) => queue.extend_from_slice(&steps),
                None => rbpf_propagate(&mut self.p, kf, &steps, &prm),
            }
        } else {
            let prm = self.propagate_params(true);
            propagate(&mut self.p, &steps, &prm);
        }
        self.t += batch.iter().map(|(_, dt)| dt).sum::<f64>();
        self.stats.predictions += batch.len() as u64;
        if let Some(a) = self.aux.as_mut() {
            a.record(&steps);
        }
        stage_clock::stop(&mut self.clock, FilterStage::Propagate, t0);
        Ok(())
    }

    /// Add the measurement's log-likelihood to every log-weight.
    pub fn weigh(&mut self, inp: &WeightInput) {
        weight(&self.p, &mut self.logw, inp);
    }

    /// Normalise the log-weights; count and report a degeneracy (all weights
    /// zero, or N_eff below `collapse_ess`). Returns `(ess, degenerate,
    /// all_zero)`; after an all-zero collapse the weights are uniform.
    pub fn normalise(&mut self, what: &str) -> (f32, bool, bool) {
        // N_eff from the shifted weights by the GPU's tree and formula, so
        // the GPU filter takes the same resampling decisions bit for bit
        let (res, e) = normalize_ess(&mut self.logw, &mut self.w);
        let all_zero = res.is_err();
        let degenerate = all_zero || f64::from(e) < self.pcfg.collapse_ess;
        if degenerate {
            self.stats.degeneracy_events += 1;
            if all_zero {
                self.pstats.all_zero += 1;
            }
            self.stats.note(format!(
                "{}: weights collapsed at t = {:.3} on {what} ({}); recovered by {}",
                self.kind,
                self.t,
                if all_zero {
                    "every weight underflowed".to_string()
                } else {
                    format!("N_eff = {e:.2}")
                },
                match self.kind {
                    ParticleKind::Mcl | ParticleKind::Mapr => "likelihood injection and the kernel",
                    _ => "resampling and a kernel re-spread",
                }
            ));
        }
        self.pstats.last_ess = Some(e);
        self.pstats.min_ess = Some(self.pstats.min_ess.map_or(e, |m| m.min(e)));
        (e, degenerate, all_zero)
    }

    /// True when the policy asks for a resampling at this N_eff.
    pub fn wants_resample(&self, e: f32) -> bool {
        match self.pcfg.resample {
            ResamplePolicy::Always => true,
            ResamplePolicy::Ess => f64::from(e) < self.pcfg.ess_threshold * self.n() as f64,
        }
    }

    /// Resample the whole population by the configured scheme (resample,
    /// gather into the spare store, swap) and set the weights uniform.
    pub fn resample_all(&mut self) -> Result<()> {
        let k = self.next_step();
        self.resample_at(k)
    }

    /// [`Self::resample_all`] with step value `k` (a plan's).
    pub fn resample_at(&mut self, k: u32) -> Result<()> {
        self.resample_then(k, None)
    }

    /// [`Self::resample_at`], then, when `then = Some((kernel, s))`, the
    /// move of the new population by `kernel` with step value `s`, fused
    /// with the gather ([`gather_jitter`]: one pass, the same bits as the
    /// gather and then [`Self::jitter_at`]). The stage clock counts the
    /// fused pass as the resampling.
    pub fn resample_then(&mut self, k: u32, then: Option<(&Kernel, u32)>) -> Result<()> {
        let t0 = stage_clock::start(&self.clock);
        let prm = ResampleParams {
            scheme: self.pcfg.resampling,
            metropolis_epsilon: self.pcfg.metropolis_epsilon,
            metropolis_max_iter: self.pcfg.metropolis_max_iter,
        };
        self.ancestors.resize(self.n(), 0);
        resample(
            &self.w,
            &mut self.scratch,
            &mut self.ancestors,
            &prm,
            &self.key,
            k,
        )?;
        if !self.population_on_device() {
            match then {
                None => gather(&self.p, &self.ancestors, &mut self.spare)?,
                Some((kernel, s)) => gather_jitter(
                    &self.p,
                    &self.ancestors,
                    &mut self.spare,
                    kernel,
                    &self.key,
                    s,
                )?,
            }
            std::mem::swap(&mut self.p, &mut self.spare);
            if let Some((kf, spare)) = self.kf.as_mut() {
                KfStore::gather(kf, &self.ancestors, spare)?;
                std::mem::swap(kf, spare);
            }
        }
        let n = self.n() as f32;
        self.w.fill(1.0 / n);
        self.logw.fill(-n.ln());
        self.pstats.resamples += 1;
        stage_clock::stop(&mut self.clock, FilterStage::Resample, t0);
        Ok(())
    }

    /// Roughening by `[particle] roughening` (a diagonal kernel) with step
    /// value `k` (the plan's [`super::plan::Stage::Roughen`]).
    pub fn roughen_at(&mut self, k: u32) {
        self.jitter_at(&self.roughening_kernel(), None, k);
    }

    /// The roughening kernel: `[particle] roughening`'s sigmas, diagonal.
    pub fn roughening_kernel(&self) -> Kernel {
        Kernel::diagonal(&self.pcfg.roughening.expand(self.p.model().n_err()))
    }

    /// The weighted moments of the population under weights `w`.
    pub fn moments_with(&self, w: &[f32]) -> Moments {
        let best = argmax(w);
        let q = [IQ, IQ + 1, IQ + 2, IQ + 3].map(|c| self.p.comp(c)[best]);
        weighted_moments(&self.p, w, q)
    }

    /// The regularisation kernel (74) for the covariance `cov`:
    /// `(kernel_scale h_opt)^2 cov + floor^2`.
    pub fn kernel(&self, cov: &[f32]) -> Kernel {
        let n_err = self.p.model().n_err();
        let h = self.pcfg.kernel_scale * h_opt(n_err, self.n());
        Kernel::from_covariance(cov, n_err, h, &self.pcfg.kernel_floor.expand(n_err))
    }

    /// The f32 constants of this population's kernels (bandwidth, floor,
    /// shrinkage; [`KernelScales`]).
    pub fn kernel_scales(&self) -> KernelScales {
        self.pcfg.kernel_scales(self.p.model().n_err(), self.n())
    }

    /// Jitter the whole population (or the masked part) with `k`.
    pub fn jitter_all(&mut self, k: &Kernel, mask: Option<&[u8]>) {
        let s = self.next_step();
        self.jitter_at(k, mask, s);
    }

    /// [`Self::jitter_all`] with step value `s` (a plan's).
    pub fn jitter_at(&mut self, k: &Kernel, mask: Option<&[u8]>, s: u32) {
        let t0 = stage_clock::start(&self.clock);
        jitter(&mut self.p, mask, k, &self.key, s);
        stage_clock::stop(&mut self.clock, FilterStage::Jitter, t0);
    }

    /// Move the position reference by `d` (m, NED; a mean offset from
    /// [`crate::backend::cpu::reduce::position_mean`]): `p_ref += d` in f64
    /// and every position offset, the auxiliary anchor's too, `+= -d` in
    /// f32 (the GPU's `shift_positions`), so offsets stay small.
    pub fn shift_reference(&mut self, d: [f32; 3]) {
        let delta = [-d[0], -d[1], -d[2]];
        self.p.shift_positions(delta);
        if let Some(a) = self.aux.as_mut() {
            a.shift(delta);
        }
        for k in 0..3 {
            self.p_ref[k] += f64::from(d[k]);
        }
    }

    /// The three position rows (north, east, down offsets, m) after the
    /// reference moves `shifts` (in order), as one `3 N` array.
    pub fn shifted_positions(&self, shifts: &[[f32; 3]]) -> Vec<f32> {
        let mut rows = Vec::with_capacity(3 * self.n());
        for c in 0..3 {
            rows.extend(
                self.p
                    .comp(IP + c)
                    .iter()
                    .map(|&x| shifts.iter().fold(x, |x, d| x + -d[c])),
            );
        }
        rows
    }

    /// Keep the current population as the auxiliary filter's anchor.
    pub fn set_anchor(&mut self) {
        if let Some(a) = self.aux.as_mut() {
            a.set(&self.p, &self.logw);
        }
    }

    /// The estimate: weighted mean and covariance (see [`Moments`]); the
    /// Rao-Blackwellised filter's from [`Self::error_moments`] and its
    /// Kalman covariances' weighted mean.
    pub fn estimate(&self) -> Estimate {
        match self.kf.as_ref() {
            Some((kf, _)) => {
                let mean_p = kf.weighted_mean(&self.w);
                self.estimate_from(self.error_moments(), Some(&mean_p))
            }
            None => self.estimate_from(self.moments_with(&self.w), None),
        }
    }

    /// The population's moments under `self.w` in the error space,
    /// quaternions aligned to the heaviest particle's, in the GPU's tree
    /// order ([`error_moments`], twin of the device's
    /// `gpu::error_moments::ErrorMoments`): the Rao-Blackwellised filter's
    /// moments on both backends.
    pub fn error_moments(&self) -> Moments {
        error_moments(&self.p, &self.w, argmax(&self.w))
    }

    /// [`Self::estimate`] from the population's moments `m` and the
    /// weighted mean of the Rao-Blackwellised filter's Kalman covariances
    /// (packed; both computed where the population lives), `None` for a
    /// filter without them.
    pub fn estimate_from(&self, mut m: Moments, kalman_mean: Option<&[f32; NSYM]>) -> Estimate {
        if let Some(mean_p) = kalman_mean {
            super::rbpf::add_kalman_covariance(&mut m, mean_p);
        }
        let n_err = m.n_err;
        let c = |a: usize, b: usize| f64::from(m.cov[a * n_err + b]);
        let cov9 = SMatrix::<f64, 9, 9>::from_fn(c);
        let v3 = |o: usize| {
            Vector3::new(
                f64::from(m.mean[o]),
                f64::from(m.mean[o + 1]),
                f64::from(m.mean[o + 2]),
            )
        };
        let has_bias = self.p.model().has_bias();
        Estimate {
            t: self.t,
            pos: self.p_ref + v3(IP),
            q: crate::attitude::quat_normalize(&Vector4::new(
                f64::from(m.mean[IQ]),
                f64::from(m.mean[IQ + 1]),
                f64::from(m.mean[IQ + 2]),
                f64::from(m.mean[IQ + 3]),
            )),
            vel: v3(IV),
            cov_pos: Matrix3::from_fn(|a, b| c(3 + a, 3 + b)),
            cov_vel: Matrix3::from_fn(|a, b| c(a, b)),
            cov_nav: Some(cov9),
            ess: self
                .pstats
                .last_ess
                .map(f64::from)
                .or(Some(self.n() as f64)),
            gyro_bias: has_bias.then(|| v3(IBG)),
            accel_bias: has_bias.then(|| v3(IBA)),
        }
    }

    /// The dynamic state for a snapshot, with the reference moves `shifts`
    /// not yet applied.
    pub fn to_state(&self, shifts: &[[f32; 3]]) -> CoreState {
        let (anchor, pending) = self.aux.as_ref().map(|a| a.to_bits()).unwrap_or_default();
        CoreState {
            kind: self.kind,
            pcfg: self.pcfg,
            seed: self.key.seed,
            p: self.p.to_bits(),
            logw: bits(&self.logw),
            p_ref: self.p_ref.into(),
            t: self.t,
            step: self.step,
            stats: self.stats.clone(),
            pstats: self.pstats.clone(),
            anchor,
            pending,
            shifts: shifts.iter().map(|d| d.map(f32::to_bits)).collect(),
            kf: self.kf.as_ref().map(|(k, _)| k.to_bits()),
            rejected_since: self.rejected_since.clone(),
            glitch: self.glitch.clone(),
        }
    }

    /// Restore from [`ParticleCore::to_state`] (same kind and config);
    /// gives back the reference moves not yet applied.
    pub fn restore_state(&mut self, s: &CoreState) -> Result<Vec<[f32; 3]>> {
        if s.kind != self.kind {
            return Err(Error::param(
                "snapshot",
                format!(
                    "a `{}` snapshot cannot restore a `{}` filter",
                    s.kind, self.kind
                ),
            ));
        }
        let p = Particles::from_bits(&s.p)?;
        if s.logw.len() != p.len() {
            return Err(Error::param(
                "snapshot",
                "log-weights and particles differ in number",
            ));
        }
        self.pcfg = s.pcfg;
        self.key = RngKey {
            seed: s.seed,
            filter: s.pcfg.filter_index,
        };
        self.logw = unbits(&s.logw);
        let mut w = vec![0.0; p.len()];
        let _ = normalize(&mut self.logw.clone(), &mut w);
        self.w = w;
        self.spare = Particles::zeros(p.model(), p.len());
        self.ancestors = vec![0; p.len()];
        self.p = p;
        self.p_ref = Vector3::from(s.p_ref);
        self.t = s.t;
        self.step = s.step;
        self.stats = s.stats.clone();
        self.pstats = s.pstats.clone();
        self.aux = match self.kind {
            ParticleKind::Auxiliary => Some(AuxiliaryState::from_bits(&s.anchor, &s.pending)?),
            _ => None,
        };
        self.rejected_since = s.rejected_since.clone();
        self.glitch = s.glitch.clone();
        self.kf = match (&s.kf, self.kind) {
            (Some(bits), ParticleKind::Rbpf) => {
                let n = self.p.len();
                let spare = KfStore::filled(n, &[0.0; crate::backend::cpu::kf::NSYM]);
                Some((KfStore::from_bits(n, bits)?, spare))
            }
            (None, ParticleKind::Rbpf) => {
                return Err(Error::param(
                    "snapshot",
                    "an `rbpf` snapshot without its Kalman covariances",
                ))
            }
            _ => None,
        };
        Ok(s.shifts.iter().map(|d| d.map(f32::from_bits)).collect())
    }
}
