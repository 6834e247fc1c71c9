//! Shared helpers of the particle-filter tests: simulate a mission in
//! memory, replay it through a filter with the Navigator, score it against
//! truth.

#![allow(dead_code)]

use auvnav::filter::api::{Filter, SensorSample};
use auvnav::filter::navigator::{Navigator, NavigatorConfig};
use auvnav::filter::{FilterConfig, InitialState};
use auvnav::log::MissionLog;
use auvnav::sim::{simulate, Case, Scenario, SimOptions};

/// The quick (or seed) mission, case `case`, in memory.
pub fn mission(seed_scenario: bool, case: u32) -> MissionLog {
    let sc = if seed_scenario {
        Scenario::seed()
    } else {
        Scenario::quick()
    };
    let opts = SimOptions {
        case: Case::from_number(case).expect("case 1 or 2"),
        seed: sc.seed,
        noise: true,
        progress: false,
    };
    simulate(&sc, &opts).expect("the scenario simulates")
}

/// The initial state from the first truth row and the config's sigmas.
pub fn init_from_truth(log: &MissionLog, cfg: &FilterConfig) -> InitialState {
    let truth = log.truth.as_ref().expect("truth");
    InitialState::from_truth(&truth[0], &cfg.initial)
}

/// Every sensor row of the log as samples, in time order (IMU first among
/// equal times), starting after `t0`; GPS as fixes (`gps_fix.csv`).
pub fn samples(log: &MissionLog, t0: f64) -> Vec<SensorSample> {
    sensor_samples(log, t0, false)
}

/// [`samples`] with the GPS as pseudo-ranges (`gps.csv`, one sample per
/// satellite, an epoch's rows at equal times) instead of fixes, for a
/// filter configured with `gps_mode = pseudorange`.
pub fn samples_with_pseudoranges(log: &MissionLog, t0: f64) -> Vec<SensorSample> {
    sensor_samples(log, t0, true)
}

fn sensor_samples(log: &MissionLog, t0: f64, pseudoranges: bool) -> Vec<SensorSample> {
    let mut v: Vec<SensorSample> = Vec::new();
    for r in log.imu.iter().flatten() {
        v.push(SensorSample::Imu(*r));
    }
    for r in log.compass.iter().flatten() {
        v.push(SensorSample::Compass(*r));
    }
    for r in log.dvl.iter().flatten() {
        v.push(SensorSample::Dvl(*r));
    }
    if pseudoranges {
        let rows = log.gps.as_ref().expect("the simulated log has gps.csv");
        assert!(!rows.is_empty(), "no pseudo-ranges in the log");
        for r in rows {
            v.push(SensorSample::Gps(*r));
        }
    } else {
        for r in log.gps_fix.iter().flatten() {
            v.push(SensorSample::GpsFix(*r));
        }
    }
    for r in log.depth.iter().flatten() {
        v.push(SensorSample::Depth(*r));
    }
    v.retain(|s| s.t() > t0);
    v.sort_by(|a, b| a.t().total_cmp(&b.t()).then(a.kind().cmp(&b.kind())));
    v
}

/// Scores of one run.
#[derive(Debug, Clone, Default)]
pub struct Score {
    /// Position RMSE over all scored times (m).
    pub rmse_pos: f64,
    /// Position RMSE while submerged (m).
    pub rmse_pos_submerged: f64,
    /// Position error at resurfacing (m).
    pub final_err: f64,
    /// Largest position error (m).
    pub max_err: f64,
    /// Surge (body x velocity) RMSE (m/s).
    pub rmse_surge: f64,
    /// Position error at the end of the log (m).
    pub end_err: f64,
    /// Any non-finite estimate seen.
    pub nonfinite: bool,
    /// Scored times.
    pub n: usize,
}

/// Replay `log` through `filter` and score the estimate at every truth row
/// (10 Hz subsampled) against truth.
pub fn run_and_score(filter: Box<dyn Filter>, log: &MissionLog) -> (Score, Box<Navigator>) {
    let truth = log.truth.as_ref().expect("truth");
    let surface = log
        .meta
        .scenario
        .as_ref()
        .map_or(0.5, |s| s.surface_depth_m);
    let t0 = filter.time();
    let mut nav = Box::new(Navigator::new(filter, NavigatorConfig::default()).expect("navigator"));
    let samples = samples(log, t0);
    let mut si = 0;
    let mut sum2 = 0.0;
    let mut sum2_sub = 0.0;
    let mut n_sub = 0usize;
    let mut surge2 = 0.0;
    let mut sc = Score::default();
    let mut was_submerged = false;
    let mut resurfaced = false;
    for (k, tr) in truth.iter().enumerate() {
        if k % 10 != 0 || tr.t <= t0 {
            continue;
        }
        while si < samples.len() && samples[si].t() <= tr.t {
            nav.push(samples[si]).expect("push");
            si += 1;
        }
        let e = nav.estimate();
        if (e.t - tr.t).abs() > 1e-6 {
            continue;
        }
        let finite = e.pos.iter().chain(e.vel.iter()).all(|x| x.is_finite());
        if !finite {
            sc.nonfinite = true;
            continue;
        }
        let err = (e.pos - nalgebra::Vector3::from(tr.pos)).norm();
        let du = e.vel[0] - tr.vel[0];
        sum2 += err * err;
        surge2 += du * du;
        sc.n += 1;
        sc.max_err = sc.max_err.max(err);
        let submerged = tr.pos[2] > surface;
        if submerged {
            sum2_sub += err * err;
            n_sub += 1;
            was_submerged = true;
        } else if was_submerged && !resurfaced {
            resurfaced = true;
            sc.final_err = err;
        }
        sc.end_err = err;
    }
    while si < samples.len() {
        nav.push(samples[si]).expect("push");
        si += 1;
    }
    sc.rmse_pos = (sum2 / sc.n.max(1) as f64).sqrt();
    sc.rmse_pos_submerged = (sum2_sub / n_sub.max(1) as f64).sqrt();
    sc.rmse_surge = (surge2 / sc.n.max(1) as f64).sqrt();
    (sc, nav)
}
