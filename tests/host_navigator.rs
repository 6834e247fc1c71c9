//! The host navigator the bindings hand out (`study::host`): samples from a
//! CSV row's values, what a push did with a sample, the mission.toml
//! constructor against the log one, and snapshot/restore from text alone.

use auvnav::filter::SensorSample;
use auvnav::log::{MissionLog, Record};
use auvnav::sim::{simulate, Case, Scenario, SimOptions};
use auvnav::study::cli::RunArgs;
use auvnav::study::host::{
    sample_from_values, stream_columns, HostInitial, HostNavigator, PushOutcome, STREAMS,
};
use auvnav::study::merged_samples;

fn quick(dir: &std::path::Path) -> MissionLog {
    let log = simulate(
        &Scenario::quick(),
        &SimOptions {
            case: Case::Ideal,
            seed: 3,
            noise: true,
            progress: false,
        },
    )
    .expect("simulate quick");
    log.write(dir).expect("write log");
    log
}

#[test]
fn samples_from_values_are_the_csv_rows() {
    let dir = tempfile::tempdir().unwrap();
    let log = quick(dir.path());
    let mut buf = [0.0; 18];
    let mut first = |s: &str| -> Vec<f64> {
        let n = match s {
            "imu" => log.imu.as_ref().unwrap()[5].to_values(&mut buf),
            "compass" => log.compass.as_ref().unwrap()[5].to_values(&mut buf),
            "dvl" => log.dvl.as_ref().unwrap()[5].to_values(&mut buf),
            "gps" => log.gps.as_ref().unwrap()[5].to_values(&mut buf),
            "gps_fix" => log.gps_fix.as_ref().unwrap()[5].to_values(&mut buf),
            _ => log.depth.as_ref().unwrap()[5].to_values(&mut buf),
        };
        assert_eq!(n, 0);
        buf[..stream_columns(s).unwrap().len()].to_vec()
    };
    for s in STREAMS {
        let v = first(s);
        let sample = sample_from_values(s, &v).expect(s);
        assert_eq!(sample.values(), v, "{s}");
    }
    assert!(matches!(
        sample_from_values("gps", &first("gps")),
        Ok(SensorSample::Gps(r)) if r.sat == log.gps.as_ref().unwrap()[5].sat
    ));
    let e = sample_from_values("dvl", &[1.0, 2.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("expected 5 in the order t,b1,b2,b3,b4"), "{e}");
    let e = sample_from_values("gps", &[0.0, 1.5, 0.0, 0.0, 0.0, 1.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("gps.sat"), "{e}");
    assert!(sample_from_values("gps", &[0.0, -1.0, 0.0, 0.0, 0.0, 1.0]).is_err());
    assert!(sample_from_values("sonar", &[0.0]).is_err());
    // Non-finite values pass here; the navigator counts and skips them.
    assert!(sample_from_values("depth", &[1.0, f64::NAN]).is_ok());
}

#[test]
fn push_says_what_became_of_a_sample() {
    let dir = tempfile::tempdir().unwrap();
    quick(dir.path());
    let mut h = HostNavigator::from_log(dir.path(), &RunArgs::new("ekf")).unwrap();
    let t0 = h.navigator().time();
    let imu = |t: f64, ax: f64| sample_from_values("imu", &[t, ax, 0.0, -9.81, 0.0, 0.0, 0.0]);
    assert_eq!(
        h.push(imu(t0 + 0.01, 0.0).unwrap()).unwrap(),
        PushOutcome::Accepted
    );
    assert_eq!(
        h.push(imu(t0 + 0.02, f64::NAN).unwrap()).unwrap(),
        PushOutcome::NonFinite
    );
    assert_eq!(
        h.push(imu(t0 + 0.005, 0.0).unwrap()).unwrap(),
        PushOutcome::LateDropped
    );
    let depth = |t: f64| sample_from_values("depth", &[t, 0.3]).unwrap();
    assert_eq!(h.push(depth(t0 + 0.001)).unwrap(), PushOutcome::LateApplied);
    assert_eq!(h.push(depth(t0 - 1.0)).unwrap(), PushOutcome::LateDropped);
    let s = h.navigator().stats();
    assert_eq!(
        (s.pushed, s.nonfinite, s.late_dropped, s.late_applied),
        (5, 1, 2, 1)
    );
    // a far-future timestamp is an error naming the stream, counted, unused
    let e = h.push(imu(1e15, 0.0).unwrap()).unwrap_err().to_string();
    assert!(e.contains("imu.t") && e.contains("max_ahead_s"), "{e}");
    let s = h.navigator().stats();
    assert_eq!((s.pushed, s.too_far_ahead, s.imu_samples), (6, 1, 1));
}

#[test]
fn mission_toml_start_equals_the_log_start_and_snapshots_restore_from_text() {
    let dir = tempfile::tempdir().unwrap();
    let log = quick(dir.path());
    let mut truth_args = RunArgs::new("ukf");
    truth_args.options.init = "truth".into();
    let mut by_log = HostNavigator::from_log(dir.path(), &truth_args).unwrap();
    let tr = log.truth.as_ref().unwrap()[0];
    let init = HostInitial {
        t: tr.t,
        pos: tr.pos,
        q: tr.q,
        vel: tr.vel,
        cov: None,
    };
    let toml = std::fs::read_to_string(dir.path().join("mission.toml")).unwrap();
    let mut by_toml = HostNavigator::from_mission(&toml, &init, &RunArgs::new("ukf")).unwrap();
    let samples = merged_samples(&log, by_log.navigator().time());
    let half = samples.len() / 2;
    for s in &samples[..half] {
        by_log.push(*s).unwrap();
        by_toml.push(*s).unwrap();
    }
    assert_eq!(
        by_log.navigator().estimate(),
        by_toml.navigator().estimate()
    );
    let text = by_log.snapshot().unwrap();
    let mut restored = HostNavigator::restore(&text).unwrap();
    assert_eq!(restored.filter_name(), "ukf");
    for s in &samples[half..] {
        by_log.push(*s).unwrap();
        restored.push(*s).unwrap();
    }
    by_log.navigator_mut().flush().unwrap();
    restored.navigator_mut().flush().unwrap();
    assert_eq!(
        by_log.navigator().estimate(),
        restored.navigator().estimate()
    );
    assert_eq!(by_log.navigator().stats(), restored.navigator().stats());
    // Malformed input is an error naming what is wrong.
    let e = HostNavigator::restore(&text.replace("\"host\"", "\"ekf\""))
        .err()
        .expect("a snapshot of another kind is refused")
        .to_string();
    assert!(e.contains("expected `host`"), "{e}");
    let zero = HostInitial {
        q: [0.0; 4],
        ..init
    };
    let e = HostNavigator::from_mission(&toml, &zero, &RunArgs::new("ukf"))
        .err()
        .expect("a zero quaternion is refused")
        .to_string();
    assert!(e.contains("initial_state.q"), "{e}");
    assert!(
        HostNavigator::from_mission("[imu]\nrate_hz = 'x'\n", &init, &RunArgs::new("ukf")).is_err()
    );
}
