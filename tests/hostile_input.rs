//! Hostile input (issue 17, items 1-3 and 6): far-future times, an absurd
//! output rate, a finite but absurd value, missing streams, and the classes
//! the fuzz harness (`examples/fuzz_logs.rs`) found, on a two-second log of
//! a vehicle at rest whose every reading is known exactly.

use std::fs;
use std::path::Path;
use std::process::Command;

use auvnav::log::*;
use auvnav::study::cli::RunArgs;
use auvnav::study::run::{run_log, BackendChoice, InitMode, RunSpec};
use auvnav::Error;

/// Samples at `rate_hz` over `[0, 2]` s.
fn times(rate_hz: f64) -> Vec<f64> {
    let n = (2.0 * rate_hz) as usize;
    (0..=n).map(|k| k as f64 / rate_hz).collect()
}

/// A vehicle at rest at the origin, level, heading north: the IMU reads
/// (0, 0, -g), the compass the NED field itself, the DVL zero, the fixes
/// and depth zero.
fn rest_log() -> MissionLog {
    let meta = MissionMeta::default();
    let g = meta.gravity.g;
    let b = meta.field.b_ned;
    let mut log = MissionLog::new(meta);
    log.truth = Some(
        times(100.0)
            .into_iter()
            .map(|t| TruthRow {
                t,
                pos: [0.0; 3],
                q: [1.0, 0.0, 0.0, 0.0],
                vel: [0.0; 3],
                rate: [0.0; 3],
            })
            .collect(),
    );
    log.imu = Some(
        times(100.0)
            .into_iter()
            .map(|t| ImuRow {
                t,
                accel: [0.0, 0.0, -g],
                gyro: [0.0; 3],
            })
            .collect(),
    );
    log.compass = Some(
        times(20.0)
            .into_iter()
            .map(|t| CompassRow {
                t,
                roll: 0.0,
                pitch: 0.0,
                field: b,
            })
            .collect(),
    );
    log.dvl = Some(
        times(7.0)
            .into_iter()
            .map(|t| DvlRow { t, beams: [0.0; 4] })
            .collect(),
    );
    log.gps_fix = Some(
        times(10.0)
            .into_iter()
            .map(|t| GpsFixRow {
                t,
                pos: [0.0; 3],
                sigma_h: 2.5,
                sigma_v: 5.0,
            })
            .collect(),
    );
    log.depth = Some(
        times(1.0)
            .into_iter()
            .map(|t| DepthRow { t, z: 0.0 })
            .collect(),
    );
    log
}

fn write_rest_log() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    rest_log().write(dir.path()).unwrap();
    dir
}

/// Replaces field `col` (0-based) of line `line` (1-based) of `file`.
fn set_field(dir: &Path, file: &str, line: usize, col: usize, val: &str) {
    let p = dir.join(file);
    let text = fs::read_to_string(&p).unwrap();
    let mut ls: Vec<String> = text.lines().map(str::to_string).collect();
    let mut f: Vec<String> = ls[line - 1].split(',').map(str::to_string).collect();
    f[col] = val.to_string();
    ls[line - 1] = f.join(",");
    fs::write(&p, ls.join("\n") + "\n").unwrap();
}

fn n_lines(dir: &Path, file: &str) -> usize {
    fs::read_to_string(dir.join(file)).unwrap().lines().count()
}

fn parse_at(r: Result<(MissionLog, ReadReport), Error>) -> (String, u64, u64, String) {
    match r {
        Err(Error::Parse {
            path,
            line,
            column,
            message,
        }) => (
            path.file_name().unwrap().to_string_lossy().into_owned(),
            line,
            column,
            message,
        ),
        Err(e) => panic!("expected a parse error, got {e}"),
        Ok(_) => panic!("expected a parse error, the log was accepted"),
    }
}

fn spec(filter: &str) -> RunSpec {
    RunSpec {
        filter: filter.into(),
        particles: 32,
        backend: BackendChoice::Cpu,
        init: InitMode::Sensors,
        ..RunSpec::default()
    }
}

#[test]
fn the_rest_log_is_accepted_and_navigates_to_rest() {
    // The fixture itself passes every check, and the EKF stays at the origin.
    let dir = write_rest_log();
    let (log, rep) = MissionLog::read_checked(dir.path(), &ReadOptions::default()).unwrap();
    assert_eq!(rep.total_skipped(), 0);
    let r = run_log(&log, &spec("ekf"), |_, _| {}).unwrap();
    let last = r.estimates.last().unwrap();
    assert!(last.pos.norm() < 0.5 && last.vel.norm() < 0.05, "{last:?}");
}

#[test]
fn far_future_times_are_refused_with_line_and_column() {
    let dir = write_rest_log();
    let last = n_lines(dir.path(), "imu.csv");
    for (t, what) in [
        ("1e15", "30 days"),
        ("1e300", "30 days"),
        ("2592001", "30 days"),
    ] {
        set_field(dir.path(), "imu.csv", last, 0, t);
        let (file, line, col, msg) = parse_at(MissionLog::read_checked(
            dir.path(),
            &ReadOptions::default(),
        ));
        assert_eq!(
            (file.as_str(), line, col),
            ("imu.csv", last as u64, 1),
            "{msg}"
        );
        assert!(msg.contains(what) && msg.contains("[0, 2592000]"), "{msg}");
    }
    // Within the span but 1e6 s after the previous IMU sample: a gap.
    set_field(dir.path(), "imu.csv", last, 0, "1e6");
    let (_, line, col, msg) = parse_at(MissionLog::read_checked(
        dir.path(),
        &ReadOptions::default(),
    ));
    assert_eq!((line, col), (last as u64, 1));
    assert!(msg.contains("at most 60 s apart"), "{msg}");
    // Skipped on request: the rest of the stream is read, one row counted.
    let (log, rep) = MissionLog::read_checked(
        dir.path(),
        &ReadOptions {
            skip_bad_rows: true,
        },
    )
    .unwrap();
    assert_eq!(rep.skipped("imu.csv"), 1);
    assert_eq!(log.imu.as_ref().unwrap().len(), last - 2);
    // Another stream's time beyond the IMU's span (+60 s) is refused.
    let dir = write_rest_log();
    let dl = n_lines(dir.path(), "depth.csv");
    set_field(dir.path(), "depth.csv", dl, 0, "1e6");
    let (file, line, _, msg) = parse_at(MissionLog::read_checked(
        dir.path(),
        &ReadOptions::default(),
    ));
    assert_eq!((file.as_str(), line), ("depth.csv", dl as u64));
    assert!(
        msg.contains("IMU's time span") && msg.contains("[0, 62]"),
        "{msg}"
    );
    // The format-level reader still takes any finite time (round trips).
    assert!(MissionLog::read(dir.path()).is_ok());
}

#[test]
fn absurd_output_rates_are_refused_naming_rate() {
    for rate in [1e300, 1001.0, 0.0, -1.0, f64::NAN, f64::INFINITY] {
        let mut a = RunArgs::new("ekf");
        a.options.rate = rate;
        let e = a.to_spec().expect_err("refused").to_string();
        assert!(e.contains("`rate`") && e.contains("<= 1000 Hz"), "{e}");
    }
    // At the highest rate, no more estimates than IMU samples (201).
    let log = rest_log();
    let mut s = spec("ekf");
    s.output_rate_hz = 1000.0;
    let r = run_log(&log, &s, |_, _| {}).unwrap();
    assert!(r.estimates.len() <= 201, "{}", r.estimates.len());
    s.output_rate_hz = 1e300;
    let e = run_log(&log, &s, |_, _| {}).err().unwrap().to_string();
    assert!(e.contains("`rate`"), "{e}");
}

#[test]
fn an_absurd_imu_value_never_reaches_a_filter() {
    let dir = write_rest_log();
    set_field(dir.path(), "imu.csv", 52, 1, "1e300");
    let (file, line, col, msg) = parse_at(MissionLog::read_checked(
        dir.path(),
        &ReadOptions::default(),
    ));
    assert_eq!((file.as_str(), line, col), ("imu.csv", 52, 2));
    assert!(
        msg.contains("`ax` = 1e300") && msg.contains("16 g"),
        "{msg}"
    );
    // Skipped: the filters see only good rows and stay at rest.
    let (log, rep) = MissionLog::read_checked(
        dir.path(),
        &ReadOptions {
            skip_bad_rows: true,
        },
    )
    .unwrap();
    assert_eq!(rep.skipped("imu.csv"), 1);
    for f in ["ekf", "eskf", "bootstrap"] {
        let r = run_log(&log, &spec(f), |_, _| {}).unwrap();
        let e = r.estimates.last().unwrap();
        assert!(e.pos.norm() < 5.0, "{f}: {:?}", e.pos);
    }
    // Other instruments' ranges: a DVL beam, a depth, a field magnitude, a
    // negative fix sigma.
    for (file, col, val, name) in [
        ("dvl.csv", 2, "50", "`b2`"),
        ("depth.csv", 1, "20000", "`z`"),
        ("compass.csv", 3, "5", "field magnitude"),
        ("gps_fix.csv", 4, "-1", "`sigma_h`"),
    ] {
        let dir = write_rest_log();
        set_field(dir.path(), file, 2, col, val);
        let (f, line, c, msg) = parse_at(MissionLog::read_checked(
            dir.path(),
            &ReadOptions::default(),
        ));
        assert_eq!((f.as_str(), line, c), (file, 2, col as u64 + 1), "{msg}");
        assert!(msg.contains(name) && msg.contains("accepted"), "{msg}");
    }
}

#[test]
fn a_missing_or_empty_imu_is_an_error_naming_it() {
    let mut log = rest_log();
    log.imu = None;
    let e = run_log(&log, &spec("ekf"), |_, _| {})
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("imu.csv is missing"), "{e}");
    log.imu = Some(Vec::new());
    let e = run_log(&log, &spec("eskf"), |_, _| {})
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("imu.csv holds no rows"), "{e}");
}

#[test]
fn a_failed_estimate_write_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("estimate.csv");
    let mut rows = vec![
        EstimateRow {
            t: 0.0,
            pos: [0.0; 3],
            q: [1.0, 0.0, 0.0, 0.0],
            vel: [0.0; 3],
            sigma_pos: [1.0; 3],
            sigma_vel: [0.1; 3],
            ess: None,
        };
        600
    ];
    rows[500].pos[0] = f64::NAN;
    assert!(write_estimates(&p, &rows).is_err());
    assert_eq!(
        fs::read_dir(dir.path()).unwrap().count(),
        0,
        "a file was left"
    );
    rows[500].pos[0] = 0.0;
    write_estimates(&p, &rows).unwrap();
    assert_eq!(read_estimates(&p).unwrap().len(), 600);
}

fn auvnav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_auvnav"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cli_warns_of_missing_streams_and_counts_skipped_rows() {
    let dir = write_rest_log();
    fs::remove_file(dir.path().join("dvl.csv")).unwrap();
    set_field(dir.path(), "imu.csv", 52, 1, "1e300");
    let out = tempfile::tempdir().unwrap();
    let (log, o) = (dir.path().to_str().unwrap(), out.path().to_str().unwrap());
    let base = [
        "run", "--log", log, "--filter", "ekf", "--out", o, "--quiet",
    ];
    // Strict: refused at the reader, naming the row and column.
    let r = auvnav(&base);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success());
    assert!(
        err.contains("imu.csv:52:2") && err.contains("--skip-bad-rows"),
        "{err}"
    );
    assert!(!out.path().join("estimate.csv").exists());
    // Skipping: one line each about the skipped row and the missing DVL.
    let r = auvnav(&[&base[..], &["--skip-bad-rows"]].concat());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert_eq!(err.matches("dvl.csv").count(), 1, "{err}");
    assert_eq!(err.matches("skipped 1 bad row").count(), 1, "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.path().join("summary.json")).unwrap())
            .unwrap();
    // The fixture has no pseudo-ranges either.
    assert_eq!(
        s["missing_streams"],
        serde_json::json!(["dvl.csv", "gps.csv"])
    );
    assert_eq!(s["counts"]["skipped_rows"], 1);
    assert_eq!(s["counts"]["skipped_rows_imu"], 1);
    // A missing imu.csv is named.
    fs::remove_file(dir.path().join("imu.csv")).unwrap();
    let r = auvnav(&base);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("imu.csv is missing"),
        "{err}"
    );
    // So is --rate out of range.
    let r = auvnav(&[&base[..], &["--rate", "1e300"]].concat());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("`rate`"), "{err}");
}

#[test]
fn a_non_finite_estimate_names_the_input_time_not_the_output() {
    // Read with the format-level reader only (as a tool might), ax = 1e300
    // reaches the particle filter: its estimate turns non-finite, and the
    // run stops naming the IMU sample, before any estimate.csv is written.
    let dir = write_rest_log();
    set_field(dir.path(), "imu.csv", 52, 1, "1e300");
    let log = MissionLog::read(dir.path()).unwrap();
    let e = run_log(&log, &spec("bootstrap"), |_, _| {})
        .err()
        .expect("a non-finite estimate stops the run")
        .to_string();
    assert!(
        e.contains("non-finite") && e.contains("imu.csv") && !e.contains("estimate.csv:"),
        "{e}"
    );
}

#[test]
fn a_scenario_longer_than_the_mission_span_is_refused() {
    let mut sc = auvnav::sim::Scenario::quick();
    sc.t_max = 1e15;
    let e = sc.validate().expect_err("refused").to_string();
    assert!(e.contains("`t_max`") && e.contains("30 days"), "{e}");
    sc.t_max = MAX_MISSION_SPAN_S;
    assert!(sc.validate().is_ok());
}

#[test]
fn truth_that_misses_the_estimates_is_named() {
    // Found by fuzz_logs: a truncated truth.csv that ends before the first
    // estimate. The error names truth.csv and both spans.
    let mut log = rest_log();
    log.truth.as_mut().unwrap().retain(|r| r.t <= 0.0);
    let mut s = spec("ekf");
    s.init = InitMode::Sensors;
    log.gps_fix.as_mut().unwrap().retain(|r| r.t >= 0.5);
    let e = run_log(&log, &s, |_, _| {}).err().unwrap().to_string();
    assert!(
        e.contains("truth.csv covers t = 0 to 0 s") && e.contains("imu.csv"),
        "{e}"
    );
}
