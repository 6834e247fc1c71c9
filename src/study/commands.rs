//! The `simulate`, `run` (its output folder) and `score` subcommands as
//! library calls, so that the CLI and the bindings do the same thing.

use std::path::Path;

use super::metrics::score;
use super::run::{score_options, RunResult};
use super::summary::RunSummary;
use crate::log::{write_estimates, EstimateRow, MissionLog};
use crate::sim::{simulate, Case, Scenario, SimOptions};
use crate::{Error, Result};

/// A simulated mission, as [`simulate_to_folder`] wrote it.
pub struct SimulatedLog {
    /// The scenario flown.
    pub scenario: Scenario,
    /// The options (case, noise seed) it was flown with.
    pub options: SimOptions,
    /// The log written.
    pub log: MissionLog,
}

/// `auvnav simulate`: fly `scenario` (`seed`, `quick` or a scenario TOML
/// file) in case `case` (1 or 2) with noise seed `seed` (default: the
/// scenario's) and write the mission log folder `out`.
pub fn simulate_to_folder(
    scenario: &str,
    case: u32,
    seed: Option<u64>,
    noise_free: bool,
    progress: bool,
    out: &Path,
) -> Result<SimulatedLog> {
    let sc = Scenario::from_name_or_file(scenario)?;
    let options = SimOptions {
        case: Case::from_number(case)?,
        seed: seed.unwrap_or(sc.seed),
        noise: !noise_free,
        progress,
    };
    let log = simulate(&sc, &options)?;
    log.write(out)?;
    Ok(SimulatedLog {
        scenario: sc,
        options,
        log,
    })
}

/// `auvnav run`'s output: `out/estimate.csv` and `out/summary.json`
/// (`out` created).
pub fn write_run_folder(out: &Path, result: &RunResult) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_estimates(out.join("estimate.csv"), &result.rows)?;
    result.summary.write(&out.join("summary.json"))
}

/// `auvnav score`: the metrics of estimate rows `rows` against the truth
/// of `log` (read from `log_dir`, named in the error when it has no truth).
pub fn score_estimates(
    log: &MissionLog,
    log_dir: &Path,
    rows: &[EstimateRow],
) -> Result<RunSummary> {
    let truth = log
        .truth
        .as_deref()
        .filter(|t| !t.is_empty())
        .ok_or_else(|| {
            Error::Other(format!(
                "{}: scoring needs truth.csv (a log written by the simulator has it)",
                log_dir.display()
            ))
        })?;
    let (metrics, _) = score(truth, rows, None, &score_options(&log.meta))?;
    Ok(RunSummary::from_metrics(Some(metrics)))
}
