//! `auvnav run --snapshot-at T --snapshot FILE` and `auvnav run --restore
//! FILE` as library calls: a run that writes its whole state at the first
//! output instant at or after `T` and goes on, and a run that takes that
//! state back and continues the same log, its estimate rows (those with `t`
//! after the snapshot instant) byte-identical to the uninterrupted run's.
//! Everything goes through the [`crate::filter::Filter`] trait's snapshot
//! and restore, so a filter on any backend that implements them works.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::replay::Replayer;
use super::run::{
    finish_run, initial_state, require_imu, start_navigator, BackendChoice, FinishedRun, RunResult,
    RunSpec, StartedRun,
};
use super::snapshot::{LogIdentity, RunRecipe, RunSnapshot, SnapshotPosition};
use crate::filter::{Estimate, Navigator};
use crate::log::number::f64_to_string;
use crate::log::MissionLog;
use crate::{Error, Result};

/// `--snapshot-at T --snapshot FILE`.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotRequest {
    /// `T` (s, mission time): the snapshot is taken at the first output
    /// instant at or after it.
    pub at_s: f64,
    /// `FILE`, written when the snapshot is taken.
    pub file: PathBuf,
}

/// The snapshot a run took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapshotTaken {
    /// The output instant it was taken at (s): the `t` of estimate row `row`.
    pub t: f64,
    /// The index of that row in the run's estimate rows.
    pub row: usize,
}

/// What drives a replay: the navigator and its recipe, for the snapshots.
struct Drive<'a> {
    log: &'a MissionLog,
    recipe: &'a RunRecipe,
    identity: Option<LogIdentity>,
}

impl Drive<'_> {
    /// Replay from `r` to the end; with `req`, snapshot at the first
    /// estimate at or after `req.at_s`.
    fn replay(
        &mut self,
        nav: &mut Navigator,
        r: &mut Replayer,
        req: Option<&SnapshotRequest>,
        on_progress: impl FnMut(usize, usize),
    ) -> Result<(Vec<Estimate>, Option<SnapshotTaken>)> {
        let mut taken = None;
        let estimates = r.run_to_end(nav, on_progress, |nav, r, estimates| {
            let t = estimates.last().map_or(f64::NAN, |e| e.t);
            if let Some(q) = req.filter(|q| taken.is_none() && t >= q.at_s) {
                self.snapshot(nav, r, t, &q.file)?;
                taken = Some(SnapshotTaken {
                    t,
                    row: estimates.len() - 1,
                });
            }
            Ok(())
        })?;
        if let (Some(q), None) = (req, taken) {
            return Err(Error::param(
                "snapshot-at",
                format!(
                    "got {} s, but the run has no output instant at or after it (the last \
                     estimate is at t = {} s); expected a time within the run's estimates; \
                     {} was not written",
                    f64_to_string(q.at_s),
                    estimates.last().map_or("-".into(), |e| f64_to_string(e.t)),
                    q.file.display()
                ),
            ));
        }
        Ok((estimates, taken))
    }

    fn snapshot(&mut self, nav: &Navigator, r: &Replayer, t: f64, file: &Path) -> Result<()> {
        let identity = match self.identity.take() {
            Some(i) => i,
            None => LogIdentity::of(self.log)?,
        };
        let navigator = nav.snapshot().map_err(|e| {
            Error::param(
                "snapshot",
                format!(
                    "the `{}` filter on the {} backend cannot take a snapshot: {e}",
                    self.recipe.spec.filter,
                    backend_name(self.recipe.spec.backend)
                ),
            )
        })?;
        let snap = RunSnapshot {
            recipe: self.recipe.clone(),
            log: identity,
            position: SnapshotPosition {
                t_snapshot: t,
                replay: r.position(),
            },
            navigator,
        };
        let out = snap.write(file);
        self.identity = Some(snap.log);
        out
    }
}

fn backend_name(b: BackendChoice) -> &'static str {
    match b {
        BackendChoice::Gpu => "gpu",
        _ => "cpu",
    }
}

/// The request's time checked against the log: finite and within the IMU's
/// span (the error names `snapshot-at` and gives the span).
pub fn check_snapshot_at(log: &MissionLog, at_s: f64) -> Result<()> {
    let imu = log.imu.as_deref().unwrap_or(&[]);
    let (Some(a), Some(b)) = (imu.first(), imu.last()) else {
        return Ok(()); // require_imu says what is wrong
    };
    if !(at_s.is_finite() && at_s >= a.t && at_s <= b.t) {
        return Err(Error::param(
            "snapshot-at",
            format!(
                "got {at_s} s; expected a mission time within the log's IMU span, {} to {} s",
                f64_to_string(a.t),
                f64_to_string(b.t)
            ),
        ));
    }
    Ok(())
}

fn finish(
    log: &MissionLog,
    spec: &RunSpec,
    nav: &Navigator,
    estimates: Vec<Estimate>,
    started: Instant,
    adapter: Option<super::summary::AdapterSummary>,
) -> Result<RunResult> {
    finish_run(
        log,
        spec,
        FinishedRun {
            estimates,
            filter_stats: nav.filter_stats(),
            particle_stats: nav.filter().particle_stats(),
            nav_stats: nav.stats(),
            wall_s: started.elapsed().as_secs_f64(),
            steps: nav.stats().imu_samples,
            backend: backend_name(spec.backend).to_string(),
            adapter,
        },
    )
}

/// [`super::run::run_log`] with a snapshot: the same rows and summary,
/// and `req.file` written at the first output instant at or after
/// `req.at_s`. `skip_bad_rows` is how `log` was read (kept in the recipe,
/// so that the restore reads it the same way).
pub fn run_log_with_snapshot(
    log: &MissionLog,
    spec: &RunSpec,
    skip_bad_rows: bool,
    req: &SnapshotRequest,
    on_progress: impl FnMut(usize, usize),
) -> Result<(RunResult, SnapshotTaken)> {
    require_imu(log)?;
    check_snapshot_at(log, req.at_s)?;
    let started = Instant::now();
    let init = initial_state(log, spec.init, &spec.config)?;
    let StartedRun {
        mut nav,
        backend,
        adapter,
    } = start_navigator(spec, &init, &log.meta)?;
    let mut spec = spec.clone();
    // A restore rebuilds the filter on the backend it ran on.
    spec.backend = match backend.as_str() {
        "gpu" => BackendChoice::Gpu,
        _ => BackendChoice::Cpu,
    };
    let recipe = RunRecipe {
        spec,
        skip_bad_rows,
        init,
    };
    let mut r = Replayer::new(&nav, log, recipe.spec.output_rate_hz)?;
    let mut drive = Drive {
        log,
        recipe: &recipe,
        identity: None,
    };
    let (estimates, taken) = drive.replay(&mut nav, &mut r, Some(req), on_progress)?;
    let taken = taken.ok_or_else(|| Error::Other("no snapshot taken".into()))?;
    let result = finish(log, &recipe.spec, &nav, estimates, started, adapter)?;
    Ok((result, taken))
}

/// `auvnav run --restore FILE`: the run of `snap` (read from `file`, named
/// in the errors) continued on `log` (read from `log_dir`, with the
/// recipe's `skip_bad_rows`) from the snapshot instant. Its rows are the
/// uninterrupted run's rows with `t` after the snapshot instant; its
/// summary's metrics are over those rows, its counters (`counts`,
/// `rejected`, `steps`) the filter's and navigator's, which the snapshot
/// carries, so they cover the whole log. With `req`, a further snapshot
/// is taken (its time after the restored instant).
pub fn restore_run(
    log: &MissionLog,
    log_dir: &Path,
    snap: &RunSnapshot,
    file: &Path,
    req: Option<&SnapshotRequest>,
    on_progress: impl FnMut(usize, usize),
) -> Result<(RunResult, Option<SnapshotTaken>)> {
    let in_file = |e: Error| Error::Other(format!("{}: {e}", file.display()));
    let found = LogIdentity::of(log)?;
    snap.log.check(&found, file, log_dir)?;
    require_imu(log)?;
    if let Some(q) = req {
        check_snapshot_at(log, q.at_s)?;
        if q.at_s <= snap.position.t_snapshot {
            return Err(Error::param(
                "snapshot-at",
                format!(
                    "got {} s; expected a time after the restored instant, {} s",
                    f64_to_string(q.at_s),
                    f64_to_string(snap.position.t_snapshot)
                ),
            ));
        }
    }
    let started = Instant::now();
    let recipe = &snap.recipe;
    let StartedRun {
        mut nav, adapter, ..
    } = start_navigator(&recipe.spec, &recipe.init, &log.meta).map_err(in_file)?;
    nav.restore(&snap.navigator).map_err(in_file)?;
    let mut r = Replayer::resume(log, recipe.spec.output_rate_hz, &snap.position.replay)
        .map_err(in_file)?;
    let mut drive = Drive {
        log,
        recipe,
        identity: Some(found),
    };
    let (estimates, taken) = drive.replay(&mut nav, &mut r, req, on_progress)?;
    let result = finish(log, &recipe.spec, &nav, estimates, started, adapter)?;
    Ok((result, taken))
}
