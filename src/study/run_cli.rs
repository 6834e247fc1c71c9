//! `auvnav run`'s arguments (clap) and what it does, as a library call:
//! read the log, run the filter (taking a snapshot with `--snapshot-at T
//! --snapshot FILE`) or continue a snapshot (`--restore FILE`), write
//! `estimate.csv` and `summary.json`.
//!
//! `--restore FILE` takes the filter and every option that shapes the run
//! (filter, particles, resampling, backend, GPS use, initial state, config,
//! rate, seed, `--skip-bad-rows`) from FILE; giving one of them beside it
//! is refused (clap names both options), so a command line never says one
//! thing and runs another.

use std::path::PathBuf;

use super::cli::{FilterArgs, RunArgs, DEFAULT_SEED};
use super::commands::write_run_folder;
use super::resume::{restore_run, run_log_with_snapshot, SnapshotRequest, SnapshotTaken};
use super::run::{add_skipped_counts, missing_streams, run_log, RunResult};
use super::snapshot::RunSnapshot;
use crate::log::{MissionLog, ReadOptions};
use crate::{Error, Result};

/// `auvnav run` (SPEC, "CLI contract").
#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct RunCommandArgs {
    /// The mission log folder.
    #[arg(long)]
    pub log: PathBuf,
    /// ekf, ukf, eskf, bootstrap, regularized, mcl, auxiliary, mapr, rbpf, epf or upf (the EPF/UPF on the CPU only).
    #[arg(long, required_unless_present = "restore")]
    pub filter: Option<String>,
    /// Particles (particle filters; default: the config's `[particle] particles`, 1000).
    #[arg(long)]
    pub particles: Option<usize>,
    /// Resampling, backend, GPS use, initial state, config, output rate.
    #[command(flatten)]
    pub options: FilterArgs,
    /// Seed of the filter's own random numbers.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Take a snapshot at the first output instant at or after T (s, mission
    /// time, within the log's IMU span) into --snapshot FILE; the run goes on.
    #[arg(
        long,
        value_name = "T",
        requires = "snapshot",
        allow_negative_numbers = true
    )]
    pub snapshot_at: Option<f64>,
    /// The snapshot file --snapshot-at writes (JSON).
    #[arg(long, value_name = "FILE", requires = "snapshot_at")]
    pub snapshot: Option<PathBuf>,
    /// Continue the run saved in FILE (by --snapshot) on the same log: the
    /// filter, backend and options come from FILE; estimate.csv holds the
    /// rows after the snapshot instant.
    #[arg(long, value_name = "FILE", conflicts_with_all = [
        "filter", "particles", "resampling", "backend", "gps", "init", "config", "rate",
        "seed", "skip_bad_rows",
    ])]
    pub restore: Option<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Skip rows that are malformed or outside their instrument's range
    /// (counted in summary.json's `counts`, said once on stderr) instead
    /// of stopping at the first one.
    #[arg(long)]
    pub skip_bad_rows: bool,
}

/// What `auvnav run` did.
pub struct RunOutcome {
    /// The rows written to `estimate.csv` and the summary.
    pub result: RunResult,
    /// The filter's name.
    pub filter: String,
    /// The snapshot taken (`--snapshot-at`).
    pub snapshot: Option<SnapshotTaken>,
    /// The instant the run was restored from (`--restore`), s.
    pub restored_from: Option<f64>,
}

impl RunCommandArgs {
    /// The filter options (`None` with `--restore`).
    pub fn run_args(&self) -> Option<RunArgs> {
        Some(RunArgs {
            filter: self.filter.clone()?,
            particles: self.particles,
            options: self.options.clone(),
            seed: self.seed,
        })
    }

    fn request(&self) -> Option<SnapshotRequest> {
        match (self.snapshot_at, &self.snapshot) {
            (Some(at_s), Some(file)) => Some(SnapshotRequest {
                at_s,
                file: file.clone(),
            }),
            _ => None,
        }
    }
}

/// Read the log at `args.log` the way `skip_bad_rows` asks, saying on
/// stderr what was skipped and which streams are missing.
fn read_log(
    args: &RunCommandArgs,
    skip_bad_rows: bool,
) -> Result<(MissionLog, crate::log::ReadReport)> {
    let dir = &args.log;
    let (log, report) = MissionLog::read_checked(dir, &ReadOptions { skip_bad_rows })?;
    if report.total_skipped() > 0 {
        let first = report.streams.iter().find_map(|s| s.first_skipped.as_ref());
        eprintln!(
            "auvnav run: --skip-bad-rows: skipped {} bad row(s) of {} (the first: {})",
            report.total_skipped(),
            dir.display(),
            first.map_or_else(String::new, |e| e.to_string())
        );
    }
    let missing = missing_streams(&log);
    if !missing.is_empty() && log.imu.as_ref().is_some_and(|r| !r.is_empty()) {
        eprintln!(
            "auvnav run: {} has no {}; running without {} (listed in summary.json's missing_streams)",
            dir.display(),
            missing.join(", "),
            if missing.len() == 1 { "it" } else { "them" }
        );
    }
    Ok((log, report))
}

/// Run `auvnav run` with `args`; `on_progress(done, total)` follows the
/// samples. Writes `args.out` (and the snapshot file) and returns what it
/// wrote.
pub fn run_command(
    args: &RunCommandArgs,
    on_progress: impl FnMut(usize, usize),
) -> Result<RunOutcome> {
    let req = args.request();
    if let Some(file) = &args.restore {
        let snap = RunSnapshot::read(file)?;
        let skip = snap.recipe.skip_bad_rows;
        let (log, report) = read_log(args, skip)?;
        let (mut result, taken) =
            restore_run(&log, &args.log, &snap, file, req.as_ref(), on_progress)?;
        if skip {
            add_skipped_counts(&mut result.summary, &report);
        }
        write_run_folder(&args.out, &result)?;
        return Ok(RunOutcome {
            result,
            filter: snap.recipe.spec.filter.clone(),
            snapshot: taken,
            restored_from: Some(snap.position.t_snapshot),
        });
    }
    let run = args
        .run_args()
        .ok_or_else(|| Error::param("filter", "expected --filter NAME or --restore FILE"))?;
    let spec = run.to_spec()?;
    let (log, report) = read_log(args, args.skip_bad_rows)?;
    let (mut result, taken) = match &req {
        Some(q) => {
            let (r, t) = run_log_with_snapshot(&log, &spec, args.skip_bad_rows, q, on_progress)?;
            (r, Some(t))
        }
        None => (run_log(&log, &spec, on_progress)?, None),
    };
    if args.skip_bad_rows {
        add_skipped_counts(&mut result.summary, &report);
    }
    write_run_folder(&args.out, &result)?;
    Ok(RunOutcome {
        result,
        filter: spec.filter,
        snapshot: taken,
        restored_from: None,
    })
}
