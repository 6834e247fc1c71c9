//! [`ParticleFilter`]: the particle filters behind the common [`Filter`]
//! trait, one type whose [`ParticleKind`] selects the step after weighting
//! ([`super::bootstrap`], [`super::regularized`], [`super::mcl`],
//! [`super::auxiliary`], [`super::mapr`]).
//!
//! Updates are never gated (a particle filter weighs an outlier rather than
//! refusing it; a collapse is caught as a degeneracy event), so every
//! applied update is `Accepted` with `nis: None`. Between updates the
//! population is propagated one IMU batch per call ([`Filter::predict_batch`]
//! is one kernel call).

use super::config::{ParticleConfig, ParticleKind};
use super::core::{CoreState, ParticleCore, ParticleStats};
use super::{auxiliary, bootstrap, mapr, mcl, regularized};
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

    fn apply(&mut self, m: &Measurement<'_>) -> Result<UpdateOutcome> {
        let sensor = m.sensor();
        let core = &mut self.core;
        if !core.setup.cfg.sensors.uses(sensor) {
            return Ok(UpdateOutcome::Skipped {
                sensor,
                reason: format!("{sensor} not used ([sensors] / gps_mode)"),
            });
        }
        if !m.is_finite() {
            core.stats.nonfinite_samples += 1;
            core.stats.note(format!(
                "non-finite {sensor} sample at t = {} refused",
                m.t()
            ));
            return Ok(UpdateOutcome::Skipped {
                sensor,
                reason: "non-finite sample".into(),
            });
        }
        let (inp, pin) = match core
            .setup
            .weight_input(m, &core.p_ref, core.pcfg.compass_injection)
        {
            Ok(x) => x,
            Err(reason) => return Ok(UpdateOutcome::Skipped { sensor, reason }),
        };
        let base = core.begin_update();
        let staged = if core.kind == ParticleKind::Auxiliary {
            auxiliary::update(core, &inp)?
        } else {
            core.weigh(&inp);
            None
        };
        let (ess, degenerate, all_zero) = match staged {
            Some(x) => x,
            None => core.normalise(sensor.name()),
        };
        match core.kind {
            ParticleKind::Bootstrap | ParticleKind::Auxiliary => {
                bootstrap::after_weight(core, ess, degenerate)?
            }
            ParticleKind::Regularized => regularized::after_weight(core, ess, degenerate)?,
            ParticleKind::Mcl => mcl::after_weight(core, ess, degenerate, pin.as_ref())?,
            ParticleKind::Mapr => {
                mapr::after_weight(core, ess, degenerate, all_zero, pin.as_ref())?
            }
        }
        core.end_update(base);
        core.recenter();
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
        self.core.predict_batch(&[(*imu, dt)])
    }

    fn predict_batch(&mut self, imu: &[(ImuRow, f64)]) -> Result<()> {
        self.core.predict_batch(imu)
    }

    fn update(&mut self, m: &Measurement<'_>) -> Result<UpdateOutcome> {
        let outcome = self.apply(m)?;
        self.core.stats.record(&outcome);
        Ok(outcome)
    }

    fn estimate(&self) -> Estimate {
        self.core.estimate()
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
            &self.core.to_state(),
        )
    }

    fn restore(&mut self, s: &Snapshot) -> Result<()> {
        let st: CoreState = s.payload(self.core.kind.name(), SNAPSHOT_VERSION)?;
        self.core.restore_state(&st)
    }

    fn fork(&self) -> Result<Box<dyn Filter>> {
        Ok(Box::new(self.clone()))
    }
}
