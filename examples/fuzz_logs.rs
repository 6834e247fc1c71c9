//! Fuzzes the mission-log reader and the replay on the stable toolchain
//! (issue 17, item 6): a few seconds of the quick mission, simulated once, is
//! mutated (byte flips, deleted, duplicated and swapped lines, swapped
//! fields, huge and special numbers, far-future times, truncated, emptied
//! and missing files, mission.toml edits), read as `auvnav run` reads it
//! (`MissionLog::read_checked`, strict or `--skip-bad-rows`) and replayed
//! through `run_log` (ekf, eskf, bootstrap and MAPR at small N, in turn).
//!
//! ```sh
//! cargo run --release --example fuzz_logs -- --iterations 1000000 --seed 1 --out docs/results/fuzz/fuzz.json
//! ```
//!
//! Each outcome is counted: `ok` (finite estimates), `read_error` and
//! `run_error` (a clean error), `panic` (caught by `catch_unwind`),
//! `nonfinite` (a run that ended with a non-finite estimate), `hang` (past
//! `--time-limit-ms`) and `abort` (the process died, e.g. the memory guard:
//! an allocation past `--mem-limit-mb` fails). The iterations run in a
//! worker process that the parent watches, so a hang or an abort is counted
//! and the worker restarted after it. Iteration `i` depends only on
//! `(seed, i)`: `--from i --iterations 1` replays it alone.

use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use auvnav::log::{MissionLog, ReadOptions};
use auvnav::sim::{simulate, Case, Scenario, SimOptions};
use auvnav::study::replay::estimate_is_finite;
use auvnav::study::run::{run_log, InitMode, RunSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Live heap bytes, and the most the worker may hold (0: no limit).
static LIVE: AtomicUsize = AtomicUsize::new(0);
static LIMIT: AtomicUsize = AtomicUsize::new(0);

/// The system allocator with a memory guard: an allocation that would take
/// the live bytes past [`LIMIT`] fails (Rust then aborts the worker).
struct Guarded;

unsafe impl GlobalAlloc for Guarded {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let lim = LIMIT.load(Ordering::Relaxed);
        let live = LIVE.fetch_add(l.size(), Ordering::Relaxed);
        if lim > 0 && live.saturating_add(l.size()) > lim {
            LIVE.fetch_sub(l.size(), Ordering::Relaxed);
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `alloc` with layout `l`.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Guarded = Guarded;

/// Command-line options.
#[derive(Debug, Clone)]
struct Opts {
    iterations: u64,
    seed: u64,
    from: u64,
    out: Option<PathBuf>,
    time_limit_ms: u64,
    mem_limit_mb: usize,
    duration_s: f64,
    particles: usize,
    worker: bool,
}

fn parse_opts() -> Result<Opts, String> {
    let mut o = Opts {
        iterations: 1000,
        seed: 1,
        from: 0,
        out: None,
        time_limit_ms: 5000,
        mem_limit_mb: 2048,
        duration_s: 3.0,
        particles: 16,
        worker: false,
    };
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < args.len() {
        let key = args[i].as_str();
        if key == "--worker" {
            o.worker = true;
            i += 1;
            continue;
        }
        let val = args
            .get(i + 1)
            .ok_or_else(|| format!("`{key}` needs a value"))?;
        let bad = |e: &dyn std::fmt::Display| format!("`{key} {val}`: {e}");
        match key {
            "--iterations" => o.iterations = val.parse().map_err(|e| bad(&e))?,
            "--seed" => o.seed = val.parse().map_err(|e| bad(&e))?,
            "--from" => o.from = val.parse().map_err(|e| bad(&e))?,
            "--out" => o.out = Some(PathBuf::from(val)),
            "--time-limit-ms" => o.time_limit_ms = val.parse().map_err(|e| bad(&e))?,
            "--mem-limit-mb" => o.mem_limit_mb = val.parse().map_err(|e| bad(&e))?,
            "--duration-s" => o.duration_s = val.parse().map_err(|e| bad(&e))?,
            "--particles" => o.particles = val.parse().map_err(|e| bad(&e))?,
            _ => return Err(format!("unknown option `{key}`")),
        }
        i += 2;
    }
    Ok(o)
}

/// The base log: the first `duration_s` seconds of the quick mission, case
/// 1, as the files `auvnav simulate` writes.
fn base_files(duration_s: f64) -> Result<BTreeMap<String, Vec<u8>>, String> {
    let sc = Scenario::from_name_or_file("quick").map_err(|e| e.to_string())?;
    let opts = SimOptions {
        case: Case::from_number(1).map_err(|e| e.to_string())?,
        seed: sc.seed,
        noise: true,
        progress: false,
    };
    let mut log = simulate(&sc, &opts).map_err(|e| e.to_string())?;
    macro_rules! cut {
        ($($s:ident),*) => {$(
            if let Some(rows) = log.$s.as_mut() {
                rows.retain(|r| r.t <= duration_s);
            }
        )*};
    }
    cut!(truth, imu, compass, dvl, gps, gps_fix, depth);
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    log.write(dir.path()).map_err(|e| e.to_string())?;
    let mut files = BTreeMap::new();
    for e in std::fs::read_dir(dir.path()).map_err(|e| e.to_string())? {
        let p = e.map_err(|e| e.to_string())?.path();
        let name = p
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        files.insert(name, std::fs::read(&p).map_err(|e| e.to_string())?);
    }
    Ok(files)
}

/// Numbers that break naive readers and filters.
const SPECIAL: [&str; 22] = [
    "1e300",
    "-1e300",
    "1e308",
    "-1.7976931348623157e308",
    "5e-324",
    "1e15",
    "1e9",
    "1e6",
    "2592001",
    "NaN",
    "inf",
    "-inf",
    "-0",
    "0",
    "-1",
    "",
    "abc",
    "0x10",
    "1e",
    "4294967296",
    "18446744073709551616",
    "99999999999999999999999999999999999999999",
];

/// Far-future (or past) times for a row's `t`.
const TIMES: [&str; 10] = [
    "1e6",
    "1e9",
    "1e15",
    "1e300",
    "2592000",
    "2592000.5",
    "100",
    "70",
    "-5",
    "-1e300",
];

fn lines(b: &[u8]) -> Vec<Vec<u8>> {
    b.split_inclusive(|&c| c == b'\n')
        .map(<[u8]>::to_vec)
        .collect()
}

fn set_field(line: &[u8], k: usize, val: &[u8]) -> Vec<u8> {
    let (body, nl) = match line.strip_suffix(b"\n") {
        Some(b) => (b, true),
        None => (line, false),
    };
    let mut f: Vec<&[u8]> = body.split(|&c| c == b',').collect();
    let k = k % f.len().max(1);
    if k < f.len() {
        f[k] = val;
    }
    let mut out = f.join(&b","[..]);
    if nl {
        out.push(b'\n');
    }
    out
}

/// One mutation of `files`, chosen by `rng`; returns its name.
fn mutate(files: &mut BTreeMap<String, Vec<u8>>, rng: &mut ChaCha8Rng) -> &'static str {
    let names: Vec<String> = files.keys().cloned().collect();
    if names.is_empty() {
        return "none";
    }
    let name = names[rng.random_range(0..names.len())].clone();
    let kind = rng.random_range(0..14u32);
    let Some(data) = files.get_mut(&name) else {
        return "none";
    };
    let mut ls = lines(data);
    let n = ls.len();
    // Rows (not the header) where one exists.
    let row = |rng: &mut ChaCha8Rng| if n > 1 { rng.random_range(1..n) } else { 0 };
    let what = match kind {
        0 if !data.is_empty() => {
            let i = rng.random_range(0..data.len());
            data[i] = rng.random();
            return "byte_flip";
        }
        1 if !data.is_empty() => {
            let i = rng.random_range(0..data.len());
            data[i] ^= 1 << rng.random_range(0..8);
            return "bit_flip";
        }
        2 if n > 0 => {
            ls.remove(row(rng));
            "delete_line"
        }
        3 if n > 0 => {
            let i = row(rng);
            let l = ls[i].clone();
            ls.insert(i, l);
            "duplicate_line"
        }
        4 if n > 2 => {
            let (a, b) = (row(rng), row(rng));
            ls.swap(a, b);
            "swap_lines"
        }
        5 if n > 0 => {
            let i = row(rng);
            let body = ls[i].strip_suffix(b"\n").unwrap_or(&ls[i]).to_vec();
            let mut f: Vec<Vec<u8>> = body.split(|&c| c == b',').map(<[u8]>::to_vec).collect();
            let (a, b) = (rng.random_range(0..f.len()), rng.random_range(0..f.len()));
            f.swap(a, b);
            let mut l = f.join(&b","[..]);
            l.push(b'\n');
            ls[i] = l;
            "swap_fields"
        }
        6 | 7 if n > 0 && name.ends_with(".csv") => {
            let i = row(rng);
            let v = SPECIAL[rng.random_range(0..SPECIAL.len())].as_bytes();
            let k = rng.random_range(0..16);
            ls[i] = set_field(&ls[i], k, v);
            "special_number"
        }
        8 | 9 if n > 1 && name.ends_with(".csv") => {
            // A far-future time, mostly on the last row (sorted order kept).
            let i = if rng.random_bool(0.5) {
                n - 1
            } else {
                row(rng)
            };
            let v = TIMES[rng.random_range(0..TIMES.len())].as_bytes();
            ls[i] = set_field(&ls[i], 0, v);
            "far_time"
        }
        10 if !data.is_empty() => {
            let keep = rng.random_range(0..data.len());
            data.truncate(keep);
            return "truncate";
        }
        11 => {
            files.remove(&name);
            return "remove_file";
        }
        12 => {
            let keep = usize::from(rng.random_bool(0.5) && n > 0);
            ls.truncate(keep);
            "empty_file"
        }
        _ if name == "mission.toml" && n > 0 => {
            // A number of mission.toml replaced by a special one.
            let i = rng.random_range(0..n);
            let l = String::from_utf8_lossy(&ls[i]).into_owned();
            if let Some((k, _)) = l.split_once('=') {
                let v = SPECIAL[rng.random_range(0..SPECIAL.len())];
                ls[i] = format!("{k}= {v}\n").into_bytes();
            }
            "toml_number"
        }
        _ if n > 0 => {
            let i = row(rng);
            let junk: Vec<u8> = (0..rng.random_range(0..40)).map(|_| rng.random()).collect();
            ls.insert(i, junk);
            "insert_junk"
        }
        _ => return "none",
    };
    *data = ls.concat();
    what
}

/// The filters replayed, one per iteration in turn.
const FILTERS: [&str; 6] = ["ekf", "eskf", "bootstrap", "ekf", "eskf", "mapr"];

/// One iteration: mutate, read, replay; returns the outcome's name and a
/// message for the unusual ones.
fn iteration(base: &BTreeMap<String, Vec<u8>>, o: &Opts, i: u64) -> (&'static str, String) {
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut files = base.clone();
    let k = rng.random_range(1..=3);
    let mut kinds = Vec::new();
    for _ in 0..k {
        kinds.push(mutate(&mut files, &mut rng));
    }
    let skip = rng.random_bool(0.3);
    let filter = FILTERS[(i % FILTERS.len() as u64) as usize];
    let init = if (i / 6).is_multiple_of(2) {
        InitMode::Sensors
    } else {
        InitMode::Truth
    };
    let tag = format!("{filter} {init:?} skip={skip} {kinds:?}");
    let log = match MissionLog::read_memory(
        Path::new("log"),
        &files,
        &ReadOptions {
            skip_bad_rows: skip,
        },
        true,
    ) {
        Ok((log, _)) => log,
        Err(e) => return classify_error("read_error", &e.to_string(), tag),
    };
    let spec = RunSpec {
        filter: filter.to_string(),
        particles: o.particles,
        init,
        seed: i,
        backend: auvnav::study::run::BackendChoice::Cpu,
        ..RunSpec::default()
    };
    match run_log(&log, &spec, |_, _| {}) {
        Ok(r) if r.estimates.iter().all(estimate_is_finite) => ("ok", String::new()),
        Ok(_) => ("nonfinite", tag),
        Err(e) => classify_error("run_error", &e.to_string(), tag),
    }
}

/// A clean error names a file or a parameter; one that does neither is
/// counted apart (`*_unnamed`) with its message.
fn classify_error(kind: &'static str, msg: &str, tag: String) -> (&'static str, String) {
    let named = msg.contains(".csv") || msg.contains(".toml") || msg.contains("parameter");
    match (named, kind) {
        (true, _) => (kind, String::new()),
        (false, "read_error") => ("read_error_unnamed", format!("{tag}: {msg}")),
        (false, _) => ("run_error_unnamed", format!("{tag}: {msg}")),
    }
}

/// The worker: runs iterations `from..from + iterations`, one line per
/// iteration on stdout (`S i` before, `E i outcome message` after).
fn worker(o: &Opts) -> Result<(), String> {
    LIMIT.store(o.mem_limit_mb << 20, Ordering::Relaxed);
    std::panic::set_hook(Box::new(|_| {}));
    let base = base_files(o.duration_s)?;
    let out = std::io::stdout();
    let mut out = out.lock();
    for i in o.from..o.from.saturating_add(o.iterations) {
        let _ = writeln!(out, "S {i}");
        let _ = out.flush();
        let got = std::panic::catch_unwind(|| iteration(&base, o, i));
        let (kind, msg) = match got {
            Ok(r) => r,
            Err(p) => {
                let m = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                ("panic", format!("{i}: {m}"))
            }
        };
        let _ = writeln!(out, "E {i} {kind} {}", msg.replace('\n', " "));
        let _ = out.flush();
    }
    Ok(())
}

/// What the parent counted.
#[derive(Default)]
struct Tally {
    counts: BTreeMap<String, u64>,
    examples: BTreeMap<String, Vec<String>>,
    done: u64,
}

impl Tally {
    fn add(&mut self, kind: &str, msg: String) {
        *self.counts.entry(kind.to_string()).or_default() += 1;
        self.done += 1;
        if !msg.is_empty() {
            let ex = self.examples.entry(kind.to_string()).or_default();
            if ex.len() < 8 {
                ex.push(msg);
            }
        }
    }
}

/// The parent: runs the worker, restarting it after a hang or an abort.
fn parent(o: &Opts) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let end = o.from.saturating_add(o.iterations);
    let start = Instant::now();
    let mut tally = Tally::default();
    let mut next = o.from;
    let limit = Duration::from_millis(o.time_limit_ms);
    let mut last_said = Instant::now();
    while next < end {
        let mut child = Command::new(&exe)
            .args(["--worker", "--seed", &o.seed.to_string()])
            .args(["--from", &next.to_string()])
            .args(["--iterations", &(end - next).to_string()])
            .args(["--mem-limit-mb", &o.mem_limit_mb.to_string()])
            .args(["--duration-s", &o.duration_s.to_string()])
            .args(["--particles", &o.particles.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("starting the worker: {e}"))?;
        let stdout = child.stdout.take().ok_or("no worker stdout")?;
        let (tx, rx) = mpsc::channel::<String>();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut started: Option<u64> = None;
        // The base log is simulated first: allow it a minute.
        let mut wait = Duration::from_secs(60);
        loop {
            match rx.recv_timeout(wait) {
                Ok(line) => {
                    let mut parts = line.splitn(4, ' ');
                    let (tag, idx) = (parts.next(), parts.next().and_then(|s| s.parse().ok()));
                    match (tag, idx) {
                        (Some("S"), Some(i)) => {
                            started = Some(i);
                            wait = limit;
                        }
                        (Some("E"), Some(i)) => {
                            let kind = parts.next().unwrap_or("?").to_string();
                            tally.add(&kind, parts.next().unwrap_or("").to_string());
                            started = None;
                            next = i + 1;
                        }
                        _ => {}
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    match started {
                        Some(i) => {
                            tally.add(
                                "hang",
                                format!("iteration {i}: over {} ms", o.time_limit_ms),
                            );
                            next = i + 1;
                        }
                        None => return Err("the worker did not start".into()),
                    }
                    break;
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    let status = child.wait().map_err(|e| e.to_string())?;
                    if let Some(i) = started {
                        tally.add("abort", format!("iteration {i}: worker died ({status})"));
                        next = i + 1;
                    } else if next < end {
                        return Err(format!("the worker stopped early ({status})"));
                    }
                    break;
                }
            }
            if last_said.elapsed() > Duration::from_secs(30) {
                last_said = Instant::now();
                write_report(o, &tally, start.elapsed().as_secs_f64(), true)?;
                eprintln!(
                    "fuzz_logs: {} / {} iterations, {:.0} /s; {:?}",
                    tally.done,
                    o.iterations,
                    tally.done as f64 / start.elapsed().as_secs_f64(),
                    tally.counts
                );
            }
        }
    }
    write_report(o, &tally, start.elapsed().as_secs_f64(), false)
}

/// Prints (when final) and writes the counts as JSON; `partial` while the
/// run goes on (written every 30 s, so a stopped run keeps its counts).
fn write_report(o: &Opts, tally: &Tally, wall: f64, partial: bool) -> Result<(), String> {
    let bad = ["panic", "hang", "abort", "nonfinite"];
    let json = serde_json::json!({
        "command": std::env::args().collect::<Vec<_>>().join(" "),
        "partial": partial,
        "iterations": tally.done,
        "seed": o.seed,
        "from": o.from,
        "log": format!("quick mission, case 1, first {} s", o.duration_s),
        "filters": FILTERS,
        "particles": o.particles,
        "time_limit_ms": o.time_limit_ms,
        "mem_limit_mb": o.mem_limit_mb,
        "counts": tally.counts,
        "bad": bad.iter().map(|k| tally.counts.get(*k).copied().unwrap_or(0)).sum::<u64>(),
        "examples": tally.examples,
        "wall_s": wall,
        "iterations_per_s": tally.done as f64 / wall,
    });
    let text = serde_json::to_string_pretty(&json).map_err(|e| e.to_string())?;
    if !partial {
        println!("{text}");
    }
    if let Some(p) = &o.out {
        if let Some(d) = p.parent() {
            std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
        }
        std::fs::write(p, text + "\n").map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}

fn main() {
    let res = parse_opts().and_then(|o| if o.worker { worker(&o) } else { parent(&o) });
    if let Err(e) = res {
        eprintln!("fuzz_logs: {e}");
        std::process::exit(2);
    }
}
