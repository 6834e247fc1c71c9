//! Replays a mission log through a [`Navigator`] as a vehicle host would:
//! the streams merged by time and pushed sample by sample, the estimate read
//! at the output rate.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::filter::{Estimate, Navigator, SensorSample};
use crate::log::number::f64_to_string;
use crate::log::{check_output_rate, MissionLog};
use crate::{Error, Result};

/// Every sample of `log` from time `t0` on, merged by time. At equal times
/// measurements come before the IMU sample, so the filter predicts to that
/// instant and updates before the next interval starts.
pub fn merged_samples(log: &MissionLog, t0: f64) -> Vec<SensorSample> {
    let mut all: Vec<(u8, SensorSample)> = Vec::new();
    macro_rules! add {
        ($stream:expr, $variant:ident, $rank:expr) => {
            if let Some(rows) = &$stream {
                all.extend(
                    rows.iter()
                        .filter(|r| r.t >= t0)
                        .map(|r| ($rank, SensorSample::$variant(*r))),
                );
            }
        };
    }
    add!(log.compass, Compass, 1);
    add!(log.dvl, Dvl, 2);
    add!(log.gps, Gps, 3);
    add!(log.gps_fix, GpsFix, 4);
    add!(log.depth, Depth, 5);
    add!(log.imu, Imu, 9);
    all.sort_by(|a, b| a.1.t().total_cmp(&b.1.t()).then(a.0.cmp(&b.0)));
    all.into_iter().map(|(_, s)| s).collect()
}

/// The result of a replay.
#[derive(Debug, Clone)]
pub struct ReplayOutput {
    /// The estimate at each output instant.
    pub estimates: Vec<Estimate>,
    /// IMU samples used (100 Hz prediction steps).
    pub steps: u64,
    /// Wall time of the replay (s).
    pub wall_s: f64,
}

/// A replay that stops at each output instant, so several runs can be
/// driven side by side (the batched GPU runs): [`Replayer::advance`] pushes
/// samples until the next estimate is due. [`replay`] is the plain loop
/// over it.
#[derive(Debug, Clone)]
pub struct Replayer {
    t0: f64,
    before: BTreeMap<String, usize>,
    samples: Vec<SensorSample>,
    next: usize,
    period: f64,
    next_out: f64,
    flushed: bool,
    imu_samples: usize,
    last: Option<SensorSample>,
}

impl Replayer {
    /// The replay of every sample of `log` from the navigator's time on,
    /// with an estimate every `1/output_rate_hz` seconds of mission time
    /// (`0 < output_rate_hz <=` [`crate::log::MAX_OUTPUT_RATE_HZ`]; the
    /// error names `rate`, the option's name).
    pub fn new(nav: &Navigator, log: &MissionLog, output_rate_hz: f64) -> Result<Replayer> {
        Self::starting_at(log, nav.time(), output_rate_hz)
    }

    /// The replay of every sample of `log` from time `t0` (s) on, the first
    /// output instant at `t0`.
    fn starting_at(log: &MissionLog, t0: f64, output_rate_hz: f64) -> Result<Replayer> {
        check_output_rate("rate", output_rate_hz)?;
        let samples = merged_samples(log, t0);
        let imu_samples = samples
            .iter()
            .filter(|s| matches!(s, SensorSample::Imu(_)))
            .count();
        Ok(Replayer {
            t0,
            before: rows_before(log, t0),
            samples,
            next: 0,
            period: 1.0 / output_rate_hz,
            next_out: t0,
            flushed: false,
            imu_samples,
            last: None,
        })
    }

    /// Where the replay stands, to resume it later with [`Replayer::resume`].
    pub fn position(&self) -> ReplayPosition {
        ReplayPosition {
            t0: self.t0,
            pushed: self.next,
            next_rows: self.next_rows(self.next),
            next_output_t: self.next_out,
        }
    }

    /// For each stream file of the log, the index of the data row that
    /// comes after the first `pushed` merged samples.
    fn next_rows(&self, pushed: usize) -> BTreeMap<String, usize> {
        let mut rows = self.before.clone();
        for s in &self.samples[..pushed.min(self.samples.len())] {
            *rows.entry(stream_file(s).to_string()).or_insert(0) += 1;
        }
        rows
    }

    /// The replay of `log` resumed at `pos` (taken by [`Replayer::position`]
    /// on the same log at the same rate). An error, saying what differs,
    /// when the log's streams do not have the rows `pos` expects next.
    pub fn resume(log: &MissionLog, output_rate_hz: f64, pos: &ReplayPosition) -> Result<Replayer> {
        let mut r = Self::starting_at(log, pos.t0, output_rate_hz)?;
        if pos.pushed > r.samples.len() || r.next_rows(pos.pushed) != pos.next_rows {
            return Err(Error::Other(format!(
                "the replay position does not fit this log: it expects the next rows {:?} after \
                 {} samples from t = {} s; this log has {} samples from there",
                pos.next_rows,
                pos.pushed,
                f64_to_string(pos.t0),
                r.samples.len()
            )));
        }
        if !pos.next_output_t.is_finite() {
            return Err(Error::Other(format!(
                "the replay position's next output instant is {}; expected a finite time",
                pos.next_output_t
            )));
        }
        r.next = pos.pushed;
        r.next_out = pos.next_output_t;
        r.last = pos.pushed.checked_sub(1).map(|i| r.samples[i]);
        Ok(r)
    }

    /// Push samples until an estimate is due (`Ok(true)`: read it now, at
    /// the first IMU sample at or after the output instant) or the log ends
    /// (`Ok(false)`, after the navigator's flush).
    pub fn advance(&mut self, nav: &mut Navigator) -> Result<bool> {
        while let Some(s) = self.samples.get(self.next).copied() {
            self.next += 1;
            self.last = Some(s);
            let is_imu = matches!(s, SensorSample::Imu(_));
            nav.push(s).map_err(|e| self.at_imu_row(e, is_imu))?;
            if is_imu && nav.time() >= self.next_out - 1e-9 {
                let p = self.period;
                self.next_out += p * ((nav.time() - self.next_out) / p + 1.0).floor().max(1.0);
                return Ok(true);
            }
        }
        if !self.flushed {
            nav.flush()?;
            self.flushed = true;
        }
        Ok(false)
    }

    /// An IMU-gap error raised by pushing an IMU sample, with the `imu.csv`
    /// line of that sample (the header is line 1; counted over the rows
    /// read, so rows dropped by `--skip-bad-rows` shift it); other errors
    /// as they are.
    fn at_imu_row(&self, e: Error, is_imu: bool) -> Error {
        match e {
            Error::Param { name, message } if is_imu && name.starts_with("imu_gap") => {
                // rows of imu.csv up to and with the sample just pushed
                let rows = self
                    .next_rows(self.next)
                    .get("imu.csv")
                    .copied()
                    .unwrap_or(0);
                let line = rows + 1;
                Error::Param {
                    name,
                    message: format!("imu.csv line {line}: {message}"),
                }
            }
            other => other,
        }
    }

    /// Samples pushed so far and in all.
    pub fn progress(&self) -> (usize, usize) {
        (self.next, self.samples.len())
    }

    /// Estimates a replay of this log will read (an upper bound, for
    /// allocation): one per output period over the log's span, but never
    /// more than one per IMU sample (each is read at one), so the bound
    /// follows the data, not a time or rate written in it.
    pub fn expected_estimates(&self) -> usize {
        let by_span = log_span(&self.samples) / self.period;
        let by_imu = self.imu_samples.saturating_add(2);
        if by_span.is_finite() && by_span >= 0.0 {
            (by_span as usize).saturating_add(2).min(by_imu)
        } else {
            by_imu
        }
    }

    /// `Ok` when every number of `est` that `estimate.csv` holds is finite;
    /// otherwise an error naming the input sample after which it became
    /// non-finite (stream and time), not the output.
    pub fn check_estimate(&self, est: &Estimate) -> Result<()> {
        if estimate_is_finite(est) {
            return Ok(());
        }
        let after = match &self.last {
            Some(s) => format!(
                "after the {} sample at t = {} s ({})",
                s.kind().name(),
                f64_to_string(s.t()),
                stream_file(s)
            ),
            None => "before any sample".to_string(),
        };
        Err(Error::Other(format!(
            "the filter's estimate became non-finite at t = {} s, {after}: the input near that time is the likely cause (check it, or read the log with --skip-bad-rows); no estimate.csv was written",
            f64_to_string(est.t)
        )))
    }
}

/// Where a [`Replayer`] stands: what resumes it on the same log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayPosition {
    /// The time the replay started from (s): the navigator's initial time;
    /// rows before it are not replayed.
    pub t0: f64,
    /// Merged samples pushed so far.
    pub pushed: usize,
    /// For each stream file of the log (`imu.csv`, ...), the 0-based index
    /// of its next data row to push.
    pub next_rows: BTreeMap<String, usize>,
    /// The next output instant (s, mission time).
    pub next_output_t: f64,
}

/// For each stream file `log` has, its rows before `t0` (s), which a
/// replay from `t0` skips.
fn rows_before(log: &MissionLog, t0: f64) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    macro_rules! add {
        ($stream:expr, $file:expr) => {
            if let Some(rows) = &$stream {
                m.insert($file.to_string(), rows.iter().filter(|r| r.t < t0).count());
            }
        };
    }
    add!(log.imu, "imu.csv");
    add!(log.compass, "compass.csv");
    add!(log.dvl, "dvl.csv");
    add!(log.gps, "gps.csv");
    add!(log.gps_fix, "gps_fix.csv");
    add!(log.depth, "depth.csv");
    m
}

/// The file a sample comes from (mission-log-format.md, "Streams").
pub fn stream_file(s: &SensorSample) -> &'static str {
    match s {
        SensorSample::Imu(_) => "imu.csv",
        SensorSample::Compass(_) => "compass.csv",
        SensorSample::Dvl(_) => "dvl.csv",
        SensorSample::Gps(_) => "gps.csv",
        SensorSample::GpsFix(_) => "gps_fix.csv",
        SensorSample::Depth(_) => "depth.csv",
    }
}

/// True when the state, attitude, 1-sigmas and N_eff of `e` are finite.
pub fn estimate_is_finite(e: &Estimate) -> bool {
    e.t.is_finite()
        && e.pos.iter().all(|x| x.is_finite())
        && e.vel.iter().all(|x| x.is_finite())
        && e.q.iter().all(|x| x.is_finite())
        && e.cov_pos.diagonal().iter().all(|x| x.is_finite())
        && e.cov_vel.diagonal().iter().all(|x| x.is_finite())
        && e.ess.is_none_or(f64::is_finite)
}

/// Push every sample of `log` from the navigator's time on, reading the
/// estimate every `1/output_rate_hz` seconds of mission time (at the first
/// IMU sample at or after each output instant). `on_progress(done, total)`
/// is called about every 4096 samples.
pub fn replay(
    nav: &mut Navigator,
    log: &MissionLog,
    output_rate_hz: f64,
    on_progress: impl FnMut(usize, usize),
) -> Result<ReplayOutput> {
    let start = Instant::now();
    let mut r = Replayer::new(nav, log, output_rate_hz)?;
    let estimates = r.run_to_end(nav, on_progress, |_, _, _| Ok(()))?;
    Ok(ReplayOutput {
        estimates,
        steps: nav.stats().imu_samples,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

impl Replayer {
    /// Replay to the end of the log: read and check the estimate at each
    /// output instant, call `on_estimate(navigator, replayer, estimates so
    /// far)` after each is kept (a snapshot may be taken there), and
    /// `on_progress(done, total)` about every 4096 samples and at the end.
    pub fn run_to_end(
        &mut self,
        nav: &mut Navigator,
        mut on_progress: impl FnMut(usize, usize),
        mut on_estimate: impl FnMut(&Navigator, &Replayer, &[Estimate]) -> Result<()>,
    ) -> Result<Vec<Estimate>> {
        let mut estimates = Vec::with_capacity(self.expected_estimates());
        let mut said = 0;
        while self.advance(nav)? {
            let est = nav.estimate();
            self.check_estimate(&est)?;
            estimates.push(est);
            on_estimate(nav, self, &estimates)?;
            let (done, total) = self.progress();
            if done >= said + 4096 {
                on_progress(done, total);
                said = done;
            }
        }
        let (_, total) = self.progress();
        on_progress(total, total);
        Ok(estimates)
    }
}

fn log_span(samples: &[SensorSample]) -> f64 {
    match (samples.first(), samples.last()) {
        (Some(a), Some(b)) => (b.t() - a.t()).max(0.0),
        _ => 0.0,
    }
}
