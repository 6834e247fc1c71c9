//! Regression tests of issue 15, item 3: the bootstrap filter with the
//! default roughening follows the track in case 2 (before: 4e4 m) and its
//! position cloud is no longer orders of magnitude narrower than its error;
//! the chapter's textbook bootstrap stays reproducible from
//! `configs/textbook_bootstrap.toml`.

mod particle_util;

use auvnav::filter::api::Filter;
use auvnav::filter::navigator::{Navigator, NavigatorConfig};
use auvnav::filter::particle::{build_particle_filter, ErrorSigmas, ParticleKind, ResamplePolicy};
use auvnav::filter::resampling::ResamplingScheme;
use auvnav::filter::FilterConfig;
use auvnav::log::MissionLog;
use particle_util::{init_from_truth, mission, samples};

/// Submerged position RMSE (m) and mean position NEES per degree of freedom
/// (the estimate's own 3 x 3 position covariance), at 1 Hz against truth.
fn submerged_scores(filter: Box<dyn Filter>, log: &MissionLog) -> (f64, f64) {
    let truth = log.truth.as_ref().expect("truth");
    let surface = log
        .meta
        .scenario
        .as_ref()
        .map_or(0.5, |s| s.surface_depth_m);
    let t0 = filter.time();
    let mut nav = Navigator::new(filter, NavigatorConfig::default()).expect("navigator");
    let samples = samples(log, t0);
    let (mut si, mut sum2, mut nees, mut n) = (0, 0.0, 0.0, 0usize);
    for (k, tr) in truth.iter().enumerate() {
        if k % 100 != 0 || tr.t <= t0 {
            continue;
        }
        while si < samples.len() && samples[si].t() <= tr.t {
            nav.push(samples[si]).expect("push");
            si += 1;
        }
        let e = nav.estimate();
        if tr.pos[2] <= surface || (e.t - tr.t).abs() > 1e-6 {
            continue;
        }
        let d = e.pos - nalgebra::Vector3::from(tr.pos);
        assert!(
            d.iter().all(|x| x.is_finite()),
            "non-finite estimate at t = {}",
            tr.t
        );
        sum2 += d.norm_squared();
        let ci = e
            .cov_pos
            .try_inverse()
            .expect("position covariance invertible");
        nees += d.dot(&(ci * d)) / 3.0;
        n += 1;
    }
    assert!(n > 100, "too few submerged instants: {n}");
    ((sum2 / n as f64).sqrt(), nees / n as f64)
}

fn bootstrap_scores(case: u32, n: usize, seed: u64) -> (f64, f64) {
    let log = mission(false, case);
    let fcfg = FilterConfig::default();
    let mut pcfg = fcfg.particle;
    pcfg.particles = n;
    let init = init_from_truth(&log, &fcfg);
    let f = build_particle_filter(
        ParticleKind::Bootstrap,
        &pcfg,
        &fcfg,
        &init,
        &log.meta,
        seed,
    )
    .expect("filter");
    submerged_scores(f, &log)
}

/// Case 2 (gyro bias 0.01 rad/s, accelerometer bias 0.01 m/s^2 the 10-state
/// model does not carry) on the quick mission at N = 200, two filter seeds:
/// the bootstrap filter's submerged RMSE (RMS over the seeds) stays within
/// 10x of its case-1 error (issue 15's acceptance; before the default
/// roughening it was 4e4 m against 2.6 m), and in both cases the mean
/// position NEES per dof stays below 1e5. That bound is a regression bound,
/// not a consistency claim: before, 1.9e7 per dof in case 1 and 1e18 in
/// case 2 (docs/results/quick-accuracy-vs-n, N = 300); now 5.7e3 and 1.0e4
/// (8 runs, N = 300); an ideal filter gives 1. The position cloud is still
/// too narrow (README, "Roughening by default").
#[test]
fn bootstrap_case2_follows_the_track() {
    let mut s = [[0.0f64; 2]; 2];
    for seed in [1, 2] {
        for (c, case) in [1u32, 2].into_iter().enumerate() {
            let (e, nees) = bootstrap_scores(case, 200, seed);
            println!(
                "bootstrap N=200 seed {seed} case {case}: {e:.3} m, position NEES/dof {nees:.1}"
            );
            s[c][0] += e * e / 2.0;
            s[c][1] += nees / 2.0;
        }
    }
    let (e1, e2) = (s[0][0].sqrt(), s[1][0].sqrt());
    assert!(e1 < 3.0, "case 1 submerged RMSE {e1} m");
    assert!(e2 < 10.0 * e1, "case 2 {e2} m against case 1 {e1} m");
    assert!(
        s[0][1] < 1e5 && s[1][1] < 1e5,
        "position NEES per dof {:?}",
        s
    );
}

/// `configs/textbook_bootstrap.toml` is the chapter's (71)-(72): multinomial
/// resampling after every update, no roughening, no floor; and run on the
/// first 20 s of the quick mission it resamples at every update.
#[test]
fn textbook_config_is_sir() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/textbook_bootstrap.toml");
    let fcfg = FilterConfig::from_file(&path).expect("the textbook config parses");
    let p = fcfg.particle;
    assert_eq!(p.resample, ResamplePolicy::Always);
    assert_eq!(p.resampling, ResamplingScheme::Multinomial);
    assert_eq!(p.roughening, ErrorSigmas::ZERO);
    assert_eq!(p.kernel_floor, ErrorSigmas::ZERO);
    let defaults = FilterConfig::default();
    assert_eq!(
        fcfg.process, defaults.process,
        "process noise stays the shared default"
    );
    let mut log = mission(false, 1);
    for v in [&mut log.imu] {
        if let Some(rows) = v.as_mut() {
            rows.retain(|r| r.t <= 20.0);
        }
    }
    let mut pcfg = p;
    pcfg.particles = 64;
    let init = init_from_truth(&log, &fcfg);
    let f = build_particle_filter(ParticleKind::Bootstrap, &pcfg, &fcfg, &init, &log.meta, 3)
        .expect("filter");
    let mut nav = Navigator::new(f, NavigatorConfig::default()).expect("navigator");
    for s in samples(&log, init.t) {
        if s.t() <= 20.0 {
            nav.push(s).expect("push");
        }
    }
    let st = nav.filter().particle_stats().expect("particle stats");
    assert!(st.updates > 100, "updates {}", st.updates);
    assert_eq!(st.resamples, st.updates, "SIR resamples after every update");
}

/// Submerged position RMSE and position NEES per dof of MAPR (`pcfg` with N
/// particles, filter seed `seed`) and of the EKF on the same case-1 log.
fn mapr_scores(log: &MissionLog, fcfg: &FilterConfig, n: usize, seed: u64) -> (f64, f64) {
    let mut pcfg = fcfg.particle;
    pcfg.particles = n;
    let init = init_from_truth(log, fcfg);
    let f = build_particle_filter(ParticleKind::Mapr, &pcfg, fcfg, &init, &log.meta, seed)
        .expect("filter");
    submerged_scores(f, log)
}

/// MAPR with the default roughening (issue 15, item 3 for MAPR), case 1 of
/// the quick mission, N = 500, filter seeds 1-3: the RMS over seeds of its
/// submerged position RMSE is within 2x the EKF's on the same log (SPEC's
/// target; before the fix 0.77 m against 0.16 m on 4 seeds at N = 1000,
/// docs/results/mapr-fix), and its mean position NEES per dof is below
/// 100 (before: 1.1e3 per dof; a regression bound, not a consistency
/// claim). Over 8 seeds the RMSE at N = 500 was X +- Y (one s.e.), so the
/// bound 2x the EKF sits Z standard errors of a 3-seed mean above it
/// (about 99% one-sided, normal approximation).
#[test]
fn mapr_within_twice_the_ekf_in_case1() {
    let log = mission(false, 1);
    let fcfg = FilterConfig::default();
    let init = init_from_truth(&log, &fcfg);
    let ekf = auvnav::filter::kalman::Ekf::new(&init, &log.meta, &fcfg).expect("ekf");
    let (e_ekf, nees_ekf) = submerged_scores(Box::new(ekf), &log);
    println!("ekf case 1: {e_ekf:.3} m, position NEES/dof {nees_ekf:.2}");
    let (mut s2, mut nees) = (0.0, 0.0);
    let seeds = [1u64, 2, 3];
    for seed in seeds {
        let (e, ne) = mapr_scores(&log, &fcfg, 500, seed);
        println!("mapr N=500 seed {seed} case 1: {e:.3} m, position NEES/dof {ne:.1}");
        s2 += e * e / seeds.len() as f64;
        nees += ne / seeds.len() as f64;
    }
    let e = s2.sqrt();
    assert!(e < 2.0 * e_ekf, "MAPR {e} m against the EKF's {e_ekf} m");
    assert!(nees < 100.0, "MAPR position NEES per dof {nees}");
}
