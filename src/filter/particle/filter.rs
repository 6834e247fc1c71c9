//! [`ParticleFilter`]: the particle filters behind the common [`Filter`]
//! trait, one type whose [`ParticleKind`] selects the step after weighting
//! ([`super::bootstrap`], [`super::regularized`], [`super::mcl`],
//! [`super::auxiliary`], [`super::mapr`]).
//!
//! Updates other than GPS are not gated (a particle filter weighs an
//! outlier rather than refusing it; a collapse is caught as a degeneracy
//! event), so every applied update is `Accepted` with `nis: None`; GPS
//! fixes and epochs go through the glitch gate ([`super::gps_gate`]: a
//! fix no part of the cloud explains is rejected, and the positions are
//! reset only onto a run of fixes that agree with each other), depth
//! samples through the depth gate ([`super::depth_gate`]). The
//! Rao-Blackwellised filter, whose particles' Kalman filters would take an
//! outlier into their means, gates every measurement of its linear part
//! ([`super::rbpf::gate`]). Between updates the
//! population is propagated one IMU batch per call ([`Filter::predict_batch`]
//! is one kernel call).
//!
//! Position reference: positions are f32 offsets from an f64 reference
//! `p_ref`. Each estimate decides a move of the reference to the weighted
//! mean (computed in the GPU's reduction order,
//! [`crate::backend::cpu::reduce::position_mean`]); the move is applied
//! before the next propagation or update, exactly when and as the GPU
//! filter applies it after its read-back, so the two stay equal to
//! rounding. The offsets stay small as long as estimates are asked for
//! (the run loop asks at the output rate); a filter never asked keeps
//! its reference, which costs f32 resolution only (about 0.5 mm at 4 km).

use super::config::{ParticleConfig, ParticleKind};
use super::core::{CoreState, ParticleCore};
use super::plan::UpdatePlan;
use super::rbpf_stages::{HostStages, RbpfStages};
use super::stage_clock::{self, FilterStage, StageClock};
use super::{auxiliary, depth_gate, gps_gate, rbpf, staged};
use crate::backend::cpu::estimate::Moments;
use crate::backend::cpu::kf::NSYM;
use crate::filter::admit::admit;
use crate::filter::api::ParticleStats;
use crate::particles::state::IP;
use std::sync::Mutex;

use crate::backend::cpu::reduce::position_mean;
use crate::backend::cpu::store::Particles;
use crate::filter::api::{Estimate, Filter, FilterStats, Measurement, Snapshot, UpdateOutcome};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::log::{ImuRow, MissionMeta};
use crate::Result;

const SNAPSHOT_VERSION: u32 = 1;

/// A particle filter (see the module docs).
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    core: ParticleCore,
    plan: UpdatePlan,
    shifts: PendingShifts,
}

/// Reference moves (m, NED) decided by [`Filter::estimate`] (which takes
/// `&self`) and applied, in order, by the next call that changes the
/// population.
#[derive(Debug, Default)]
struct PendingShifts(Mutex<Vec<[f32; 3]>>);

impl PendingShifts {
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<[f32; 3]>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Clone for PendingShifts {
    fn clone(&self) -> Self {
        PendingShifts(Mutex::new(self.lock().clone()))
    }
}

impl ParticleFilter {
    /// A filter of `kind` with `pcfg` (population, resampling, ...) and the
    /// shared `fcfg` (process noise, initial sigmas, sensors), starting at
    /// `init`, with the sensor figures of `meta` (never its truth), Philox
    /// seed `seed`.
    pub fn new(
        kind: ParticleKind,
        pcfg: &ParticleConfig,
        fcfg: &FilterConfig,
        init: &InitialState,
        meta: &MissionMeta,
        seed: u64,
    ) -> Result<Self> {
        Ok(ParticleFilter {
            core: ParticleCore::new(kind, pcfg, fcfg, init, meta, seed)?,
            plan: UpdatePlan::of(kind, pcfg),
            shifts: PendingShifts::default(),
        })
    }

    /// The kind.
    pub fn kind(&self) -> ParticleKind {
        self.core.kind
    }

    /// The shared state (population, weights, reference, counters).
    pub fn core(&self) -> &ParticleCore {
        &self.core
    }

    /// The shared state, mutable (for [`super::gpu::GpuRbpfFilter`], which
    /// runs the Rao-Blackwellised propagation on the device and writes the
    /// propagated population back).
    pub fn core_mut(&mut self) -> &mut ParticleCore {
        &mut self.core
    }

    /// The particle counters.
    pub fn particle_stats(&self) -> &ParticleStats {
        &self.core.pstats
    }

    /// The population (positions are offsets from [`ParticleFilter::p_ref`]).
    pub fn particles(&self) -> &Particles {
        &self.core.p
    }

    /// The normalised weights.
    pub fn weights(&self) -> &[f32] {
        &self.core.w
    }

    /// The normalised log-weights.
    pub fn log_weights(&self) -> &[f32] {
        &self.core.logw
    }

    /// The position reference (m, NED).
    pub fn p_ref(&self) -> nalgebra::Vector3<f64> {
        self.core.p_ref
    }

    /// Fuses a resampling with the move after it (`true`, the default) or
    /// runs the stages apart in the GPU's order (`false`); the same bits
    /// either way ([`super::staged`]).
    pub fn set_fused(&mut self, on: bool) {
        self.core.fused = on;
    }

    /// Turns the bench's stage clock on (a fresh, zeroed one) or off
    /// ([`super::stage_clock`]).
    pub fn set_stage_clock(&mut self, on: bool) {
        self.core.clock = on.then(StageClock::default);
    }

    /// The stage clock, when on.
    pub fn stage_clock(&self) -> Option<&StageClock> {
        self.core.clock.as_ref()
    }

    /// Apply the reference moves decided at estimates (see the module docs).
    fn settle(&mut self) {
        let shifts = std::mem::take(&mut *self.shifts.lock());
        for d in shifts {
            self.core.shift_reference(d);
        }
    }

    /// [`Filter::update`] with the Rao-Blackwellised filter's per-particle
    /// stages on `stages` ([`HostStages`] is the CPU's; the GPU filter
    /// passes its device's, [`super::gpu::GpuRbpfFilter`]). The other
    /// kinds ignore `stages`.
    pub fn update_with(
        &mut self,
        m: &Measurement<'_>,
        stages: &mut dyn RbpfStages,
    ) -> Result<UpdateOutcome> {
        let t0 = stage_clock::start(&self.core.clock);
        self.settle();
        let outcome = self.apply(m, stages)?;
        stage_clock::stop(&mut self.core.clock, FilterStage::Update, t0);
        self.core.stats.record(&outcome);
        Ok(outcome)
    }

    /// [`Filter::estimate`] from the population's moments `m` and the
    /// weighted mean of the Kalman covariances, both reduced where the
    /// population lives (the GPU filter's on the device,
    /// [`super::gpu::GpuRbpfFilter`]).
    ///
    /// The reference move comes from `m`'s mean position when no earlier
    /// move is pending (the same bits as [`position_mean`] of the host's
    /// store: the moments' means are its tree); with moves pending it is
    /// decided on the host's store, which must then be current.
    pub fn estimate_from(&self, m: Moments, kalman_mean: &[f32; NSYM]) -> Estimate {
        let mean = (m.sum_w > 0.0 && m.sum_w.is_finite())
            .then(|| [m.mean[IP], m.mean[IP + 1], m.mean[IP + 2]])
            .filter(|d| d.iter().all(|x| x.is_finite()));
        let e = self.core.estimate_from(m, Some(kalman_mean));
        self.shift_to(e, Some(mean))
    }

    /// Decides the reference move of estimate `e` (see the module docs).
    fn estimate_shifting(&self, e: Estimate) -> Estimate {
        self.shift_to(e, None)
    }

    /// Decides the reference move of estimate `e`: to the population's
    /// weighted mean position, `mean` where given and no earlier move is
    /// pending (`Some(None)`: not finite, no move), else reduced over the
    /// host's store with the pending moves applied.
    fn shift_to(&self, e: Estimate, mean: Option<Option<[f32; 3]>>) -> Estimate {
        let mut shifts = self.shifts.lock();
        let d = match mean {
            Some(d) if shifts.is_empty() => d,
            _ => position_mean(&self.core.w, &self.core.shifted_positions(&shifts)),
        };
        if let Some(d) = d {
            shifts.push(d);
        }
        e
    }

    /// The reference moves (m, NED, in order) decided by estimates and
    /// not yet applied to the population (the next call that changes it
    /// applies them).
    pub fn pending_shifts(&self) -> Vec<[f32; 3]> {
        self.shifts.lock().clone()
    }

    fn apply(&mut self, m: &Measurement<'_>, stages: &mut dyn RbpfStages) -> Result<UpdateOutcome> {
        let sensor = m.sensor();
        let core = &mut self.core;
        if let Err(refused) = admit(&core.setup.cfg.sensors, m, &mut core.stats) {
            return Ok(refused);
        }
        let (inp, pin) = match core
            .setup
            .weight_input(m, &core.p_ref, core.pcfg.compass_injection)
        {
            Ok(x) => x,
            Err(reason) => return Ok(UpdateOutcome::Skipped { sensor, reason }),
        };
        if core.kind == ParticleKind::Rbpf {
            if let Some(outcome) = rbpf::gate(core, &inp, sensor, pin.as_ref(), stages)? {
                return Ok(outcome);
            }
        } else if gps_gate::is_gps(sensor) {
            if let Some(outcome) = gps_gate::gate(core, sensor, pin.as_ref()) {
                return Ok(outcome);
            }
        } else if let Some(outcome) = depth_gate::gate(core, &inp) {
            return Ok(outcome);
        }
        let base = core.begin_update();
        let t0 = stage_clock::start(&core.clock);
        let weighted = match core.kind {
            ParticleKind::Auxiliary => auxiliary::update(core, &inp, &self.plan, base)?,
            ParticleKind::Rbpf => {
                rbpf::weigh(core, &inp, stages)?;
                None
            }
            _ => {
                core.weigh(&inp);
                None
            }
        };
        stage_clock::stop(&mut core.clock, FilterStage::Weight, t0);
        let t0 = stage_clock::start(&core.clock);
        let decision = match weighted {
            Some(x) => x,
            None => core.normalise(sensor.name()),
        };
        stage_clock::stop(&mut core.clock, FilterStage::Normalise, t0);
        let t0 = stage_clock::start(&core.clock);
        staged::after_weight(core, &self.plan, base, decision, pin.as_ref(), stages)?;
        stage_clock::stop(&mut core.clock, FilterStage::After, t0);
        core.end_update(base);
        core.set_anchor();
        core.pstats.updates += 1;
        Ok(UpdateOutcome::Accepted { sensor, nis: None })
    }
}

impl Filter for ParticleFilter {
    fn name(&self) -> &str {
        self.core.kind.name()
    }

    fn time(&self) -> f64 {
        self.core.t
    }

    fn predict(&mut self, imu: &ImuRow, dt: f64) -> Result<()> {
        self.settle();
        self.core.predict_batch(&[(*imu, dt)])
    }

    fn predict_batch(&mut self, imu: &[(ImuRow, f64)]) -> Result<()> {
        self.settle();
        self.core.predict_batch(imu)
    }

    fn predict_across(&mut self, imu: &[(ImuRow, f64)], from: f64, to: f64) -> Result<()> {
        self.settle();
        let (saved, gap) = self.core.setup.begin_gap(from, to)?;
        if gap {
            self.core.stats.note(format!(
                "IMU gap of {:.3} s (t = {from} .. {to}): propagated with [imu_gap]'s extra process noise",
                to - from
            ));
        }
        let r = self.core.predict_batch(imu);
        self.core.setup.end_gap(saved);
        r
    }

    fn update(&mut self, m: &Measurement<'_>) -> Result<UpdateOutcome> {
        self.update_with(m, &mut HostStages)
    }

    fn estimate(&self) -> Estimate {
        self.estimate_shifting(self.core.estimate())
    }

    fn stats(&self) -> &FilterStats {
        &self.core.stats
    }

    fn particle_stats(&self) -> Option<ParticleStats> {
        Some(self.core.pstats.clone())
    }

    fn snapshot(&self) -> Result<Snapshot> {
        Snapshot::new(
            self.core.kind.name(),
            SNAPSHOT_VERSION,
            &self.core.to_state(&self.shifts.lock()),
        )
    }

    fn restore(&mut self, s: &Snapshot) -> Result<()> {
        let st: CoreState = s.payload(self.core.kind.name(), SNAPSHOT_VERSION)?;
        let shifts = self.core.restore_state(&st)?;
        *self.shifts.lock() = shifts;
        Ok(())
    }

    fn fork(&self) -> Result<Box<dyn Filter>> {
        Ok(Box::new(self.clone()))
    }
}
