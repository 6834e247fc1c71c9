//! The GPU filters' GPS gate and glitch logic, and their propagation across
//! IMU gaps: the CPU filters' ([`crate::filter::particle::gps_gate`],
//! [`crate::filter::setup::SensorSetup::begin_gap`]) on the batch.
//!
//! A GPS fix (or an epoch's least-squares fix) is tested against each
//! member's position moments, read back from the device (one round trip,
//! only for GPS measurements, which come at the surface at 1 Hz), with the
//! CPU's decision function [`gps_gate::gate_on_moments`]: a rejected fix is
//! never weighed (no submission, no step counter advance, as on the CPU), a
//! run of rejected fixes that agree with each other moves the member's
//! position reference onto them, and fixes that agree with the track before
//! a reset undo it. The moments are the device's f32 reduction (the CPU's
//! are f64 sums), so a fix within rounding of the threshold may be decided
//! differently; none is on the tested missions.
//!
//! Batched members move in lockstep: when some members weigh a fix and
//! others reject it, the batch stops with an error and the study runs those
//! runs one at a time ([`crate::study::batch`]).

use nalgebra::{Matrix3, Vector3};

use super::batch::GpuParticleBatch;
use crate::backend::cpu::inject::Pinned;
use crate::filter::api::{SensorKind, UpdateOutcome};
use crate::filter::kalman::chi2::gate_threshold;
use crate::filter::particle::gps_gate::{self, GateState};
use crate::log::ImuRow;
use crate::{Error, Result};

impl GpuParticleBatch {
    /// The GPS gate of every member for one measurement (`pins[b]`: the
    /// position member `b`'s measurement pins, if any): `Ok(None)` to weigh
    /// it on every member, `Ok(Some(outcomes))` when every member rejected
    /// it or reset onto it, an error when the members disagree.
    pub(super) fn gate_members(
        &mut self,
        sensor: SensorKind,
        pins: &[Option<Pinned>],
    ) -> Result<Option<Vec<UpdateOutcome>>> {
        if !gps_gate::is_gps(sensor)
            || !pins
                .iter()
                .any(|p| matches!(p, Some(Pinned::Position { .. })))
        {
            return Ok(None);
        }
        // a gate switched off ([gates] sigma 0 or infinite) needs no read-back
        let threshold = gate_threshold(self.setup.cfg.gates.sigmas(sensor), 3);
        if !threshold.is_finite() {
            return Ok(None);
        }
        let moments = self.position_moments()?;
        let cfg = self.setup.cfg;
        let kind = self.kind.name();
        let t = self.t;
        let mut outcomes: Vec<Option<UpdateOutcome>> = Vec::with_capacity(pins.len());
        for (b, pin) in pins.iter().enumerate() {
            let mut st = GateState {
                cfg: &cfg,
                kind,
                t,
                glitch: &mut self.glitch[b],
                stats: &mut self.stats[b],
                p_ref: &mut self.p_ref[b],
            };
            outcomes.push(gps_gate::gate_on_moments(
                &mut st,
                sensor,
                pin.as_ref(),
                &moments[b],
            ));
        }
        let gated = outcomes.iter().filter(|o| o.is_some()).count();
        if gated == 0 {
            return Ok(None);
        }
        if gated < outcomes.len() {
            let b = outcomes.iter().position(Option::is_none).unwrap_or(0);
            return Err(Error::param(
                "measurement",
                format!(
                    "member {b} weighs this {sensor} sample at t = {t} while {gated} others' \
                     GPS gates rejected it; batched members move in lockstep"
                ),
            ));
        }
        Ok(Some(outcomes.into_iter().flatten().collect()))
    }

    /// Queue the IMU batch for every member across the interval between the
    /// IMU samples at `from` and `to` (s): over a gap, with `[imu_gap]`'s
    /// extra process noise in its steps' sigmas, as the CPU filter
    /// ([`crate::filter::Filter::predict_across`]); a gap over `max_s` is an
    /// error and nothing is queued.
    pub fn predict_across(&mut self, batch: &[(ImuRow, f64)], from: f64, to: f64) -> Result<()> {
        let (saved, gap) = self.setup.begin_gap(from, to)?;
        if gap {
            let note = format!(
                "IMU gap of {:.3} s (t = {from} .. {to}): propagated with [imu_gap]'s extra process noise",
                to - from
            );
            for s in &mut self.stats {
                s.note(note.clone());
            }
        }
        let r = self.predict_batch(batch);
        self.setup.end_gap(saved);
        r
    }
}

/// The position moments `(m, C)` (offsets from the position reference, m,
/// NED) of a filter's read-back component means and covariance (upper
/// triangle, row-major pairs of `nx` components; positions at `ip`).
pub fn position_moments_of(
    nx: usize,
    ip: usize,
    mean: &[f32],
    cov: &[f32],
) -> (Vector3<f64>, Matrix3<f64>) {
    let pair = |a: usize, e: usize| {
        let (a, e) = (a.min(e), a.max(e));
        a * nx - a * (a + 1) / 2 + e
    };
    let m = Vector3::from_fn(|a, _| f64::from(mean[ip + a]));
    let c = Matrix3::from_fn(|a, e| f64::from(cov[pair(ip + a, ip + e)]));
    (m, c)
}
