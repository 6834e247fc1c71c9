//! The Monte Carlo study's files: one record per (case, filter, run), resume
//! computing only what is missing, shards, the spec bound to the folder, and
//! the statistics behind the tables (standard errors, the NEES interval).
//! Quick scenario, case 1, Kalman filters, a few runs: each test takes a
//! few seconds in release.

use std::path::Path;

use auvnav::study::aggregate::{mean_se, nees_interval, rms_se};
use auvnav::study::cli::{MontecarloArgs, ReportArgs};
use auvnav::study::montecarlo::{run_study, Shard, StudyOptions};
use auvnav::study::records::{load_records, read_json, CellKey, RunRecord};
use auvnav::study::run::InitMode;
use clap::Parser;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{ChiSquared, Distribution};

fn opts(dir: &Path, runs: u64, filters: &[&str]) -> StudyOptions {
    StudyOptions {
        scenario: "quick".into(),
        cases: vec![1],
        filters: filters.iter().map(|s| s.to_string()).collect(),
        runs,
        init: InitMode::Truth,
        out: dir.to_path_buf(),
        threads: Some(2),
        ..StudyOptions::default()
    }
}

fn run_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v = Vec::new();
    for case in std::fs::read_dir(dir.join("runs")).unwrap() {
        for cell in std::fs::read_dir(case.unwrap().path()).unwrap() {
            for f in std::fs::read_dir(cell.unwrap().path()).unwrap() {
                v.push(f.unwrap().path());
            }
        }
    }
    v.sort();
    v
}

/// A record with its wall time cleared: everything else is deterministic.
fn timeless(mut r: RunRecord) -> RunRecord {
    r.wall_s = 0.0;
    r
}

#[test]
fn three_runs_of_two_filters_write_six_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let out = run_study(&opts(&dir, 3, &["ekf", "eskf"])).unwrap();
    assert_eq!((out.computed, out.skipped, out.simulated), (6, 0, 3));
    let files = run_files(&dir);
    assert_eq!(files.len(), 6, "{files:?}");
    assert!(dir.join("study.json").is_file());
    assert!(dir.join("truth/case1.json").is_file());
    let recs = load_records(&dir).unwrap();
    assert_eq!(recs.len(), 6);
    for r in &recs {
        // noise seed = base seed (the quick scenario's, 7) + run index
        assert_eq!(r.noise_seed, 7 + r.run);
        assert!(r.run < 3);
        assert!(r.wall_s > 0.0 && r.steps > 30_000);
        assert_eq!(r.series.t.len(), r.series.pos_err.len());
        // 1 Hz series over a ~6 min mission
        assert!(
            (300..500).contains(&r.series.t.len()),
            "{}",
            r.series.t.len()
        );
        assert_eq!(r.track.is_some(), r.run == 0);
        let path = r.cell.run_path(&dir, r.run);
        assert_eq!(timeless(read_json(&path).unwrap()), timeless(r.clone()));
        let b = r.nees_blocks.expect("Kalman filters have a covariance");
        assert!(b.count > 3000 && b.vel > 0.0 && b.pos > 0.0 && b.att > 0.0);
    }
    // independent noise: the runs of one filter differ
    let ekf: Vec<_> = recs.iter().filter(|r| r.cell.filter == "ekf").collect();
    assert_eq!(ekf.len(), 3);
    assert_ne!(ekf[0].metrics.rmse_pos_m, ekf[1].metrics.rmse_pos_m);
    assert_ne!(ekf[1].metrics.rmse_pos_m, ekf[2].metrics.rmse_pos_m);
    // ... and run on the same trajectory: the series share their times
    assert_eq!(ekf[0].series.t, ekf[2].series.t);
    // no temporary file is left behind
    for f in files {
        assert!(!f.file_name().unwrap().to_string_lossy().starts_with('.'));
    }
}

#[test]
fn a_stopped_study_resumes_and_computes_only_what_is_missing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let first = run_study(&opts(&dir, 2, &["ekf", "eskf"])).unwrap();
    assert_eq!(first.computed, 4);
    let before: Vec<(std::path::PathBuf, String)> = run_files(&dir)
        .into_iter()
        .map(|p| (p.clone(), std::fs::read_to_string(&p).unwrap()))
        .collect();
    // "killed" after two runs: asking for three computes only run 2
    let second = run_study(&opts(&dir, 3, &["ekf", "eskf"])).unwrap();
    assert_eq!(
        (second.computed, second.skipped, second.simulated),
        (2, 4, 1)
    );
    for (p, text) in &before {
        assert_eq!(
            &std::fs::read_to_string(p).unwrap(),
            text,
            "{p:?} rewritten"
        );
    }
    // a lost record is recomputed, and comes out the same
    let cell = CellKey {
        case: 1,
        filter: "eskf".into(),
        particles: None,
    };
    let lost = cell.run_path(&dir, 1);
    let old: RunRecord = read_json(&lost).unwrap();
    std::fs::remove_file(&lost).unwrap();
    let third = run_study(&opts(&dir, 3, &["ekf", "eskf"])).unwrap();
    assert_eq!((third.computed, third.skipped), (1, 5));
    assert_eq!(timeless(read_json(&lost).unwrap()), timeless(old));
    // a complete study computes nothing
    let fourth = run_study(&opts(&dir, 3, &["ekf", "eskf"])).unwrap();
    assert_eq!(
        (fourth.computed, fourth.skipped, fourth.simulated),
        (0, 6, 0)
    );
    // four sessions recorded
    assert_eq!(std::fs::read_dir(dir.join("sessions")).unwrap().count(), 4);
}

#[test]
fn a_folder_refuses_another_spec_and_names_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    run_study(&opts(&dir, 1, &["ekf"])).unwrap();
    let n0 = run_files(&dir).len();
    let err = |o: StudyOptions| run_study(&o).unwrap_err().to_string();
    let mut o = opts(&dir, 1, &["ekf"]);
    o.init = InitMode::Sensors;
    let e = err(o);
    assert!(e.contains("init"), "{e}");
    let mut o = opts(&dir, 1, &["ekf"]);
    o.base_seed = Some(99);
    let e = err(o);
    assert!(e.contains("base_seed") && e.contains("99"), "{e}");
    let mut o = opts(&dir, 1, &["ekf"]);
    o.scenario = "seed".into();
    let e = err(o);
    assert!(e.contains("scenario"), "{e}");
    let mut o = opts(&dir, 1, &["ekf"]);
    o.config.gates.dvl += 1.0;
    let e = err(o);
    assert!(e.contains("config.gates.dvl"), "{e}");
    let mut o = opts(&dir, 1, &["ekf"]);
    o.series_rate_hz = 2.0;
    let e = err(o);
    assert!(e.contains("series_rate_hz"), "{e}");
    assert_eq!(run_files(&dir).len(), n0, "a refused call wrote records");
    // more filters, cases or runs with the same spec are accepted
    let more = run_study(&opts(&dir, 1, &["ekf", "eskf"])).unwrap();
    assert_eq!((more.computed, more.skipped), (1, 1));
}

#[test]
fn bad_options_are_errors_not_panics() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("study");
    let e = |o: StudyOptions| run_study(&o).unwrap_err().to_string();
    let mut o = opts(&dir, 0, &["ekf"]);
    assert!(e(o.clone()).contains("runs"));
    o.runs = 1;
    o.filters = vec!["kalman".into()];
    assert!(e(o.clone()).contains("kalman"));
    o.filters = vec!["ekf".into()];
    o.cases = vec![3];
    assert!(e(o.clone()).contains("case"));
    o.cases = vec![1];
    o.particles = vec![0];
    assert!(e(o.clone()).contains("particles"));
    o.particles = vec![100];
    o.series_rate_hz = 20.0;
    assert!(e(o.clone()).contains("series"));
    o.series_rate_hz = 1.0;
    o.scenario = tmp.path().join("missing.toml").display().to_string();
    assert!(e(o).contains("missing.toml"));
    assert!(!dir.join("runs").exists());
}

#[test]
fn shards_partition_the_run_indices() {
    for s in ["0/2", "3/2", "1/0", "1", "a/b", "-1/2", ""] {
        let err = s.parse::<Shard>().unwrap_err().to_string();
        assert!(err.contains("shard"), "{s}: {err}");
    }
    for n in 1..6u64 {
        let shards: Vec<Shard> = (1..=n)
            .map(|k| format!("{k}/{n}").parse().unwrap())
            .collect();
        for r in 0..40 {
            assert_eq!(shards.iter().filter(|s| s.takes(r)).count(), 1);
        }
    }
    let s: Shard = " 2 / 3 ".parse().unwrap();
    assert!(s.takes(1) && s.takes(4) && !s.takes(0) && !s.takes(2));
}

#[derive(Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Subcommand)]
#[allow(clippy::large_enum_variant)]
enum Cmd {
    Montecarlo(MontecarloArgs),
    Report(ReportArgs),
}

#[test]
fn the_cli_arguments_parse_into_options() {
    let cli = Cli::try_parse_from([
        "auvnav",
        "montecarlo",
        "--scenario",
        "quick",
        "--cases",
        "1,2",
        "--filters",
        "ekf,mapr",
        "--runs",
        "400",
        "--particles",
        "100,1000,10000",
        "--shard",
        "2/8",
        "--init",
        "truth",
        "--seed",
        "11",
        "--out",
        "d",
    ])
    .unwrap();
    let Cmd::Montecarlo(a) = cli.cmd else {
        panic!("not montecarlo")
    };
    let o = a.to_options().unwrap();
    assert_eq!(o.cases, vec![1, 2]);
    assert_eq!(o.filters, vec!["ekf", "mapr"]);
    assert_eq!(o.particles, vec![100, 1000, 10000]);
    assert_eq!(o.shard, Some(Shard { k: 2, n: 8 }));
    assert_eq!(
        (o.runs, o.base_seed, o.init),
        (400, Some(11), InitMode::Truth)
    );
    let mut bad = a.clone();
    bad.shard = Some("9/8".into());
    assert!(bad.to_options().unwrap_err().to_string().contains("shard"));
    bad.shard = None;
    bad.options.backend = "tpu".into();
    assert!(bad
        .to_options()
        .unwrap_err()
        .to_string()
        .contains("backend"));
    let cli = Cli::try_parse_from(["auvnav", "report", "--in", "a", "b"]).unwrap();
    let Cmd::Report(r) = cli.cmd else {
        panic!("not report")
    };
    assert_eq!(r.inputs.len(), 2);
    assert!(Cli::try_parse_from(["auvnav", "report"]).is_err());
}

#[test]
fn standard_errors_match_hand_computed_values() {
    let m = mean_se(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    // sd = sqrt(5/3), se = sd / 2
    assert_eq!(m.n, 4);
    assert!((m.mean - 2.5).abs() < 1e-15);
    assert!((m.se - (5.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-15);
    assert!(mean_se(&[]).is_none());
    assert!(mean_se(&[3.0]).unwrap().se.is_nan());
    // RMS over runs of [3, 4]: sqrt(12.5); squares 9, 16: se 3.5, delta method
    let r = rms_se(&[3.0, 4.0]).unwrap();
    assert!((r.mean - 12.5f64.sqrt()).abs() < 1e-14);
    assert!((r.se - 3.5 / (2.0 * 12.5f64.sqrt())).abs() < 1e-14);
}

#[test]
fn nees_interval_matches_tables_and_covers_95_percent() {
    // chi-square table: chi2_0.025(9) = 2.700, chi2_0.975(9) = 19.023
    let (lo, hi) = nees_interval(1, 9);
    assert!(
        (lo - 2.700).abs() < 1e-3 && (hi - 19.023).abs() < 1e-3,
        "{lo} {hi}"
    );
    // chi2_0.025(30) = 16.791, chi2_0.975(30) = 46.979 (R = 10, d = 3)
    let (lo, hi) = nees_interval(10, 3);
    assert!(
        (lo - 1.6791).abs() < 1e-4 && (hi - 4.6979).abs() < 1e-4,
        "{lo} {hi}"
    );
    // coverage: averages of R = 20 chi-square(3) draws fall inside 95% of the
    // time; 4000 trials, 4 binomial sigmas = 0.014
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let chi = ChiSquared::new(3.0).unwrap();
    let (lo, hi) = nees_interval(20, 3);
    let trials = 4000;
    let inside = (0..trials)
        .filter(|_| {
            let avg = (0..20).map(|_| chi.sample(&mut rng)).sum::<f64>() / 20.0;
            avg >= lo && avg <= hi
        })
        .count();
    let frac = inside as f64 / trials as f64;
    assert!((frac - 0.95).abs() < 0.014, "coverage {frac}");
}
