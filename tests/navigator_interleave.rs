//! The navigator (host API): order independence within the fusion horizon,
//! late samples, prediction ahead, snapshot and restore with a non-empty
//! buffer.

#[path = "kalman_support/mod.rs"]
mod kalman_support;

use auvnav::filter::api::{Filter, SensorKind, SensorSample, Snapshot};
use auvnav::filter::config::FilterConfig;
use auvnav::filter::init::InitialState;
use auvnav::filter::kalman;
use auvnav::filter::navigator::{Navigator, NavigatorConfig};
use auvnav::filter::GpsMode;
use auvnav::log::DvlRow;
use kalman_support::{circle, truth_at, Opts};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn filter(name: &str, cfg: &FilterConfig) -> Box<dyn Filter> {
    let init = InitialState::from_truth(&truth_at(0.0), &cfg.initial);
    kalman::build(name, &init, &auvnav::log::MissionMeta::default(), cfg).unwrap()
}

/// Reorder samples within consecutive windows of `w` seconds: each window's
/// samples shuffled (GPS rows of one epoch end up apart and reversed too).
fn shuffled(samples: &[SensorSample], w: f64, seed: u64) -> Vec<SensorSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(samples.len());
    let mut i = 0;
    while i < samples.len() {
        let t0 = samples[i].t();
        let j = samples[i..]
            .iter()
            .position(|s| s.t() >= t0 + w)
            .map_or(samples.len(), |k| i + k);
        let mut chunk = samples[i..j].to_vec();
        chunk.shuffle(&mut rng);
        out.extend(chunk);
        i = j;
    }
    out
}

/// The same samples pushed time-sorted and shuffled within 0.2 s windows
/// (every sample arriving within the 0.5 s horizon of the newest) give
/// bit-identical estimates and counts, for fixes and for pseudo-range epochs.
#[test]
fn interleavings_give_identical_estimates() {
    let syn = circle(Opts {
        duration: 20.0,
        pseudoranges: true,
        ..Opts::default()
    });
    let ncfg = NavigatorConfig {
        horizon_s: 0.5,
        ..NavigatorConfig::default()
    };
    let other = shuffled(&syn.samples, 0.2, 4);
    assert_ne!(other, syn.samples);
    for mode in [GpsMode::Fix, GpsMode::Pseudorange] {
        let mut cfg = FilterConfig::default();
        cfg.sensors.gps_mode = mode;
        for name in ["ekf", "eskf"] {
            let mut a = Navigator::new(filter(name, &cfg), ncfg).unwrap();
            let mut b = Navigator::new(filter(name, &cfg), ncfg).unwrap();
            for (sa, sb) in syn.samples.iter().zip(&other) {
                a.push(*sa).unwrap();
                b.push(*sb).unwrap();
            }
            a.flush().unwrap();
            b.flush().unwrap();
            assert_eq!(a.estimate(), b.estimate(), "{name} {mode}");
            assert_eq!(a.filter_stats(), b.filter_stats());
            assert_eq!(a.stats().late_applied + a.stats().late_dropped, 0);
            let used = match mode {
                GpsMode::Fix => SensorKind::GpsFix,
                GpsMode::Pseudorange => SensorKind::Pseudorange,
            };
            assert_eq!(a.filter_stats().counts(used).accepted, 201, "{name} {mode}");
        }
    }
}

/// With no horizon a measurement is applied when the IMU sample after it
/// arrives: the filter time follows the IMU, and a DVL row 0.2 s late is
/// applied at the current time, one 2 s late and a late IMU sample are
/// dropped, all counted.
#[test]
fn late_samples_applied_or_dropped() {
    let syn = circle(Opts {
        duration: 10.0,
        ..Opts::default()
    });
    let cfg = FilterConfig::default();
    let mut nav = Navigator::new(filter("ekf", &cfg), NavigatorConfig::default()).unwrap();
    for s in syn.until(5.0) {
        nav.push(s).unwrap();
    }
    assert!((nav.time() - 5.0).abs() < 1e-12, "time {}", nav.time());
    let beams = match syn
        .samples
        .iter()
        .find(|s| matches!(s, SensorSample::Dvl(_)))
    {
        Some(SensorSample::Dvl(r)) => r.beams,
        _ => unreachable!(),
    };
    let dvl0 = nav.filter_stats().counts(SensorKind::Dvl).accepted;
    nav.push(SensorSample::Dvl(DvlRow { t: 4.8, beams }))
        .unwrap();
    assert_eq!(nav.stats().late_applied, 1);
    assert_eq!(
        nav.filter_stats().counts(SensorKind::Dvl).accepted,
        dvl0 + 1
    );
    nav.push(SensorSample::Dvl(DvlRow { t: 3.0, beams }))
        .unwrap();
    let imu = syn
        .samples
        .iter()
        .find(|s| matches!(s, SensorSample::Imu(_)))
        .copied()
        .unwrap();
    nav.push(imu).unwrap();
    assert_eq!(nav.stats().late_dropped, 2);
    assert_eq!(
        nav.filter_stats().counts(SensorKind::Dvl).accepted,
        dvl0 + 1
    );
}

/// `estimate_at` predicts a copy: at the filter time it is the estimate, a
/// second ahead it has moved by about the speed and grown its covariance,
/// the filter itself is untouched, and the past is refused.
#[test]
fn estimate_at_predicts_a_copy() {
    let syn = circle(Opts {
        duration: 5.0,
        ..Opts::default()
    });
    let cfg = FilterConfig::default();
    let mut nav = Navigator::new(filter("ukf", &cfg), NavigatorConfig::default()).unwrap();
    for s in syn.until(3.0) {
        nav.push(s).unwrap();
    }
    let now = nav.estimate();
    assert_eq!(nav.estimate_at(nav.time()).unwrap(), now);
    let ahead = nav.estimate_at(nav.time() + 1.0).unwrap();
    let moved = (ahead.pos - now.pos).norm();
    assert!((moved - kalman_support::U).abs() < 0.01, "moved {moved}");
    assert!(ahead.cov_pos.trace() > now.cov_pos.trace());
    assert_eq!(nav.estimate(), now);
    assert!(nav.estimate_at(nav.time() - 0.1).is_err());
}

/// A navigator snapshot taken with samples still buffered (0.3 s horizon),
/// through JSON, restored into a fresh navigator: pushing the rest gives
/// bit-identical estimates.
#[test]
fn navigator_snapshot_restores_buffer_and_filter() {
    let syn = circle(Opts {
        duration: 12.0,
        ..Opts::default()
    });
    let cfg = FilterConfig::default();
    let ncfg = NavigatorConfig {
        horizon_s: 0.3,
        ..NavigatorConfig::default()
    };
    for name in kalman::NAMES {
        let mut a = Navigator::new(filter(name, &cfg), ncfg).unwrap();
        let (first, rest): (Vec<_>, Vec<_>) = syn.samples.iter().partition(|s| s.t() <= 6.0);
        for s in &first {
            a.push(*s).unwrap();
        }
        assert!(
            a.buffered() > 10,
            "buffer should hold the horizon's samples"
        );
        let text = a.snapshot().unwrap().to_json().unwrap();
        let mut b = Navigator::new(filter(name, &cfg), NavigatorConfig::default()).unwrap();
        b.restore(&Snapshot::from_json(&text).unwrap()).unwrap();
        assert_eq!(b.buffered(), a.buffered());
        for s in &rest {
            a.push(*s).unwrap();
            b.push(*s).unwrap();
            assert_eq!(a.estimate(), b.estimate(), "{name} at t = {}", s.t());
        }
        a.flush().unwrap();
        b.flush().unwrap();
        assert_eq!(a.estimate(), b.estimate());
        assert_eq!(a.stats(), b.stats());
    }
}

/// Far-future timestamps (an IMU sample at 1e15 s, a DVL sample 1e9 s
/// ahead, a fix at 61 s past the filter's time) are refused with an error
/// naming the stream's `t` and counted; nothing is allocated from them
/// (1e15 s at 0.02 s steps would be 5e16 steps), and the navigator goes on
/// to the same estimate, bit for bit, as one that never saw them.
#[test]
fn far_future_samples_are_refused_and_change_nothing() {
    let syn = circle(Opts {
        duration: 10.0,
        ..Opts::default()
    });
    let cfg = FilterConfig::default();
    let ncfg = NavigatorConfig::default();
    let mut clean = Navigator::new(filter("ekf", &cfg), ncfg).unwrap();
    let mut hit = Navigator::new(filter("ekf", &cfg), ncfg).unwrap();
    let mut refused = 0;
    for (i, s) in syn.samples.iter().enumerate() {
        clean.push(*s).unwrap();
        hit.push(*s).unwrap();
        if i % 97 == 13 {
            let now = hit.time();
            let far = [
                SensorSample::Imu(auvnav::log::ImuRow {
                    t: 1e15,
                    accel: [0.0, 0.0, -9.81],
                    gyro: [0.0; 3],
                }),
                SensorSample::Dvl(DvlRow {
                    t: now + 1e9,
                    beams: [0.5; 4],
                }),
                SensorSample::Dvl(DvlRow {
                    t: now + ncfg.max_ahead_s + 1.0,
                    beams: [0.5; 4],
                }),
            ];
            for f in far {
                let err = hit.push(f).expect_err("a far-future sample is refused");
                let text = err.to_string();
                let field = format!("{}.t", f.kind().name());
                assert!(text.contains(&field), "error names {field}: {text}");
                assert!(text.contains("max_ahead_s"), "{text}");
                refused += 1;
            }
        }
    }
    clean.flush().unwrap();
    hit.flush().unwrap();
    assert!(refused >= 9);
    assert_eq!(hit.stats().too_far_ahead, refused);
    assert_eq!(clean.estimate(), hit.estimate());
    assert_eq!(clean.filter_stats(), hit.filter_stats());
    // the bound itself is checked
    for bad in [0.0, -1.0, f64::NAN, 1e6] {
        let c = NavigatorConfig {
            max_ahead_s: bad,
            ..NavigatorConfig::default()
        };
        let e = Navigator::new(filter("ekf", &cfg), c)
            .err()
            .expect("refused");
        assert!(e.to_string().contains("max_ahead_s"), "{e}");
    }
}
