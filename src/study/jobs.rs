//! One study job's work, shared by the study's two schedulers (the per-run
//! CPU path in [`super::montecarlo`] and the batched GPU path in
//! [`super::gpu_study`]): a (case, run) [`Job`], its simulated log, the
//! `auvnav run` spec of each cell, running a cell and saving its run
//! record, and the truth track written once per case.

use std::collections::BTreeSet;
use std::sync::Mutex;

use super::metrics::{nav_error, truth_at};
use super::records::{
    is_particle_filter, round_sig, write_json_atomic, CellKey, NeesBlocks, RunRecord, SeriesRecord,
    TruthTrack,
};
use super::run::{run_log, BackendChoice, RunResult, RunSpec};
use super::spec::{StudyOptions, StudySpec};
use crate::log::MissionLog;
use crate::sim::{simulate, Case, Scenario, SimOptions};
use crate::{Error, Result};

/// One (case, run) of the study and the cells it still lacks.
pub(super) struct Job {
    pub(super) case: u32,
    pub(super) run: u64,
    pub(super) cells: Vec<CellKey>,
}

/// Run `run`'s noise seed (also its filters' seed).
pub(super) fn noise_seed(spec: &StudySpec, run: u64) -> u64 {
    spec.base_seed.wrapping_add(run)
}

/// Simulate the log of one (case, run).
pub(super) fn simulate_job(spec: &StudySpec, scenario: &Scenario, job: &Job) -> Result<MissionLog> {
    let sim = SimOptions {
        case: Case::from_number(job.case)?,
        seed: noise_seed(spec, job.run),
        noise: true,
        progress: false,
    };
    simulate(scenario, &sim)
}

/// What `auvnav run` is told for `cell` of the run with `noise_seed`
/// (`--backend` is the particle filters'; Kalman filters run on the CPU).
pub(super) fn cell_spec(opts: &StudyOptions, cell: &CellKey, noise_seed: u64) -> RunSpec {
    RunSpec {
        filter: cell.filter.clone(),
        particles: cell.particles.unwrap_or(opts.config.particle.particles),
        resampling: opts.resampling,
        backend: if is_particle_filter(&cell.filter) {
            opts.backend
        } else {
            BackendChoice::Cpu
        },
        gps: opts.gps,
        init: opts.init,
        seed: noise_seed,
        config: opts.config,
        particle: opts.config.particle,
        output_rate_hz: opts.output_rate_hz,
    }
}

/// Write the run record of `cell`, run `run`, from its result.
pub(super) fn save_run(
    opts: &StudyOptions,
    cell: &CellKey,
    run: u64,
    noise_seed: u64,
    log: &MissionLog,
    result: &RunResult,
) -> Result<()> {
    let record = make_record(cell, run, noise_seed, log, result, opts)?;
    write_json_atomic(&cell.run_path(&opts.out, run), &record, false)
}

/// Run `cell` on the log of run `run` by itself and save it.
pub(super) fn run_cell(
    opts: &StudyOptions,
    spec: &StudySpec,
    cell: &CellKey,
    run: u64,
    log: &MissionLog,
) -> Result<()> {
    let seed = noise_seed(spec, run);
    let result = run_log(log, &cell_spec(opts, cell, seed), |_, _| {})?;
    save_run(opts, cell, run, seed, log, &result)
}

/// Write the truth track of `case` (downsampled to the series rate) once
/// per study folder.
pub(super) fn write_truth_once(
    opts: &StudyOptions,
    log: &MissionLog,
    case: u32,
    written: &Mutex<BTreeSet<u32>>,
) -> Result<()> {
    let mut w = written.lock().unwrap_or_else(|p| p.into_inner());
    if w.contains(&case) {
        return Ok(());
    }
    let path = opts.out.join("truth").join(format!("case{case}.json"));
    if !path.exists() {
        let truth = log.truth.as_deref().unwrap_or(&[]);
        let period = 1.0 / opts.series_rate_hz;
        let mut track = TruthTrack {
            case,
            t: Vec::new(),
            pos: Vec::new(),
        };
        let mut next_t = truth.first().map_or(0.0, |r| r.t);
        for r in truth {
            if r.t >= next_t - 1e-9 {
                track.t.push((r.t * 1e3).round() / 1e3);
                track.pos.push(r.pos.map(round_sig));
                next_t += period;
            }
        }
        write_json_atomic(&path, &track, false)?;
    }
    w.insert(case);
    Ok(())
}

/// The per-block NEES time averages of a run (see [`NeesBlocks`]).
fn nees_blocks(log: &MissionLog, result: &RunResult) -> Option<NeesBlocks> {
    let truth = log.truth.as_deref()?;
    let mut acc = NeesBlocks::default();
    for e in &result.estimates {
        let (Some(p), Some(tr)) = (e.cov_nav, truth_at(truth, e.t)) else {
            continue;
        };
        let err = nav_error(&e.to_row(), &tr);
        let mut vals = [0.0; 3];
        let mut ok = true;
        for (b, v) in vals.iter_mut().enumerate() {
            let sub = p.fixed_view::<3, 3>(3 * b, 3 * b).into_owned();
            let eb = err.fixed_rows::<3>(3 * b).into_owned();
            match sub.cholesky() {
                Some(ch) => *v = eb.dot(&ch.solve(&eb)),
                None => ok = false,
            }
        }
        if ok {
            acc.vel += vals[0];
            acc.pos += vals[1];
            acc.att += vals[2];
            acc.count += 1;
        }
    }
    (acc.count > 0).then(|| {
        let n = acc.count as f64;
        NeesBlocks {
            vel: acc.vel / n,
            pos: acc.pos / n,
            att: acc.att / n,
            count: acc.count,
        }
    })
}

fn make_record(
    cell: &CellKey,
    run: u64,
    noise_seed: u64,
    log: &MissionLog,
    result: &RunResult,
    opts: &StudyOptions,
) -> Result<RunRecord> {
    let (Some(metrics), Some(series)) = (result.summary.metrics.clone(), result.series.as_ref())
    else {
        return Err(Error::Other(format!(
            "case {} {} run {run}: the simulated log has no truth to score against",
            cell.case,
            cell.label()
        )));
    };
    let stride = ((opts.output_rate_hz / opts.series_rate_hz).round() as usize).max(1);
    let mut down = SeriesRecord::default();
    let mut track = Vec::new();
    let mut j = 0;
    for i in (0..series.t.len()).step_by(stride) {
        let t = series.t[i];
        down.t.push((t * 1e3).round() / 1e3);
        down.pos_err.push(round_sig(series.pos_err[i]));
        down.cross_track.push(round_sig(series.cross_track[i]));
        down.surge_err.push(round_sig(series.surge_err[i]));
        down.nees.push(series.nees[i].map(round_sig));
        down.submerged.push(series.submerged[i]);
        if run == 0 {
            while j < result.rows.len() && result.rows[j].t < t {
                j += 1;
            }
            if let Some(r) = result.rows.get(j) {
                track.push([round_sig(r.pos[0]), round_sig(r.pos[1])]);
            }
        }
    }
    Ok(RunRecord {
        cell: cell.clone(),
        run,
        noise_seed,
        filter_seed: noise_seed,
        metrics,
        nees_blocks: nees_blocks(log, result),
        wall_s: result.summary.wall_s.unwrap_or(0.0),
        steps: result.summary.steps.unwrap_or(0),
        backend: result.summary.backend.clone().unwrap_or_default(),
        adapter: result.summary.adapter.as_ref().map(ToString::to_string),
        rejected: result.summary.rejected.clone(),
        series: down,
        track: (run == 0).then_some(track),
    })
}
