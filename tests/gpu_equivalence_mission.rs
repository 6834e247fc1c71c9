//! The GPU bootstrap and MAPR filters against the CPU ones over the whole
//! quick mission (single filters) and its first [`T_END`] s (batches) (case 1, N = 512, `--init truth`), driven by the
//! same Navigator with the estimates read at 10 Hz: every estimate within
//! 1e-3 m of the CPU's (SPEC), for one filter and for both members of a
//! batch of two; the submissions and round trips of the replay (no round
//! trip per IMU step). One driver, run per backend through
//! `Box<dyn Filter>`.
#![cfg(feature = "gpu")]

mod particle_util;

use std::sync::{Arc, Mutex};

use auvnav::backend::gpu::gpu_or_skip;
use auvnav::filter::api::{
    Estimate, Filter, FilterStats, Measurement, SensorSample, Snapshot, UpdateOutcome,
};
use auvnav::filter::navigator::{Navigator, NavigatorConfig};
use auvnav::filter::particle::{
    GpuParticleBatch, GpuParticleFilter, ParticleConfig, ParticleFilter, ParticleKind,
};
use auvnav::filter::FilterConfig;
use auvnav::log::{ImuRow, MissionLog};
use particle_util::{init_from_truth, mission, samples};

const N: usize = 512;

/// The tests share the process's GPU context and its counters: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
/// Mission time replayed by the batch tests (s): the first 60 s of the
/// quick mission, the surface start with GPS and the dive (the whole
/// mission takes minutes on a software adapter, and the single-filter
/// tests replay it whole).
const T_END: f64 = 60.0;
/// The whole quick mission (s; it ends at about 378 s).
const WHOLE: f64 = 1.0e9;

fn pcfg(filter_index: u32) -> ParticleConfig {
    ParticleConfig {
        particles: N,
        filter_index,
        ..ParticleConfig::default()
    }
}

/// The same body for every backend: push the log, read the estimate after
/// every 10th IMU sample (10 Hz).
fn run(f: Box<dyn Filter>, log: &MissionLog) -> Vec<Estimate> {
    run_until(f, log, T_END)
}

/// [`run`] up to mission time `t_end` (s).
fn run_until(f: Box<dyn Filter>, log: &MissionLog, t_end: f64) -> Vec<Estimate> {
    let t0 = f.time();
    let mut nav = Navigator::new(f, NavigatorConfig::default()).expect("navigator");
    let mut out = Vec::new();
    let mut imu = 0;
    for s in samples(log, t0).into_iter().take_while(|s| s.t() <= t_end) {
        let is_imu = matches!(s, SensorSample::Imu(_));
        nav.push(s).expect("push");
        if is_imu {
            imu += 1;
            if imu % 10 == 0 {
                out.push(nav.estimate());
            }
        }
    }
    out
}

/// A batch behind the Filter trait for the test: every estimate call
/// reads all members and keeps them.
struct BatchFilter {
    b: Mutex<GpuParticleBatch>,
    seen: Arc<Mutex<Vec<Vec<Estimate>>>>,
    stats: FilterStats,
}

impl Filter for BatchFilter {
    fn name(&self) -> &str {
        "batch"
    }
    fn time(&self) -> f64 {
        self.b.lock().unwrap().time()
    }
    fn predict(&mut self, imu: &ImuRow, dt: f64) -> auvnav::Result<()> {
        self.predict_batch(&[(*imu, dt)])
    }
    fn predict_batch(&mut self, imu: &[(ImuRow, f64)]) -> auvnav::Result<()> {
        self.b.get_mut().unwrap().predict_batch(imu)
    }
    fn update(&mut self, m: &Measurement<'_>) -> auvnav::Result<UpdateOutcome> {
        let sensor = m.sensor();
        Ok(match self.b.get_mut().unwrap().update(m)? {
            None => UpdateOutcome::Accepted { sensor, nis: None },
            Some(reason) => UpdateOutcome::Skipped { sensor, reason },
        })
    }
    fn estimate(&self) -> Estimate {
        let v = self.b.lock().unwrap().estimates().expect("read-back");
        let first = v[0].clone();
        self.seen.lock().unwrap().push(v);
        first
    }
    fn stats(&self) -> &FilterStats {
        &self.stats
    }
    fn snapshot(&self) -> auvnav::Result<Snapshot> {
        unimplemented!()
    }
    fn restore(&mut self, _s: &Snapshot) -> auvnav::Result<()> {
        unimplemented!()
    }
}

fn max_pos_diff(a: &[Estimate], b: &[Estimate]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let mut worst = (0.0f64, 0.0);
    for (x, y) in a.iter().zip(b) {
        assert!((x.t - y.t).abs() < 1e-9);
        let d = (x.pos - y.pos).norm();
        if d > worst.0 {
            worst = (d, x.t);
        }
    }
    worst
}

/// SPEC's CPU-GPU equivalence target for one filter over the whole quick
/// mission: every estimate within
/// 1e-3 m of the CPU filter's (measured on lavapipe: 4.8e-7 m at worst,
/// the two populations equal bit for bit but for the estimate's own
/// rounding); and the submissions and round trips of the replay: one round
/// trip per 10 Hz estimate, never one per IMU step.
#[test]
fn gpu_bootstrap_within_a_millimetre_of_the_cpu() {
    single_within_a_millimetre(ParticleKind::Bootstrap);
}

/// The same for MAPR (nomination, partial resampling, kernel and
/// measurement draws all on the device; measured on lavapipe: see the
/// printed line).
#[test]
fn gpu_mapr_within_a_millimetre_of_the_cpu() {
    single_within_a_millimetre(ParticleKind::Mapr);
}

fn single_within_a_millimetre(kind: ParticleKind) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(ctx) = gpu_or_skip() else { return };
    let log = mission(false, 1);
    let fcfg = FilterConfig::default();
    let init = init_from_truth(&log, &fcfg);
    let seed = 11;
    let t = std::time::Instant::now();
    let cpu = run_until(
        Box::new(ParticleFilter::new(kind, &pcfg(0), &fcfg, &init, &log.meta, seed).unwrap()),
        &log,
        WHOLE,
    );
    let cpu_s = t.elapsed().as_secs_f64();
    let before = ctx.counts();
    let t = std::time::Instant::now();
    let gpu = run_until(
        Box::new(GpuParticleFilter::new(kind, &pcfg(0), &fcfg, &init, &log.meta, seed).unwrap()),
        &log,
        WHOLE,
    );
    let gpu_s = t.elapsed().as_secs_f64();
    let after = ctx.counts();
    let imu_steps = log.imu.as_ref().map_or(0, |v| v.len());
    let subs = after.submissions - before.submissions;
    let trips = after.round_trips - before.round_trips;
    let (d, at) = max_pos_diff(&cpu, &gpu);
    eprintln!(
        "{kind} N = {N}, {} estimates, {imu_steps} IMU samples: max |p_gpu - p_cpu| = {d:.3e} m \
         (t = {at:.1} s); CPU {cpu_s:.1} s, GPU ({}) {gpu_s:.1} s; {subs} submissions, {trips} round trips",
        cpu.len(),
        ctx.adapter_info()
    );
    // One round trip per estimate (10 Hz), never one per IMU step.
    assert!(trips <= cpu.len() as u64 + 1, "{trips} round trips");
    assert!(trips * 5 < imu_steps as u64);
    assert!(d <= 1e-3, "GPU estimate {d} m from the CPU's at t = {at}");
}

/// The same target for a batch of two (B = 2): each member within 1e-3 m
/// of the CPU filter of its filter index at every estimate.
#[test]
fn gpu_batch_members_within_a_millimetre_of_the_cpu() {
    batch_within_a_millimetre(ParticleKind::Bootstrap);
}

/// The same for a batch of two MAPR filters.
#[test]
fn gpu_mapr_batch_members_within_a_millimetre_of_the_cpu() {
    batch_within_a_millimetre(ParticleKind::Mapr);
}

fn batch_within_a_millimetre(kind: ParticleKind) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(_) = gpu_or_skip() else { return };
    let log = mission(false, 1);
    let fcfg = FilterConfig::default();
    let init = init_from_truth(&log, &fcfg);
    let cpu: Vec<Vec<Estimate>> = (0..2)
        .map(|b| {
            run(
                Box::new(ParticleFilter::new(kind, &pcfg(b), &fcfg, &init, &log.meta, 11).unwrap()),
                &log,
            )
        })
        .collect();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let batch = BatchFilter {
        b: Mutex::new(
            GpuParticleBatch::new(kind, &pcfg(0), &fcfg, &init, &log.meta, 11, 2).unwrap(),
        ),
        seen: Arc::clone(&seen),
        stats: FilterStats::default(),
    };
    run(Box::new(batch), &log);
    let seen = seen.lock().unwrap();
    for (b, cpu_b) in cpu.iter().enumerate() {
        let member: Vec<Estimate> = seen.iter().map(|v| v[b].clone()).collect();
        let (d, at) = max_pos_diff(&member, cpu_b);
        eprintln!("{kind} batch member {b}: max |p_gpu - p_cpu| = {d:.3e} m (t = {at:.1} s)");
        assert!(d <= 1e-3, "member {b} {d} m from the CPU's at t = {at}");
    }
    // the two members are different filters (different Philox streams)
    let (d01, _) = max_pos_diff(&cpu[0], &cpu[1]);
    assert!(d01 > 1e-2, "filter indices 0 and 1 gave the same estimates");
}

/// An estimate asked before any measurement (the run loop's first row) is
/// the initial population's mean, finite and equal to the CPU's, for both
/// filters on the GPU (the weights start uniform on the device).
#[test]
fn gpu_estimate_before_any_update_is_the_cpus() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(_) = gpu_or_skip() else { return };
    let log = mission(false, 1);
    let fcfg = FilterConfig::default();
    let init = init_from_truth(&log, &fcfg);
    for kind in [ParticleKind::Bootstrap, ParticleKind::Mapr] {
        let cpu = ParticleFilter::new(kind, &pcfg(0), &fcfg, &init, &log.meta, 11).unwrap();
        let gpu = GpuParticleFilter::new(kind, &pcfg(0), &fcfg, &init, &log.meta, 11).unwrap();
        let (c, g) = (cpu.estimate(), gpu.estimate());
        assert!(g.pos.iter().all(|x| x.is_finite()), "{kind}: {:?}", g.pos);
        assert!(
            (c.pos - g.pos).norm() <= 1e-3,
            "{kind}: {} vs {}",
            c.pos,
            g.pos
        );
        assert!(
            (c.vel - g.vel).norm() <= 1e-5,
            "{kind}: {} vs {}",
            c.vel,
            g.vel
        );
    }
}
