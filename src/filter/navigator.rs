//! The host API: a [`Navigator`] wraps any [`Filter`] and takes timestamped
//! sensor samples in any interleaving ([`Navigator::push`]), runs the
//! prediction from the IMU and the updates from the other sensors in time
//! order, and gives the estimate at any time. Its snapshot covers the filter
//! and its own buffer, so a host that restarts resumes where it stopped.
//!
//! **Timing.** The IMU is the clock. Samples wait in a time-ordered buffer
//! until the newest time pushed is `horizon_s` past them (0 by default:
//! process as soon as possible). Then, in time order: an IMU sample at `t_k`
//! predicts the filter to `t_k`; a measurement at `t` predicts exactly to `t`
//! (a partial step) and is applied there, once an IMU sample at or after `t`
//! has arrived (so the step can use it). Over an interval between IMU samples
//! `k-1` and `k` the IMU input is, by default, the two samples linearly
//! interpolated at each sub-step's midpoint (second order, the trapezoidal
//! rule of the integral); `imu_hold = "previous"` holds sample `k-1`
//! (zero-order hold) instead. Steps longer than `max_step_s` are split.
//! GPS rows with equal `t` form one pseudo-range epoch. Samples that share a
//! time are taken in a fixed order (IMU, compass, DVL, GPS, fix, depth; then
//! by content), so the result does not depend on the order of arrival as
//! long as each sample arrives within `horizon_s` of the newest.
//!
//! **Late and bad samples.** A measurement older than the filter's time is
//! applied at the current time if it is at most `max_latency_s` late, else
//! dropped; late IMU samples are dropped; all are counted. A sample with a
//! non-finite number is never buffered: it is counted and, per `nonfinite`,
//! refused with an error or skipped. A sample more than `max_ahead_s` past
//! the filter's time (a far-future timestamp) is refused with an error
//! naming its stream and time, counted, and never buffered, so that no
//! prediction is sized from it; the navigator goes on.
//!
//! Comparisons are written `!(x > 0.0)` on purpose: they also catch NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::{Deserialize, Serialize};

use super::api::{
    Estimate, Filter, FilterStats, Measurement, SensorSample, Snapshot, UpdateOutcome,
};
use crate::log::{GpsRow, ImuRow};
use crate::{Error, Result};

/// What [`Navigator::push`] does with a sample holding a non-finite number.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NonFinitePolicy {
    /// Count it and return an error.
    Error,
    /// Count it and carry on.
    #[default]
    Skip,
}

/// The IMU input over an interval between two IMU samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuHold {
    /// Hold the earlier sample (zero-order hold).
    Previous,
    /// Interpolate linearly between the two, at each sub-step's midpoint.
    #[default]
    Interpolate,
}

/// The navigator's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavigatorConfig {
    /// Fusion delay (s): a sample is processed once a sample this much newer
    /// has been pushed. Default 0.
    pub horizon_s: f64,
    /// Measurements up to this late (s) are applied at the current time.
    /// Default 0.5.
    pub max_latency_s: f64,
    /// Non-finite samples: `error` or `skip`. Default `skip`.
    pub nonfinite: NonFinitePolicy,
    /// IMU input between samples: `interpolate` or `previous`. Default
    /// `interpolate`.
    pub imu_hold: ImuHold,
    /// Longest single prediction step (s). Default 0.02.
    pub max_step_s: f64,
    /// Samples more than this far (s) past the filter's time are refused
    /// (a far-future timestamp); at most 86400. Default 60 s, the log
    /// reader's longest IMU gap ([`crate::log::limits`]).
    pub max_ahead_s: f64,
}

/// The most sub-steps one prediction between two samples may take (it
/// bounds the step buffer: 10^6 steps is about 64 MB).
const MAX_PREDICT_STEPS: f64 = 1e6;

/// The largest `max_ahead_s` accepted (s): one day.
pub const MAX_AHEAD_LIMIT_S: f64 = 86_400.0;

impl Default for NavigatorConfig {
    fn default() -> Self {
        NavigatorConfig {
            horizon_s: 0.0,
            max_latency_s: 0.5,
            nonfinite: NonFinitePolicy::Skip,
            imu_hold: ImuHold::Interpolate,
            max_step_s: 0.02,
            max_ahead_s: 60.0,
        }
    }
}

/// What the navigator has counted.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NavigatorStats {
    /// Samples pushed (all, bad ones included).
    pub pushed: u64,
    /// IMU samples used.
    pub imu_samples: u64,
    /// Measurements handed to the filter (an epoch counts once).
    pub measurements: u64,
    /// Late measurements applied at the current time.
    pub late_applied: u64,
    /// Late samples dropped (IMU, or beyond `max_latency_s`).
    pub late_dropped: u64,
    /// Samples with a non-finite number, refused.
    pub nonfinite: u64,
    /// Samples more than `max_ahead_s` past the filter's time, refused.
    #[serde(default)]
    pub too_far_ahead: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Buffer {
    samples: Vec<SensorSample>,
    last_imu: Option<ImuRow>,
    newest_t: Option<f64>,
    stats: NavigatorStats,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct NavigatorSnapshot {
    cfg: NavigatorConfig,
    buffer: Buffer,
    filter: Snapshot,
}

const SNAPSHOT_VERSION: u32 = 1;

/// The host-facing navigator (see the module docs).
pub struct Navigator {
    filter: Box<dyn Filter>,
    cfg: NavigatorConfig,
    buf: Buffer,
}

fn order(a: &SensorSample, b: &SensorSample) -> std::cmp::Ordering {
    a.t()
        .total_cmp(&b.t())
        .then(a.kind().cmp(&b.kind()))
        .then_with(|| {
            let (va, vb) = (a.values(), b.values());
            va.iter()
                .zip(&vb)
                .map(|(x, y)| x.total_cmp(y))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
}

/// The IMU input at time `tm` between `prev` and `next`.
fn imu_at(prev: Option<&ImuRow>, next: Option<&ImuRow>, tm: f64, hold: ImuHold) -> Option<ImuRow> {
    match (prev, next) {
        (Some(a), Some(b)) if hold == ImuHold::Interpolate && b.t > a.t => {
            let s = ((tm - a.t) / (b.t - a.t)).clamp(0.0, 1.0);
            let lerp = |x: &[f64; 3], y: &[f64; 3]| [0, 1, 2].map(|i| x[i] + (y[i] - x[i]) * s);
            Some(ImuRow {
                t: tm,
                accel: lerp(&a.accel, &b.accel),
                gyro: lerp(&a.gyro, &b.gyro),
            })
        }
        (Some(a), _) => Some(*a),
        (None, Some(b)) => Some(*b),
        (None, None) => None,
    }
}

/// Predict `filter` from its time to `target` with the IMU between `prev` and
/// `next`, in steps of at most `max_step` (one batch).
fn predict_to(
    filter: &mut dyn Filter,
    target: f64,
    prev: Option<&ImuRow>,
    next: Option<&ImuRow>,
    cfg: &NavigatorConfig,
) -> Result<()> {
    let from = filter.time();
    if !(target > from) {
        return Ok(());
    }
    let span = target - from;
    let steps_needed = (span / cfg.max_step_s).ceil().max(1.0);
    if !(steps_needed <= MAX_PREDICT_STEPS) {
        return Err(Error::param(
            "max_step_s",
            format!(
                "predicting {span} s from t = {from} s in steps of {} s takes {steps_needed:e} \
                 steps; expected at most {MAX_PREDICT_STEPS:e} (raise max_step_s, or push the \
                 IMU samples between)",
                cfg.max_step_s
            ),
        ));
    }
    let n = steps_needed as usize;
    let dt = span / n as f64;
    let mut steps = Vec::with_capacity(n);
    for i in 0..n {
        let tm = from + (i as f64 + 0.5) * dt;
        match imu_at(prev, next, tm, cfg.imu_hold) {
            Some(s) => steps.push((s, dt)),
            None => return Ok(()), // no IMU yet: nothing to predict with
        }
    }
    match (prev, next) {
        (Some(a), Some(b)) => filter.predict_across(&steps, a.t, b.t),
        _ => filter.predict_batch(&steps),
    }
}

impl Navigator {
    /// A navigator around `filter` (which holds the initial state and time).
    pub fn new(filter: Box<dyn Filter>, cfg: NavigatorConfig) -> Result<Self> {
        if !(cfg.horizon_s >= 0.0 && cfg.horizon_s.is_finite()) {
            return Err(Error::param(
                "horizon_s",
                format!("got {}; expected >= 0", cfg.horizon_s),
            ));
        }
        if !(cfg.max_latency_s >= 0.0 && cfg.max_latency_s.is_finite()) {
            return Err(Error::param(
                "max_latency_s",
                format!("got {}; expected >= 0", cfg.max_latency_s),
            ));
        }
        if !(cfg.max_step_s > 0.0 && cfg.max_step_s.is_finite()) {
            return Err(Error::param(
                "max_step_s",
                format!("got {}; expected > 0", cfg.max_step_s),
            ));
        }
        if !(cfg.max_ahead_s > 0.0 && cfg.max_ahead_s <= MAX_AHEAD_LIMIT_S) {
            return Err(Error::param(
                "max_ahead_s",
                format!(
                    "got {}; expected 0 < max_ahead_s <= {MAX_AHEAD_LIMIT_S} (s)",
                    cfg.max_ahead_s
                ),
            ));
        }
        Ok(Navigator {
            filter,
            cfg,
            buf: Buffer {
                samples: Vec::new(),
                last_imu: None,
                newest_t: None,
                stats: NavigatorStats::default(),
            },
        })
    }

    /// Push one sample (any stream, any order; see the module docs).
    pub fn push(&mut self, sample: SensorSample) -> Result<()> {
        self.buf.stats.pushed += 1;
        if !sample.is_finite() {
            self.buf.stats.nonfinite += 1;
            return match self.cfg.nonfinite {
                NonFinitePolicy::Skip => Ok(()),
                NonFinitePolicy::Error => Err(Error::param(
                    sample.kind().name(),
                    format!("non-finite sample refused: {sample:?}"),
                )),
            };
        }
        let t = sample.t();
        let now = self.filter.time();
        if t < now {
            return self.late(sample, now);
        }
        if t - now > self.cfg.max_ahead_s {
            self.buf.stats.too_far_ahead += 1;
            return Err(Error::param(
                format!("{}.t", sample.kind().name()),
                format!(
                    "got t = {t} s, {:.6e} s past the filter's time {now} s; expected at most \
                     max_ahead_s = {} s ahead (the sample was not used)",
                    t - now,
                    self.cfg.max_ahead_s
                ),
            ));
        }
        let pos = self
            .buf
            .samples
            .partition_point(|s| order(s, &sample) != std::cmp::Ordering::Greater);
        self.buf.samples.insert(pos, sample);
        let newest = self.buf.newest_t.map_or(t, |n| n.max(t));
        self.buf.newest_t = Some(newest);
        self.process(newest - self.cfg.horizon_s, false)
    }

    fn late(&mut self, sample: SensorSample, now: f64) -> Result<()> {
        let lag = now - sample.t();
        if matches!(sample, SensorSample::Imu(_)) || lag > self.cfg.max_latency_s {
            self.buf.stats.late_dropped += 1;
            return Ok(());
        }
        self.buf.stats.late_applied += 1;
        let rows: Vec<GpsRow> = match sample {
            SensorSample::Gps(r) => vec![r],
            _ => Vec::new(),
        };
        self.apply(&sample, &rows).map(|_| ())
    }

    /// Hand one measurement (or the epoch `rows`) to the filter.
    fn apply(&mut self, sample: &SensorSample, rows: &[GpsRow]) -> Result<UpdateOutcome> {
        self.buf.stats.measurements += 1;
        let m = match sample {
            SensorSample::Compass(r) => Measurement::Compass(r),
            SensorSample::Dvl(r) => Measurement::Dvl(r),
            SensorSample::GpsFix(r) => Measurement::GpsFix(r),
            SensorSample::Depth(r) => Measurement::Depth(r),
            SensorSample::Gps(_) => Measurement::Pseudoranges(rows),
            SensorSample::Imu(_) => return Err(Error::Other("IMU is not a measurement".into())),
        };
        self.filter.update(&m)
    }

    /// Process the buffer up to time `limit` (see the module docs); with
    /// `flush`, measurements after the last IMU sample are applied too,
    /// predicting with the last IMU sample held.
    fn process(&mut self, limit: f64, flush: bool) -> Result<()> {
        while let Some(first) = self.buf.samples.first().copied() {
            let t = first.t();
            if t > limit {
                break;
            }
            if let SensorSample::Imu(k) = first {
                self.buf.samples.remove(0);
                let prev = self.buf.last_imu;
                predict_to(
                    self.filter.as_mut(),
                    k.t,
                    prev.as_ref(),
                    Some(&k),
                    &self.cfg,
                )?;
                self.buf.last_imu = Some(k);
                self.buf.stats.imu_samples += 1;
                continue;
            }
            let next_imu = self.buf.samples.iter().find_map(|s| match s {
                SensorSample::Imu(r) => Some(*r),
                _ => None,
            });
            if next_imu.is_none() && !flush {
                break; // wait for the IMU sample that brackets it
            }
            let prev = self.buf.last_imu;
            predict_to(
                self.filter.as_mut(),
                t,
                prev.as_ref(),
                next_imu.as_ref(),
                &self.cfg,
            )?;
            let n = if let SensorSample::Gps(_) = first {
                self.buf
                    .samples
                    .iter()
                    .take_while(|s| matches!(s, SensorSample::Gps(r) if r.t == t))
                    .count()
            } else {
                1
            };
            let group: Vec<SensorSample> = self.buf.samples.drain(..n).collect();
            let rows: Vec<GpsRow> = group
                .iter()
                .filter_map(|s| match s {
                    SensorSample::Gps(r) => Some(*r),
                    _ => None,
                })
                .collect();
            self.apply(&first, &rows)?;
        }
        Ok(())
    }

    /// Process everything buffered (end of stream): measurements after the
    /// last IMU sample are applied after predicting with it held.
    pub fn flush(&mut self) -> Result<()> {
        self.process(f64::INFINITY, true)
    }

    /// The filter's estimate at its current time.
    pub fn estimate(&self) -> Estimate {
        self.filter.estimate()
    }

    /// The estimate at `t >= time()`: a copy of the filter predicted forward
    /// with the buffered IMU samples (the last held beyond them); buffered
    /// measurements are not applied. Needs a filter that can
    /// [`Filter::fork`].
    pub fn estimate_at(&self, t: f64) -> Result<Estimate> {
        let now = self.filter.time();
        if !(t >= now) || !t.is_finite() {
            return Err(Error::param(
                "t",
                format!("got {t}; expected a finite time >= the filter time {now}"),
            ));
        }
        let mut f = self.filter.fork()?;
        let mut prev = self.buf.last_imu;
        for s in &self.buf.samples {
            if let SensorSample::Imu(k) = s {
                if k.t > t {
                    return predict_to(f.as_mut(), t, prev.as_ref(), Some(k), &self.cfg)
                        .map(|_| f.estimate());
                }
                predict_to(f.as_mut(), k.t, prev.as_ref(), Some(k), &self.cfg)?;
                prev = Some(*k);
            }
        }
        predict_to(f.as_mut(), t, prev.as_ref(), None, &self.cfg)?;
        Ok(f.estimate())
    }

    /// The filter's time (s).
    pub fn time(&self) -> f64 {
        self.filter.time()
    }

    /// The filter's counters.
    pub fn filter_stats(&self) -> &FilterStats {
        self.filter.stats()
    }

    /// The navigator's counters.
    pub fn stats(&self) -> &NavigatorStats {
        &self.buf.stats
    }

    /// Samples waiting in the buffer.
    pub fn buffered(&self) -> usize {
        self.buf.samples.len()
    }

    /// The wrapped filter.
    pub fn filter(&self) -> &dyn Filter {
        self.filter.as_ref()
    }

    /// The navigator's whole state: the filter's snapshot, the buffer and the
    /// config.
    pub fn snapshot(&self) -> Result<Snapshot> {
        Snapshot::new(
            "navigator",
            SNAPSHOT_VERSION,
            &NavigatorSnapshot {
                cfg: self.cfg,
                buffer: self.buf.clone(),
                filter: self.filter.snapshot()?,
            },
        )
    }

    /// Restore a snapshot taken by [`Navigator::snapshot`] into this
    /// navigator, whose filter must be of the same kind.
    pub fn restore(&mut self, s: &Snapshot) -> Result<()> {
        let ns: NavigatorSnapshot = s.payload("navigator", SNAPSHOT_VERSION)?;
        self.filter.restore(&ns.filter)?;
        self.cfg = ns.cfg;
        self.buf = ns.buffer;
        Ok(())
    }
}
