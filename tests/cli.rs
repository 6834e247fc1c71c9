//! The `auvnav` binary end to end on the quick scenario: simulate twice with
//! one seed gives byte-identical folders; run and score agree; bad input
//! gives an error naming what is wrong and a non-zero exit, never a panic.

use std::fs;
use std::path::Path;
use std::process::{Command, Output};

fn auvnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_auvnav"))
        .args(args)
        .output()
        .expect("auvnav runs")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn fails_with(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "expected failure");
    assert!(err.contains(needle), "stderr lacks `{needle}`: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
}

fn same_files(a: &Path, b: &Path) {
    let mut names: Vec<_> = fs::read_dir(a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert!(names.len() >= 8);
    for n in names {
        assert_eq!(
            fs::read(a.join(&n)).unwrap(),
            fs::read(b.join(&n)).unwrap(),
            "{n:?} differs"
        );
    }
}

#[test]
fn simulate_run_score() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for d in [&a, &b] {
        ok(&auvnav(&[
            "simulate",
            "--scenario",
            "quick",
            "--case",
            "2",
            "--seed",
            "9",
            "--quiet",
            "--out",
            d.to_str().unwrap(),
        ]));
    }
    same_files(&a, &b);
    let toml = fs::read_to_string(a.join("mission.toml")).unwrap();
    assert!(toml.contains("case = 2") && toml.contains("seed = 9"));
    let out = tmp.path().join("run");
    ok(&auvnav(&[
        "run",
        "--log",
        a.to_str().unwrap(),
        "--filter",
        "eskf",
        "--init",
        "truth",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]));
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "rmse_pos_m",
        "rmse_pos_submerged_m",
        "final_pos_err_m",
        "max_pos_err_m",
        "rmse_surge_mps",
        "cross_track_mean_m",
        "cross_track_max_m",
        "nees_mean",
        "reacquire_s",
        "rejected",
        "wall_s",
        "steps",
        "backend",
        "adapter",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks `{key}`");
    }
    let scored = auvnav(&[
        "score",
        "--log",
        a.to_str().unwrap(),
        "--estimate",
        out.join("estimate.csv").to_str().unwrap(),
    ]);
    ok(&scored);
    let s2: serde_json::Value = serde_json::from_slice(&scored.stdout).unwrap();
    for key in [
        "rmse_pos_m",
        "rmse_pos_submerged_m",
        "final_pos_err_m",
        "rmse_surge_mps",
        "cross_track_mean_m",
    ] {
        assert_eq!(summary[key], s2[key], "`{key}`: run and score disagree");
    }
}

#[test]
fn bad_input_is_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = out.to_str().unwrap();
    fails_with(
        &auvnav(&["simulate", "--scenario", "quick", "--case", "3", "--out", o]),
        "case",
    );
    let bad = tmp.path().join("bad.toml");
    fs::write(&bad, "seed = 1\n[[waypoint]]\nnorth = \"x\"\n").unwrap();
    fails_with(
        &auvnav(&["simulate", "--scenario", bad.to_str().unwrap(), "--out", o]),
        "bad.toml:3:",
    );
    fails_with(
        &auvnav(&["simulate", "--scenario", "/nonexistent/s.toml", "--out", o]),
        "/nonexistent/s.toml",
    );
    fails_with(
        &auvnav(&[
            "run",
            "--log",
            "/nonexistent/log",
            "--filter",
            "ekf",
            "--out",
            o,
        ]),
        "mission.toml",
    );
    ok(&auvnav(&[
        "simulate",
        "--scenario",
        "quick",
        "--quiet",
        "--out",
        o,
    ]));
    fails_with(
        &auvnav(&["run", "--log", o, "--filter", "kalman", "--out", o]),
        "expected one of",
    );
    fails_with(
        &auvnav(&[
            "run", "--log", o, "--filter", "ekf", "--init", "guess", "--out", o,
        ]),
        "sensors or truth",
    );
    // a corrupted IMU row names the file, line and column
    let imu = out.join("imu.csv");
    let text = fs::read_to_string(&imu).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut f: Vec<&str> = lines[5].split(',').collect();
    f[2] = "abc";
    lines[5] = f.join(",");
    fs::write(&imu, lines.join("\n") + "\n").unwrap();
    fails_with(
        &auvnav(&[
            "run",
            "--log",
            o,
            "--filter",
            "ekf",
            "--out",
            tmp.path().join("r").to_str().unwrap(),
        ]),
        "imu.csv:6:3",
    );
}

/// `--config` with a `[particle]` section drives the particle filter (its
/// `particles` is used when `--particles` is not given) and summary.json
/// carries the particle counters; a misspelt key names the file and line.
#[test]
fn particle_section_of_config_is_used() {
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("log");
    ok(&auvnav(&[
        "simulate",
        "--scenario",
        "quick",
        "--quiet",
        "--out",
        log.to_str().unwrap(),
    ]));
    let cfg = tmp.path().join("pf.toml");
    fs::write(
        &cfg,
        "[particle]\nparticles = 48\nresampling = \"stratified\"\n[particle.mapr]\nbeta = 0.2\n",
    )
    .unwrap();
    let out = tmp.path().join("run");
    ok(&auvnav(&[
        "run",
        "--log",
        log.to_str().unwrap(),
        "--filter",
        "mapr",
        "--init",
        "truth",
        "--backend",
        "cpu",
        "--config",
        cfg.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]));
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["particles"], 48, "{summary}");
    let counts = &summary["counts"];
    assert!(counts["pf_updates"].as_u64().unwrap() > 1000, "{counts}");
    assert!(counts["pf_replaced"].as_u64().unwrap() > 0, "{counts}");
    assert!(counts.get("pf_resamples").is_some(), "{counts}");
    let bad = tmp.path().join("bad.toml");
    fs::write(&bad, "[particle]\nparticles = 48\nmodell = \"bias16\"\n").unwrap();
    fails_with(
        &auvnav(&[
            "run",
            "--log",
            log.to_str().unwrap(),
            "--filter",
            "mapr",
            "--config",
            bad.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        "bad.toml:3:",
    );
}

/// `benches/device_check.sh` runs only on a machine with a GPU, so CI checks
/// it here: bash accepts its syntax, and every option it passes to an
/// `auvnav` subcommand is one that subcommand's `--help` lists (a renamed
/// flag would otherwise be found only on the device, in its few minutes).
#[test]
fn device_check_script_parses_and_uses_real_options() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/device_check.sh");
    let o = Command::new("bash")
        .arg("-n")
        .arg(&script)
        .output()
        .expect("bash runs");
    ok(&o);
    let text = fs::read_to_string(&script).unwrap();
    let mut checked = 0;
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        let Some(rest) = line.split("\"$bin\" ").nth(1) else {
            continue;
        };
        let sub = rest.split_whitespace().next().unwrap();
        // the command and its continuation lines
        let mut words: Vec<&str> = rest.split_whitespace().collect();
        let mut j = i;
        while lines[j].trim_end().ends_with('\\') {
            j += 1;
            words.extend(lines[j].split_whitespace());
        }
        let help = auvnav(&[sub, "--help"]);
        ok(&help);
        let help = String::from_utf8_lossy(&help.stdout).to_string();
        for w in words.iter().filter(|w| w.starts_with("--")) {
            assert!(
                help.contains(&format!("{w} ")) || help.contains(&format!("{w}\n")),
                "device_check.sh line {}: `auvnav {sub}` has no option {w}",
                i + 1
            );
            checked += 1;
        }
    }
    assert!(checked >= 15, "only {checked} options found in the script");
}
