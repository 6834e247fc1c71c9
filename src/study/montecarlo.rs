//! The Monte Carlo study (`auvnav montecarlo`): the same trajectory flown
//! once per (case, run) with independent noise (noise seed = base seed + run
//! index), every filter run on that log, each run's metrics and downsampled
//! error series saved as it finishes ([`super::records`]), so a stopped study
//! resumes where it stopped and `--shard K/N` splits it over machines.
//!
//! A study folder is bound to a [`StudySpec`]: what decides the numbers of a
//! run file (scenario, base seed, initial state, filter configuration,
//! resampling, rates). A later call into the same folder must agree on every
//! one of those keys, or it is refused with the key named; it may ask for
//! more runs, cases, filters or particle counts, and computes only what is
//! missing.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use super::metrics::{nav_error, truth_at};
use super::records::{
    is_particle_filter, round_sig, write_json_atomic, CellKey, NeesBlocks, RunRecord, SeriesRecord,
    SessionRecord, TruthTrack,
};
use super::run::{run_log, BackendChoice, RunResult, RunSpec, FILTER_NAMES};
pub use super::spec::{Shard, StudyOptions, StudySpec, DEFAULT_BATCH, SPEC_KEYS, STUDY_FORMAT};
use crate::log::MissionLog;
use crate::sim::{simulate, Case, Scenario, SimOptions};
use crate::{Error, Result};

/// What a `montecarlo` call did.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyOutcome {
    /// Run records written.
    pub computed: usize,
    /// Run records that existed and were skipped.
    pub skipped: usize,
    /// Logs simulated.
    pub simulated: usize,
    /// Wall time (s).
    pub wall_s: f64,
}

fn validate(opts: &StudyOptions) -> Result<()> {
    if opts.runs == 0 {
        return Err(Error::param("runs", "expected at least 1"));
    }
    if opts.cases.is_empty() {
        return Err(Error::param("cases", "expected at least one case (1, 2)"));
    }
    for &c in &opts.cases {
        Case::from_number(c)?;
    }
    if opts.filters.is_empty() {
        return Err(Error::param("filters", "expected at least one filter"));
    }
    for f in &opts.filters {
        if !FILTER_NAMES.contains(&f.as_str()) {
            return Err(Error::param(
                "filters",
                format!("got `{f}`; expected some of {}", FILTER_NAMES.join(", ")),
            ));
        }
    }
    if opts.particles.is_empty() || opts.particles.contains(&0) {
        return Err(Error::param(
            "particles",
            "expected one or more counts, each at least 1",
        ));
    }
    let r = opts.output_rate_hz;
    if !(r > 0.0 && r.is_finite()) {
        return Err(Error::param("rate", format!("expected > 0 Hz, got {r}")));
    }
    let s = opts.series_rate_hz;
    if !(s > 0.0 && s <= r) {
        return Err(Error::param(
            "series_rate",
            format!("expected 0 < series rate <= output rate ({r} Hz), got {s}"),
        ));
    }
    if opts.threads == Some(0) {
        return Err(Error::param("threads", "expected at least 1"));
    }
    if opts.batch == 0 {
        return Err(Error::param(
            "batch",
            "expected at least 1 run per GPU batch (1: no batching)",
        ));
    }
    Ok(())
}

/// The cells of one case, in the order of `opts.filters` x `opts.particles`.
fn cells_of(opts: &StudyOptions, case: u32) -> Vec<CellKey> {
    let mut out = Vec::new();
    for f in &opts.filters {
        if is_particle_filter(f) {
            for &n in &opts.particles {
                out.push(CellKey {
                    case,
                    filter: f.clone(),
                    particles: Some(n),
                });
            }
        } else {
            out.push(CellKey {
                case,
                filter: f.clone(),
                particles: None,
            });
        }
    }
    out.dedup();
    out
}

/// Check the folder's spec against `spec` (or write it), merging coverage.
fn bind_folder(dir: &Path, spec: &StudySpec) -> Result<()> {
    let path = dir.join("study.json");
    let mut stored = if path.exists() {
        let old = StudySpec::read(dir)?;
        old.check_same(
            spec,
            &format!("{} was made with another spec", dir.display()),
        )?;
        old
    } else {
        spec.clone()
    };
    stored.merge_coverage(spec);
    write_json_atomic(&path, &stored, true)
}

/// One (case, run) of the study and the cells it still lacks.
pub(super) struct Job {
    pub(super) case: u32,
    pub(super) run: u64,
    pub(super) cells: Vec<CellKey>,
}

/// Run the study `opts` (see the module docs); `Ok` when every asked-for
/// run record exists at the end.
pub fn run_study(opts: &StudyOptions) -> Result<StudyOutcome> {
    validate(opts)?;
    let start = Instant::now();
    let started_unix_s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let scenario = Scenario::from_name_or_file(&opts.scenario)?;
    scenario.validate()?;
    let spec = StudySpec::new(opts, &scenario)?;
    std::fs::create_dir_all(&opts.out).map_err(|e| Error::io(&opts.out, e))?;
    bind_folder(&opts.out, &spec)?;

    // runs folded into the cells' aggregates (`auvnav compact`) are done too
    let folded: BTreeSet<(CellKey, u64)> = super::cells::load_cells(&opts.out)?
        .into_iter()
        .flat_map(|a| a.runs.into_iter().map(|r| (r.cell, r.run)))
        .collect();
    let mut jobs = Vec::new();
    let mut skipped = 0;
    for run in 0..opts.runs {
        if opts.shard.is_some_and(|s| !s.takes(run)) {
            continue;
        }
        for &case in &opts.cases {
            let (have, missing): (Vec<_>, Vec<_>) =
                cells_of(opts, case).into_iter().partition(|c| {
                    c.run_path(&opts.out, run).exists() || folded.contains(&(c.clone(), run))
                });
            skipped += have.len();
            if !missing.is_empty() {
                jobs.push(Job {
                    case,
                    run,
                    cells: missing,
                });
            }
        }
    }
    let total: usize = jobs.iter().map(|j| j.cells.len()).sum();
    let bar = progress_bar(opts.progress, total);
    let next = AtomicUsize::new(0);
    let computed = AtomicUsize::new(0);
    let simulated = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let first_err: Mutex<Option<Error>> = Mutex::new(None);
    let truth_written = Mutex::new(BTreeSet::new());
    let threads = opts
        .threads
        .unwrap_or_else(rayon::current_num_threads)
        .max(1);
    let workers = threads.min(jobs.len()).max(1);
    // a fresh name per call, even for calls of one process within a second
    let sessions_dir = opts.out.join("sessions");
    let session_path = (0u32..)
        .map(|n| sessions_dir.join(format!("{started_unix_s}-{}-{n}.json", std::process::id())))
        .find(|p| !p.exists())
        .unwrap_or_else(|| sessions_dir.join("session.json"));
    let session_lock = Mutex::new(());
    // rewritten after every (case, run), so a killed call still says what it did
    let write_session = |finished: bool| -> Result<()> {
        let _guard = session_lock.lock().unwrap_or_else(|p| p.into_inner());
        let session = SessionRecord {
            started_unix_s,
            wall_s: start.elapsed().as_secs_f64(),
            finished,
            shard: opts.shard.map(|s| s.to_string()),
            runs: opts.runs,
            filters: opts.filters.clone(),
            particles: opts.particles.clone(),
            cases: opts.cases.clone(),
            computed: computed.load(Ordering::Relaxed),
            skipped,
            simulated: simulated.load(Ordering::Relaxed),
            threads,
        };
        write_json_atomic(&session_path, &session, true)
    };
    write_session(false)?;
    let on_cell = |job: &Job, cell: &CellKey| {
        computed.fetch_add(1, Ordering::Relaxed);
        bar.set_message(format!(
            "case {} {} run {}",
            job.case,
            cell.label(),
            job.run
        ));
        bar.inc(1);
    };
    let on_simulated = |count: usize| {
        simulated.fetch_add(count, Ordering::Relaxed);
        // best effort: the run records are what matter
        let _ = write_session(false);
    };
    let fail = |e: Error| {
        stop.store(true, Ordering::Relaxed);
        let mut slot = first_err.lock().unwrap_or_else(|p| p.into_inner());
        slot.get_or_insert(e);
    };
    #[cfg(feature = "gpu")]
    let gpu_batch = super::gpu_study::batching(opts);
    #[cfg(not(feature = "gpu"))]
    let gpu_batch: Option<usize> = None;
    let work = || {
        #[cfg(feature = "gpu")]
        if let Some(b) = gpu_batch {
            let ctx = super::gpu_study::Chunks {
                opts,
                spec: &spec,
                scenario: &scenario,
                truth_written: &truth_written,
                on_cell: &on_cell,
                on_simulated: &on_simulated,
            };
            if let Err(e) = ctx.run(&jobs, b) {
                fail(e);
            }
            return;
        }
        let _ = gpu_batch;
        (0..workers).into_par_iter().for_each(|_| loop {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(job) = jobs.get(i) else { return };
            let res = run_job(opts, &spec, &scenario, job, &truth_written, |cell| {
                on_cell(job, cell)
            });
            match res {
                Ok(()) => on_simulated(1),
                Err(e) => return fail(e),
            }
        })
    };
    match opts.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| Error::Other(format!("thread pool: {e}")))?
            .install(work),
        None => work(),
    }
    bar.finish_and_clear();
    let outcome = StudyOutcome {
        computed: computed.load(Ordering::Relaxed),
        skipped,
        simulated: simulated.load(Ordering::Relaxed),
        wall_s: start.elapsed().as_secs_f64(),
    };
    write_session(true)?;
    match first_err.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some(e) => Err(e),
        None => Ok(outcome),
    }
}

fn progress_bar(show: bool, total: usize) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "montecarlo [{bar:32}] {pos}/{len} runs, {elapsed} elapsed, ETA {eta} ({msg})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar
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

/// Simulate one (case, run) and run every missing cell on it.
fn run_job(
    opts: &StudyOptions,
    spec: &StudySpec,
    scenario: &Scenario,
    job: &Job,
    truth_written: &Mutex<BTreeSet<u32>>,
    mut on_done: impl FnMut(&CellKey),
) -> Result<()> {
    let log = simulate_job(spec, scenario, job)?;
    write_truth_once(opts, &log, job.case, truth_written)?;
    for cell in &job.cells {
        run_cell(opts, spec, cell, job.run, &log)?;
        on_done(cell);
    }
    Ok(())
}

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
