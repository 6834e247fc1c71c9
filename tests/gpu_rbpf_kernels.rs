//! `shaders/rbpf_propagate.wgsl`, `shaders/rbpf_update.wgsl` (rows and
//! pseudo-range epochs) and
//! `shaders/rbpf_kernel.wgsl` against their CPU twins
//! `backend::cpu::rbpf_propagate::rbpf_propagate`,
//! `backend::cpu::rbpf_update::{rbpf_update, rbpf_update_particle}` and
//! `backend::cpu::rbpf_kernel::rbpf_kernel`, on a
//! batch of two filters of N = 128 particles (different keys and
//! measurements per filter, so the per-filter parameters are checked too).
//! Runs on any adapter (lavapipe in CI); without one it fails unless
//! `AUVNAV_SKIP_GPU=1` and `CI` is unset ([`gpu_or_skip`]).
//!
//! Tolerance: the kernels do the CPU's f32 operations in the CPU's order
//! (`+ - * /` and `sqrt` only, the shared Philox/Box-Muller and `ln`
//! polynomials), so a driver that rounds them correctly and fuses no
//! multiply-add (lavapipe) gives the CPU's bits, and the number of values
//! whose bits differ is printed. The asserted bound allows a driver that
//! contracts `a * b + c` into one rounding: each operation then differs by
//! at most one f32 rounding (2^-24 relative), and the 40 steps of the
//! propagation (each a few dozen operations deep, none cancelling more than
//! the state's own scale) stay below `2e-5` of each value's scale: `|x| +
//! 1` for the state and the log-weights (metres, m/s, radians: 2e-5 m at a
//! metre), `sqrt(P_aa P_bb)` for covariance element `(a, b)`.
#![cfg(feature = "gpu")]

use auvnav::backend::cpu::kf::{sym, ScalarObs, LP, LV, NL, NSYM};
use auvnav::backend::cpu::kf_store::KfStore;
use auvnav::backend::cpu::propagate::ImuStep;
use auvnav::backend::cpu::rbpf_kernel::{rbpf_kernel, RbpfKernel, KMAX};
use auvnav::backend::cpu::rbpf_propagate::{rbpf_propagate, RbpfPropagateParams};
use auvnav::backend::cpu::rbpf_update::{
    helmert, rbpf_update, rbpf_update_particle, PseudorangeRows, RbpfObs,
};
use auvnav::backend::cpu::store::Particles;
use auvnav::backend::cpu::RngKey;
use auvnav::backend::gpu::{gpu_or_skip, GpuOps};
use auvnav::particles::state::{StateModel, IBA, IBG, IP, IQ, IV};
use auvnav::sensors::gps::PseudorangeLinearisation;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 128;
const B: usize = 2;
const NX: usize = 16;
const SEED: u64 = 0x5EED_0015;
const FILTER_BASE: u32 = 3;
const TOL: f32 = 2e-5;

/// `B * N` particles like a filter's after a few minutes: ~1.5 m/s
/// forward, metres of position offset, attitude within 0.3 rad of
/// level-heading-1 rad, mrad/s gyro biases, cm/s^2 accelerometer biases,
/// and covariances with correlations (`A A^T / 10 + diag`, SPD).
fn population(seed: u64) -> (Particles, Vec<[f32; NSYM]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p = Particles::zeros(StateModel::Bias16, B * N);
    let mut covs = Vec::with_capacity(B * N);
    for i in 0..B * N {
        let mut s = [0.0f32; 16];
        s[IV] = 1.5 + rng.random_range(-0.05..0.05);
        s[IV + 1] = rng.random_range(-0.05..0.05);
        s[IV + 2] = rng.random_range(-0.05..0.05);
        for c in 0..3 {
            s[IP + c] = rng.random_range(-5.0..5.0);
            s[IBG + c] = rng.random_range(-2e-3..2e-3);
            s[IBA + c] = rng.random_range(-0.02..0.02);
        }
        let q = auvnav::attitude::quat_from_euler(
            rng.random_range(-0.3f64..0.3),
            rng.random_range(-0.3f64..0.3),
            1.0 + rng.random_range(-0.3f64..0.3),
        );
        for c in 0..4 {
            s[IQ + c] = q[c] as f32;
        }
        p.set(i, &s);
        let a: [[f64; NL]; NL] =
            std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-0.5..0.5)));
        let mut c = [0.0f32; NSYM];
        for r in 0..NL {
            for k in r..NL {
                let mut v: f64 = (0..NL).map(|j| a[r][j] * a[k][j]).sum::<f64>() * 0.1;
                if r == k {
                    v += [0.01, 0.01, 0.01, 1.0, 1.0, 0.5, 1e-4, 1e-4, 1e-4][r];
                }
                c[sym(r, k)] = v as f32;
            }
        }
        covs.push(c);
    }
    (p, covs)
}

/// Filter `f`'s particles and covariances as the CPU stores them.
fn member(p: &Particles, covs: &[[f32; NSYM]], f: usize) -> (Particles, KfStore) {
    let mut part = Particles::zeros(StateModel::Bias16, N);
    let mut kf = KfStore::filled(N, &[0.0; NSYM]);
    {
        let mut el = kf.elements_mut();
        for i in 0..N {
            part.set(i, &p.get(f * N + i));
            for e in 0..NSYM {
                el[e][i] = covs[f * N + i][e];
            }
        }
    }
    (part, kf)
}

/// The batch as the GPU stores it: component rows, element rows.
fn soa(p: &Particles, covs: &[[f32; NSYM]]) -> (Vec<f32>, Vec<f32>) {
    let state = (0..NX).flat_map(|c| p.comp(c).to_vec()).collect();
    let cov = (0..NSYM)
        .flat_map(|e| covs.iter().map(move |c| c[e]))
        .collect();
    (state, cov)
}

/// Largest scaled difference and the count of differing bits.
#[derive(Debug, Default)]
struct Diff {
    worst: f32,
    bits: usize,
    count: usize,
}

impl Diff {
    fn add(&mut self, cpu: f32, gpu: f32, scale: f32) {
        self.count += 1;
        if cpu.to_bits() != gpu.to_bits() {
            self.bits += 1;
            let d = if cpu == gpu {
                0.0
            } else {
                (cpu - gpu).abs() / scale
            };
            // a NaN or an infinity on one side only is the worst difference
            self.worst = self.worst.max(if d.is_nan() { f32::INFINITY } else { d });
        }
    }

    fn check(&self, what: &str) {
        eprintln!(
            "{what}: {} of {} values differ in bits, worst scaled difference {:e}",
            self.bits, self.count, self.worst
        );
        assert!(
            self.worst <= TOL,
            "{what}: worst scaled difference {:e} > {TOL:e}",
            self.worst
        );
    }
}

/// Compares the state (scale `|x| + 1`) and the covariances (scale
/// `sqrt(P_aa P_bb)` of the CPU's).
fn compare(what: &str, cpu: &[(Particles, KfStore)], gpu_state: &[f32], gpu_cov: &[f32]) {
    let total = B * N;
    let (mut ds, mut dc) = (Diff::default(), Diff::default());
    for (f, (p, kf)) in cpu.iter().enumerate() {
        for i in 0..N {
            let g = f * N + i;
            for c in 0..NX {
                let x = p.comp(c)[i];
                ds.add(x, gpu_state[c * total + g], x.abs() + 1.0);
            }
            let pc = kf.get(i);
            for a in 0..NL {
                for b in a..NL {
                    let scale = (pc[sym(a, a)] * pc[sym(b, b)]).sqrt();
                    dc.add(pc[sym(a, b)], gpu_cov[sym(a, b) * total + g], scale);
                }
            }
        }
    }
    ds.check(&format!("{what}: state"));
    dc.check(&format!("{what}: covariances"));
}

/// 40 IMU steps per filter that turn, accelerate and walk the gyro bias,
/// the sigmas as `rbpf::adjust_steps` leaves them (accelerometer noise,
/// gyro noise, gyro-bias walk, accelerometer-bias walk; velocity and
/// position walks), one step of zero length (skipped by both).
fn imu_steps(filter: usize) -> Vec<ImuStep> {
    (0..40u32)
        .map(|k| ImuStep {
            accel: [0.1 + 0.01 * k as f32, -0.05 * filter as f32, -9.8],
            dt: if k == 17 { 0.0 } else { 0.01 },
            gyro: [0.01, -0.002 * k as f32, 0.15 - 0.1 * filter as f32],
            step: 1000 + k,
            sigma: [0.0063, 0.0045, 2e-6, 1e-5],
            sigma_rw: [1e-4, 2e-4, 0.0, 0.0],
        })
        .collect()
}

#[test]
fn rbpf_propagate_matches_the_cpu() {
    if gpu_or_skip().is_none() {
        return;
    }
    let ops = GpuOps::shared().expect("kernels");
    let (p, covs) = population(5);
    let steps: Vec<Vec<ImuStep>> = (0..B).map(imu_steps).collect();
    let g = 9.81f32;
    let cpu: Vec<(Particles, KfStore)> = (0..B)
        .map(|f| {
            let (mut part, mut kf) = member(&p, &covs, f);
            let prm = RbpfPropagateParams {
                key: RngKey {
                    seed: SEED,
                    filter: FILTER_BASE + f as u32,
                },
                g,
            };
            rbpf_propagate(&mut part, &mut kf, &steps[f], &prm);
            (part, kf)
        })
        .collect();
    let (state, cov) = soa(&p, &covs);
    let flat: Vec<ImuStep> = steps.concat();
    let t0 = std::time::Instant::now();
    let (gs, gc) = ops
        .rbpf_propagate(&state, &cov, N as u32, &flat, true, SEED, FILTER_BASE, g)
        .expect("gpu rbpf_propagate");
    eprintln!("rbpf_propagate: GPU {:.3} s", t0.elapsed().as_secs_f64());
    // the stage did something: positions moved ~0.6 m, position variances grew
    let (p0, k0) = member(&p, &covs, 0);
    let moved = (0..N).all(|i| {
        let d = |c: usize| cpu[0].0.comp(IP + c)[i] - p0.comp(IP + c)[i];
        (d(0) * d(0) + d(1) * d(1)).sqrt() > 0.3
    });
    // (a particle's position variance may shrink through a negative
    // velocity-position correlation; the population's total grows)
    let trace = |kf: &KfStore| -> f32 {
        (0..N)
            .map(|i| (0..3).map(|k| kf.get(i)[sym(LP + k, LP + k)]).sum::<f32>())
            .sum()
    };
    let (before, after) = (trace(&k0), trace(&cpu[0].1));
    assert!(moved, "the propagation left the positions in place");
    assert!(after > before, "position variance {before} -> {after}");
    compare("rbpf_propagate", &cpu, &gs, &gc);
}

/// Filter `f`'s measurements: four DVL beam rows, a three-row GPS fix,
/// a depth row (different numbers per filter).
fn measurements(f: usize) -> Vec<RbpfObs> {
    let c = f as f32;
    let (s, ca) = (30f32.to_radians().sin(), 30f32.to_radians().cos());
    let beams: Vec<ScalarObs> = [45f32, 135.0, 225.0, 315.0]
        .iter()
        .enumerate()
        .map(|(i, az)| {
            let (sa, cz) = az.to_radians().sin_cos();
            ScalarObs {
                off: LV,
                h: [s * cz, s * sa, ca],
                z: 0.75 * cz + 0.1 * c - 0.02 * i as f32,
                r: 4e-4,
            }
        })
        .collect();
    let axis = |k: usize| std::array::from_fn(|j| if j == k { 1.0 } else { 0.0 });
    let fix = (0..3)
        .map(|k| ScalarObs {
            off: LP,
            h: axis(k),
            z: [1.2, -0.7, 0.4][k] + c,
            r: [4.0, 4.0, 9.0][k],
        })
        .collect();
    let depth = vec![ScalarObs {
        off: LP,
        h: axis(2),
        z: 0.3 - 0.5 * c,
        r: 0.01,
    }];
    vec![
        RbpfObs::Rows(beams),
        RbpfObs::Rows(fix),
        RbpfObs::Rows(depth),
        pseudoranges(f, 7),
    ]
}

/// Filter `f`'s pseudo-range epoch of `n` satellites about `p_ref` (the
/// origin): satellites 20,000 km out in different directions, the receiver
/// at a few metres' offset, ranges with a 30 m clock bias (which the
/// Helmert contrasts remove), variance 4 m^2; the rows as the filter
/// builds them (`rbpf::observation`).
fn pseudoranges(f: usize, n: usize) -> RbpfObs {
    use nalgebra::Vector3;
    let truth = Vector3::new(1.0, -2.0 + f as f64, 0.5);
    let sats: Vec<PseudorangeLinearisation<f32>> = (0..n)
        .map(|s| {
            let az = s as f64 * 0.9 + 0.2 * f as f64;
            let el = 0.3 + 0.1 * s as f64;
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), -el.sin());
            let sat = dir * 2.0e7;
            let pr = (truth - sat).norm() + 30.0 + 0.5 * (s as f64 - 3.0);
            PseudorangeLinearisation::new(pr, &Vector3::zeros(), &sat).to_f32()
        })
        .collect();
    let u = helmert(n);
    let rows = u
        .iter()
        .map(|uk| {
            [0, 1, 2].map(|j| {
                uk.iter()
                    .zip(&sats)
                    .map(|(c, s)| c * f64::from(s.los_unit[j]))
                    .sum::<f64>() as f32
            })
        })
        .collect();
    RbpfObs::Pseudoranges(PseudorangeRows {
        sats,
        helmert: u
            .iter()
            .map(|r| r.iter().map(|&x| x as f32).collect())
            .collect(),
        rows,
        var: 4.0,
    })
}

#[test]
fn rbpf_update_matches_the_cpu_for_dvl_fix_depth_and_pseudoranges() {
    if gpu_or_skip().is_none() {
        return;
    }
    let ops = GpuOps::shared().expect("kernels");
    let (p, covs) = population(9);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let logw0: Vec<f32> = (0..B * N).map(|_| rng.random_range(-6.0..-4.0)).collect();
    let per: Vec<Vec<RbpfObs>> = (0..B).map(measurements).collect();
    for (m, name) in ["dvl", "fix", "depth", "pseudoranges"].iter().enumerate() {
        let obs: Vec<RbpfObs> = per.iter().map(|v| v[m].clone()).collect();
        let mut cpu_logw = logw0.clone();
        let mut cpu_nis = Vec::with_capacity(B * N);
        let cpu: Vec<(Particles, KfStore)> = (0..B)
            .map(|f| {
                let (mut part, mut kf) = member(&p, &covs, f);
                for i in 0..N {
                    let (mut s, mut c) = (part.get(i), kf.get(i));
                    cpu_nis.push(rbpf_update_particle(&mut s, &mut c, &obs[f]).1);
                }
                rbpf_update(
                    &mut part,
                    &mut kf,
                    &mut cpu_logw[f * N..(f + 1) * N],
                    &obs[f],
                );
                (part, kf)
            })
            .collect();
        let (state, cov) = soa(&p, &covs);
        let r = ops
            .rbpf_update(&state, &cov, &logw0, N as u32, &obs)
            .expect("gpu rbpf_update");
        compare(&format!("rbpf_update {name}"), &cpu, &r.state, &r.cov);
        let (mut dl, mut dn) = (Diff::default(), Diff::default());
        for g in 0..B * N {
            dl.add(cpu_logw[g], r.logw[g], cpu_logw[g].abs() + 1.0);
            dn.add(cpu_nis[g], r.nis[g], cpu_nis[g].abs() + 1.0);
        }
        dl.check(&format!("rbpf_update {name}: log-weights"));
        dn.check(&format!("rbpf_update {name}: NIS (dry run)"));
        // the measurement mattered: log-weights moved and differ between
        // particles, the measured block's variance shrank
        let spread = cpu_logw.iter().zip(&logw0).map(|(a, b)| a - b);
        let (lo, hi) = spread.fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), d| {
            (l.min(d), h.max(d))
        });
        assert!(
            hi - lo > 0.1,
            "{name}: the log-likelihoods do not vary ({lo}..{hi})"
        );
        let off = if m == 0 { LV } else { LP + 2 };
        let (_, k0) = member(&p, &covs, 1);
        assert!(
            (0..N).all(|i| cpu[1].1.get(i)[sym(off, off)] < k0.get(i)[sym(off, off)]),
            "{name}: the measured variance did not shrink"
        );
    }
}

/// Filter `f`'s Liu-West kernel over `d` components: the mean attitude
/// level-heading-1 rad (the population's), a mean gyro bias, bandwidth
/// 0.3 and a correlated covariance (mrad^2, (mrad/s)^2).
fn liu_west(f: usize, d: usize) -> RbpfKernel {
    let q = auvnav::attitude::quat_from_euler(0.01, -0.02, 1.0 + 0.1 * f as f64);
    let mut cov = [[0.0f32; KMAX]; KMAX];
    for (i, row) in cov.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            let s = if i < 3 { 1e-3 } else { 1e-4 } * if j < 3 { 1e-3 } else { 1e-4 };
            *x = s * if i == j {
                2.0 + i as f32
            } else {
                0.4 / (1.0 + (i + j) as f32)
            };
        }
    }
    RbpfKernel::new(
        d,
        [q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32],
        [1e-3, -5e-4 * f as f32, 2e-4],
        &cov,
        0.3,
    )
}

/// `shaders/rbpf_kernel.wgsl` against `backend::cpu::rbpf_kernel` (the
/// Liu-West move after a resampling, `gpu::rbpf_stages` runs it on the
/// device population): attitude alone (d = 3) and attitude with gyro bias
/// (d = 6), two filters with their own kernels and keys. Bit equality on
/// a driver that fuses no multiply-add (the count of differing values is
/// printed), the scaled bound otherwise; and the move did move: every
/// attitude, and with d = 6 every bias, changed, the Kalman parts not.
#[test]
fn rbpf_kernel_matches_the_cpu() {
    if gpu_or_skip().is_none() {
        return;
    }
    let ops = GpuOps::shared().expect("kernels");
    let (p, covs) = population(9);
    let step = 4242;
    for d in [3usize, 6] {
        let kernels: Vec<RbpfKernel> = (0..B).map(|f| liu_west(f, d)).collect();
        let cpu: Vec<(Particles, KfStore)> = (0..B)
            .map(|f| {
                let (mut part, kf) = member(&p, &covs, f);
                let key = RngKey {
                    seed: SEED,
                    filter: FILTER_BASE + f as u32,
                };
                rbpf_kernel(&mut part, &kernels[f], &key, step);
                (part, kf)
            })
            .collect();
        let (state, cov) = soa(&p, &covs);
        let gs = ops
            .rbpf_kernel(&state, N as u32, &kernels, SEED, FILTER_BASE, step)
            .expect("gpu rbpf_kernel");
        let (p0, _) = member(&p, &covs, 1);
        let moved = |c: usize| (0..N).all(|i| cpu[1].0.comp(c)[i] != p0.comp(c)[i]);
        assert!(moved(IQ + 3), "d = {d}: an attitude did not move");
        assert_eq!(moved(IBG), d == 6, "d = {d}: the gyro biases");
        assert!(
            (0..N).all(|i| cpu[1].0.comp(IP)[i] == p0.comp(IP)[i]),
            "d = {d}: a Kalman mean moved"
        );
        compare(&format!("rbpf_kernel d = {d}"), &cpu, &gs, &cov);
    }
}
