//! Issue 15's acceptance test for the Rao-Blackwellised filter: the GPU
//! filter (`GpuRbpfFilter`, its population on the device) against the CPU
//! filter over the quick mission (case 1, GPS fixes, `--init truth`, N =
//! 128, seed 11), both driven by the same Navigator with the estimates
//! read at 10 Hz. Every estimate's position within SPEC's 1e-3 m of the
//! CPU's; velocity and attitude within 1e-5 (m/s, rad). The two populations
//! are the same bits on a driver that fuses no multiply-add (the kernels'
//! equivalence, `tests/gpu_rbpf_kernels.rs`, `tests/gpu_error_moments.rs`),
//! and the measurement-rate decisions are the CPU filter's own code, so on
//! lavapipe the estimates are expected identical; the bounds leave room
//! for a driver's rounding. The whole-mission test runs the adapter's
//! default route for the moments (on lavapipe the host's, over the state
//! read back); the 60 s tests force the hardware GPU's (on the device).
//! Without an adapter the tests fail unless `AUVNAV_SKIP_GPU=1` and `CI`
//! is unset.
#![cfg(feature = "gpu")]

mod particle_util;

use auvnav::attitude::{quat_conj, quat_mul, quat_to_rotvec};
use auvnav::backend::gpu::gpu_or_skip;
use auvnav::filter::api::{Estimate, Filter, SensorKind, SensorSample};
use auvnav::filter::navigator::{Navigator, NavigatorConfig};
use auvnav::filter::particle::{GpuRbpfFilter, ParticleConfig, ParticleFilter, ParticleKind};
use auvnav::filter::FilterConfig;
use auvnav::log::MissionLog;
use particle_util::{init_from_truth, mission, samples};

const N: usize = 128;
/// The whole quick mission (it ends at about 378 s).
const T_END: f64 = 1.0e9;

/// Push the log's samples, read the estimate after every 10th IMU sample
/// (10 Hz), up to mission time `t_end` (s); the estimates and the filter.
fn run_until(f: Box<dyn Filter>, log: &MissionLog, t_end: f64) -> (Vec<Estimate>, Navigator) {
    let all = samples(log, f.time());
    run_samples(f, all, t_end)
}

/// [`run_until`] over the samples `all`.
fn run_samples(
    f: Box<dyn Filter>,
    all: Vec<SensorSample>,
    t_end: f64,
) -> (Vec<Estimate>, Navigator) {
    let mut nav = Navigator::new(f, NavigatorConfig::default()).expect("navigator");
    let mut out = Vec::new();
    let mut imu = 0;
    for s in all.into_iter().take_while(|s| s.t() <= t_end) {
        let is_imu = matches!(s, SensorSample::Imu(_));
        nav.push(s).expect("push");
        if is_imu {
            imu += 1;
            if imu % 10 == 0 {
                out.push(nav.estimate());
            }
        }
    }
    (out, nav)
}

#[test]
fn gpu_rbpf_within_a_millimetre_of_the_cpu_over_the_quick_mission() {
    if gpu_or_skip().is_none() {
        return;
    }
    let log = mission(false, 1);
    let fcfg = FilterConfig::default();
    let init = init_from_truth(&log, &fcfg);
    let pcfg = ParticleConfig {
        particles: N,
        ..ParticleConfig::default()
    };
    let seed = 11;
    let t = std::time::Instant::now();
    let cpu_f = ParticleFilter::new(ParticleKind::Rbpf, &pcfg, &fcfg, &init, &log.meta, seed)
        .expect("cpu rbpf");
    let (cpu, cpu_nav) = run_until(Box::new(cpu_f), &log, T_END);
    let cpu_s = t.elapsed().as_secs_f64();
    let t = std::time::Instant::now();
    let gpu_f = GpuRbpfFilter::new(&pcfg, &fcfg, &init, &log.meta, seed).expect("gpu rbpf");
    let (gpu, gpu_nav) = run_until(Box::new(gpu_f), &log, T_END);
    let gpu_s = t.elapsed().as_secs_f64();
    assert_eq!(cpu.len(), gpu.len(), "estimate counts");
    assert!(
        cpu.len() > 3000,
        "only {} estimates: the mission was cut short",
        cpu.len()
    );
    let (mut dp, mut dv, mut da) = ((0.0f64, 0.0f64), (0.0f64, 0.0f64), (0.0f64, 0.0f64));
    let worse = |w: &mut (f64, f64), x: f64, t: f64| {
        let x = if x.is_nan() { f64::INFINITY } else { x };
        if x > w.0 {
            *w = (x, t);
        }
    };
    let mut identical = 0;
    for (a, b) in cpu.iter().zip(&gpu) {
        assert!((a.t - b.t).abs() < 1e-9, "times {} and {}", a.t, b.t);
        worse(&mut dp, (a.pos - b.pos).norm(), a.t);
        worse(&mut dv, (a.vel - b.vel).norm(), a.t);
        worse(
            &mut da,
            quat_to_rotvec(&quat_mul(&quat_conj(&a.q), &b.q)).norm(),
            a.t,
        );
        if a.pos == b.pos && a.vel == b.vel && a.q == b.q {
            identical += 1;
        }
    }
    // the stages after the device's propagation ran: resamplings, the
    // compass's progressive stages, Kalman updates
    let (cs, gs) = (
        cpu_nav.filter().particle_stats().expect("stats"),
        gpu_nav.filter().particle_stats().expect("stats"),
    );
    eprintln!(
        "rbpf CPU vs GPU over {:.1} s, {} estimates: max |dp| {:.2e} m (t {:.1}), |dv| {:.2e} m/s \
         (t {:.1}), attitude {:.2e} rad (t {:.1}); {identical} estimates identical; \
         CPU {cpu_s:.1} s, GPU {gpu_s:.1} s; updates {} / {}, resamples {} / {}, progressive {} / {}",
        cpu.last().map_or(0.0, |e| e.t),
        cpu.len(),
        dp.0,
        dp.1,
        dv.0,
        dv.1,
        da.0,
        da.1,
        cs.updates,
        gs.updates,
        cs.resamples,
        gs.resamples,
        cs.progressive,
        gs.progressive
    );
    assert!(
        cs.resamples > 10 && cs.progressive > 0,
        "the mission did not exercise the filter"
    );
    assert_eq!(
        (cs.updates, cs.resamples, cs.progressive),
        (gs.updates, gs.resamples, gs.progressive),
        "the filters took different decisions"
    );
    assert!(
        dp.0 <= 1e-3,
        "position differs by {:e} m at t = {:.2} s",
        dp.0,
        dp.1
    );
    assert!(
        dv.0 <= 1e-5,
        "velocity differs by {:e} m/s at t = {:.2} s",
        dv.0,
        dv.1
    );
    assert!(
        da.0 <= 1e-5,
        "attitude differs by {:e} rad at t = {:.2} s",
        da.0,
        da.1
    );
}

/// A GPU RBPF snapshot (through JSON, kind `rbpf@gpu`) at t = 60 s of the
/// quick mission (IMU steps queued, mid-dive), restored into a fresh GPU
/// filter: the restored snapshot is byte-identical, the next 20 s give
/// equal estimates bit for bit and byte-identical snapshots; the CPU filter
/// refuses the snapshot, naming its kind.
#[test]
fn gpu_rbpf_snapshots_restore_byte_identically() {
    if gpu_or_skip().is_none() {
        return;
    }
    use auvnav::filter::api::Snapshot;
    let log = mission(false, 1);
    let fcfg = FilterConfig::default();
    let init = init_from_truth(&log, &fcfg);
    let pcfg = ParticleConfig {
        particles: 64,
        ..ParticleConfig::default()
    };
    let gpu = || -> Box<dyn Filter> {
        Box::new(GpuRbpfFilter::new(&pcfg, &fcfg, &init, &log.meta, 5).expect("gpu rbpf"))
    };
    let t_snap = 60.0;
    let (first, rest): (Vec<SensorSample>, Vec<SensorSample>) = samples(&log, init.t)
        .into_iter()
        .filter(|s| s.t() <= t_snap + 20.0)
        .partition(|s| s.t() <= t_snap);
    let mut a = Navigator::new(gpu(), NavigatorConfig::default()).expect("navigator");
    for (k, s) in first.into_iter().enumerate() {
        a.push(s).expect("push");
        if k % 10 == 9 {
            a.estimate();
        }
    }
    let text = a.snapshot().expect("snapshot").to_json().expect("json");
    let snap = Snapshot::from_json(&text).expect("parses");
    assert!(text.contains("rbpf@gpu"), "the filter's snapshot kind");
    let mut b = Navigator::new(gpu(), NavigatorConfig::default()).expect("navigator");
    b.restore(&snap).expect("restore");
    assert!(
        b.snapshot().expect("snapshot").to_json().expect("json") == text,
        "the restored snapshot differs"
    );
    let mut compared = 0;
    for (k, s) in rest.iter().enumerate() {
        a.push(*s).expect("push");
        b.push(*s).expect("push");
        if k % 10 == 9 {
            assert_eq!(a.estimate(), b.estimate(), "diverged at t = {}", s.t());
            compared += 1;
        }
    }
    assert!(compared > 100, "only {compared} estimates compared");
    a.flush().expect("flush");
    b.flush().expect("flush");
    assert!(
        a.snapshot().expect("snapshot").to_json().expect("json")
            == b.snapshot().expect("snapshot").to_json().expect("json"),
        "the snapshots differ after resuming"
    );
    let cpu = ParticleFilter::new(ParticleKind::Rbpf, &pcfg, &fcfg, &init, &log.meta, 5)
        .expect("cpu rbpf");
    let mut c = Navigator::new(Box::new(cpu), NavigatorConfig::default()).expect("navigator");
    let err = c
        .restore(&snap)
        .expect_err("a GPU snapshot into a CPU filter");
    assert!(err.to_string().contains("@gpu"), "{err}");
}

/// Drive `f` directly (no Navigator) through `samples` up to `t_end`:
/// predictions by each IMU row's `dt`, updates by the other rows, an
/// estimate after every 10th IMU row; the estimates and the update count.
fn drive(f: &mut dyn Filter, samples: &[SensorSample], t_end: f64) -> (Vec<Estimate>, u64) {
    use auvnav::filter::api::Measurement;
    let (mut out, mut updates, mut imu, mut t) = (Vec::new(), 0u64, 0u64, f.time());
    let mut epoch: Vec<auvnav::log::GpsRow> = Vec::new();
    let upto: Vec<&SensorSample> = samples.iter().take_while(|s| s.t() <= t_end).collect();
    for (i, s) in upto.iter().enumerate() {
        if let SensorSample::Gps(r) = s {
            // one update per epoch: the satellites' rows at one time
            epoch.push(*r);
            let next_same = matches!(upto.get(i + 1), Some(SensorSample::Gps(q)) if q.t == r.t);
            if !next_same {
                f.update(&Measurement::Pseudoranges(&epoch))
                    .expect("update");
                updates += 1;
                epoch.clear();
            }
            continue;
        }
        let m = match s {
            SensorSample::Imu(r) => {
                f.predict(r, r.t - t).expect("predict");
                t = r.t;
                imu += 1;
                if imu % 10 == 0 {
                    out.push(f.estimate());
                }
                continue;
            }
            SensorSample::Compass(r) => Measurement::Compass(r),
            SensorSample::Dvl(r) => Measurement::Dvl(r),
            SensorSample::GpsFix(r) => Measurement::GpsFix(r),
            SensorSample::Depth(r) => Measurement::Depth(r),
            SensorSample::Gps(_) => unreachable!("epochs are taken above"),
        };
        f.update(&m).expect("update");
        updates += 1;
    }
    (out, updates)
}

/// The device-resident population (`filter::particle::gpu::rbpf_stages`):
/// over the first 60 s of the quick mission (N = 256, estimates at 10 Hz)
/// the GPU filter's estimates equal the CPU filter's (within the mission
/// test's bounds; bit for bit on lavapipe), and the words it moves between
/// host and device stay within the design's budget: per linear update the
/// N NIS values and the N log-likelihoods down; per compass stage the N
/// likelihoods down (stages beyond the first are progressive ones); per
/// resampling the N ancestors, the N weights and the reference index for
/// the moments and the Liu-West kernel's 48 constants up, the moments down
/// (weight sum, reference quaternion, 16 means, 120 covariance words); per
/// estimate the N weights, the reference index and a 3-word reference move
/// up, the moments and the 45-word mean Kalman covariance down; the
/// population up once (61 N). No particle state comes back (the clean log
/// has no GPS rejection, whose glitch test reads the positions): about 2.6
/// N words a measurement where the filter moved 122 N when every update
/// read the whole population back.
#[test]
fn gpu_rbpf_keeps_its_population_on_the_device() {
    if gpu_or_skip().is_none() {
        return;
    }
    let log = mission(false, 1);
    let tr = traffic_within_budget("fixes", &log, &FilterConfig::default(), samples);
    assert_eq!(tr.resets, 0, "the clean log has no resets");
}

/// [`gpu_rbpf_keeps_its_population_on_the_device`] with `gps_mode =
/// pseudorange` (the CPU's outcome counts and estimates, the same bits on
/// lavapipe): every epoch updates the population on the device
/// (`rbpf_update_pseudoranges`, linearised per particle in the kernel)
/// instead of bringing it back (61 N words each way an epoch before).
#[test]
fn gpu_rbpf_updates_pseudoranges_on_the_device() {
    if gpu_or_skip().is_none() {
        return;
    }
    let log = mission(false, 1);
    let mut fcfg = FilterConfig::default();
    fcfg.sensors.gps_mode = auvnav::filter::api::GpsMode::Pseudorange;
    let tr = traffic_within_budget(
        "pseudo-ranges",
        &log,
        &fcfg,
        particle_util::samples_with_pseudoranges,
    );
    assert!(tr.epochs > 200, "{} pseudo-range epochs", tr.epochs);
}

/// What [`traffic_within_budget`] counted.
struct Counted {
    resets: u64,
    epochs: u64,
}

/// The CPU and GPU RBPF (N = 256, seed 3) over the first 60 s of `log`
/// fed by `feed` with `fcfg`: the same decisions, every estimate within
/// 1e-3 m (the same bits on lavapipe), and the words moved within the
/// design's budget (see [`gpu_rbpf_keeps_its_population_on_the_device`];
/// a reset adds the population both ways, a GPS rejection the 16 N state
/// words down) and under a thirtieth of the 122 N a measurement of the
/// filter that read the population back at every measurement.
fn traffic_within_budget(
    label: &str,
    log: &MissionLog,
    fcfg: &FilterConfig,
    feed: fn(&MissionLog, f64) -> Vec<SensorSample>,
) -> Counted {
    const N: usize = 256;
    let init = init_from_truth(log, fcfg);
    let pcfg = ParticleConfig {
        particles: N,
        ..fcfg.particle
    };
    let all = feed(log, init.t);
    let t_end = init.t + 60.0;
    let mut cpu_f = ParticleFilter::new(ParticleKind::Rbpf, &pcfg, fcfg, &init, &log.meta, 3)
        .expect("cpu rbpf");
    let mut gpu_f = GpuRbpfFilter::new(&pcfg, fcfg, &init, &log.meta, 3).expect("gpu rbpf");
    // the hardware GPU's route, whatever the adapter
    gpu_f.set_moments_on_device(true);
    let (cpu, updates) = drive(&mut cpu_f, &all, t_end);
    let (gpu, _) = drive(&mut gpu_f, &all, t_end);
    assert_eq!(cpu.len(), gpu.len());
    let identical = cpu.iter().zip(&gpu).filter(|(a, b)| a == b).count();
    let dp = cpu
        .iter()
        .zip(&gpu)
        .map(|(a, b)| (a.pos - b.pos).norm())
        .fold(0.0f64, f64::max);
    let ps = gpu_f.particle_stats().expect("stats");
    assert_eq!(
        ps,
        Filter::particle_stats(&cpu_f).expect("stats"),
        "{label}: the filters took different decisions"
    );
    let st = Filter::stats(&gpu_f);
    assert_eq!(
        st.sensors,
        Filter::stats(&cpu_f).sensors,
        "{label}: outcomes"
    );
    let gps_rejected =
        st.counts(SensorKind::GpsFix).rejected + st.counts(SensorKind::Pseudorange).rejected;
    let epochs = st.counts(SensorKind::Pseudorange).accepted;
    let tr = gpu_f.traffic();
    let n = N as u64;
    let (e, r) = (cpu.len() as u64, ps.resamples);
    let moments = 5 + 16 + 120;
    let budget_down = updates * 2 * n
        + ps.progressive * n
        + r * moments
        + e * (moments + 45)
        + st.resets * 61 * n
        + gps_rejected * 16 * n;
    let budget_up = r * (2 * n + 1 + 48) + e * (n + 1 + 3) + (1 + st.resets) * 61 * n;
    let before = updates * 122 * n;
    eprintln!(
        "rbpf@gpu with {label}, 60 s, N = {N}: {updates} updates ({epochs} pseudo-range \
         epochs), {r} resamplings, {e} estimates, {} resets; {identical} of {} estimates \
         identical, max |dp| {dp:.2e} m; words up {} down {} ({:.1} N a measurement, against \
         122 N), round trips {}",
        st.resets,
        cpu.len(),
        tr.words_up,
        tr.words_down,
        (tr.words_up + tr.words_down) as f64 / (updates * n) as f64,
        tr.round_trips
    );
    assert!(dp <= 1e-3, "{label}: position differs by {dp:e} m");
    assert!(
        tr.words_down <= budget_down,
        "{label}: {} words down > {budget_down}",
        tr.words_down
    );
    assert!(
        tr.words_up <= budget_up,
        "{label}: {} words up > {budget_up}",
        tr.words_up
    );
    assert!(
        30 * (tr.words_up + tr.words_down) <= before,
        "{label}: {} words moved, not a thirtieth of {before}",
        tr.words_up + tr.words_down
    );
    Counted {
        resets: st.resets,
        epochs,
    }
}

/// CPU and GPU RBPF (N = 128, seed 9) over `log` up to `t_end` through the
/// Navigator, estimates at 10 Hz, samples from `feed`: the largest
/// position difference, the count of identical estimates, and both
/// filters' counters.
fn compare_on(
    log: &MissionLog,
    fcfg: &FilterConfig,
    feed: fn(&MissionLog, f64) -> Vec<SensorSample>,
    t_end: f64,
) -> (f64, usize, usize, [auvnav::filter::api::FilterStats; 2]) {
    let init = init_from_truth(log, fcfg);
    let pcfg = ParticleConfig {
        particles: 128,
        ..fcfg.particle
    };
    let run = |f: Box<dyn Filter>| {
        let (out, nav) = run_samples(f, feed(log, init.t), t_end);
        (out, nav.filter_stats().clone())
    };
    let cpu = ParticleFilter::new(ParticleKind::Rbpf, &pcfg, fcfg, &init, &log.meta, 9)
        .expect("cpu rbpf");
    let mut gpu = GpuRbpfFilter::new(&pcfg, fcfg, &init, &log.meta, 9).expect("gpu rbpf");
    gpu.set_moments_on_device(true);
    let (a, sa) = run(Box::new(cpu));
    let (b, sb) = run(Box::new(gpu));
    assert_eq!(a.len(), b.len(), "estimate counts");
    let dp = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x.pos - y.pos).norm())
        .fold(
            0.0f64,
            |m, d| if d.is_nan() { f64::INFINITY } else { m.max(d) },
        );
    let same = a.iter().zip(&b).filter(|(x, y)| x == y).count();
    (dp, same, a.len(), [sa, sb])
}

/// The gate's undo and the host's edits on the device-resident population:
/// the first 50 s of the quick mission with its GPS fixes in 5 .. 25 s
/// moved 200 m north (the glitch of `tests/gpu_faults.rs`: rejections,
/// then a reset onto the agreeing run of fixes) and every DVL sample in
/// 35 .. 38 s with 3 m/s added to its beams (rejected: no particle
/// explains it). The GPU filter applies each Kalman update ahead of the
/// gate and puts the population back when the gate rejects it, and a reset
/// edits the population on the host; it must take the CPU filter's
/// decisions (the same outcome counts) and give its estimates (within
/// 1e-3 m; the same bits on lavapipe).
#[test]
fn gpu_rbpf_rejections_and_resets_match_the_cpu() {
    if gpu_or_skip().is_none() {
        return;
    }
    let mut log = mission(false, 1);
    for r in log.gps_fix.iter_mut().flatten() {
        if r.t >= 5.0 && r.t < 25.0 {
            r.pos[0] += 200.0;
        }
    }
    for r in log.dvl.iter_mut().flatten() {
        if r.t >= 35.0 && r.t < 38.0 {
            for b in &mut r.beams {
                *b += 3.0;
            }
        }
    }
    let fcfg = FilterConfig::default();
    let (dp, same, total, [cs, gs]) = compare_on(&log, &fcfg, samples, 50.0);
    eprintln!(
        "rbpf faults, 50 s: max |dp| {dp:.2e} m, {same} of {total} estimates identical; \
         CPU {:?}, resets {}",
        cs.sensors, cs.resets
    );
    let (fix, dvl) = (cs.counts(SensorKind::GpsFix), cs.counts(SensorKind::Dvl));
    assert!(
        fix.rejected > 0 && dvl.rejected > 0 && cs.resets > 0,
        "the faults were not all rejected and reset: {:?}",
        cs.sensors
    );
    assert_eq!(
        (&cs.sensors, cs.resets),
        (&gs.sensors, gs.resets),
        "the GPU filter decided otherwise"
    );
    assert!(dp <= 1e-3, "position differs by {dp:e} m");
}
