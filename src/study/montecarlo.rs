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

use super::jobs::{run_cell, simulate_job, write_truth_once, Job};
use super::records::{is_particle_filter, write_json_atomic, CellKey, SessionRecord};
use super::run::FILTER_NAMES;
pub use super::spec::{Shard, StudyOptions, StudySpec, DEFAULT_BATCH, SPEC_KEYS, STUDY_FORMAT};
use crate::sim::{Case, Scenario};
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
