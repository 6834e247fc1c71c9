//! The Rao-Blackwellised (marginalised) particle filter, the chapter's 5.3.5
//! (78)-(79), in the form of Schon, Gustafsson & Nordlund (2005,
//! "Marginalized particle filters for mixed linear/nonlinear state-space
//! models"): the particles carry the attitude and the gyro bias (the
//! nonlinear part); each particle carries a Kalman filter over the states
//! that are linear and Gaussian given its attitude path, `x_l = [v_body,
//! p_ned, b_a]` with `v_dot = f - b_a + R^T g - omega x v`, `p_dot = R v`.
//!
//! | step | what | where |
//! |---|---|---|
//! | predict | gyro noise and bias walk drawn, attitude and Kalman prediction | [`crate::backend::cpu::rbpf_propagate`] |
//! | DVL, GPS fix, depth, pseudo-ranges | each particle's Kalman update; weight x= the innovation likelihood | [`crate::backend::cpu::rbpf_update`] |
//! | compass | weight x= the compass likelihood of the attitude (the bootstrap's), in progressive stages when it would collapse the weights | [`crate::backend::cpu::weight`], [`compass_update`] |
//! | resample | when `N_eff < ess_threshold N`, particles and covariances together | [`crate::backend::cpu::kf_store`] |
//! | kernel | Liu-West move of the attitudes and gyro biases after every resampling and between progressive stages | [`crate::backend::cpu::rbpf_kernel`] |
//!
//! The per-particle stages of the updates (the gate's dry run, the Kalman
//! updates, the compass likelihood, the resampling of particles and
//! covariances) run on an engine, [`RbpfStages`]: the host's twins above
//! ([`super::rbpf_stages::HostStages`]) or the device's kernels with the
//! population resident there ([`super::gpu::rbpf_stages::DeviceStages`]);
//! the decisions in this file (gate, tempering exponents, resampling,
//! Liu-West kernel) are the same code for both.
//!
//! The model, and where it is approximated:
//! - Attitude dynamics: the particles draw the gyro noise and integrate
//!   `omega_imu - b_g + n_g` with the bootstrap's kinematic step; the drawn
//!   `omega` enters `omega x v`, so the velocity dynamics are exactly linear
//!   given the particle (no term uses the measured rate). The accelerometer
//!   noise is not drawn but is the Kalman filter's process noise. The
//!   nonlinear state's dynamics do not depend on the linear states, so Schon
//!   et al.'s second Kalman update (the nonlinear dynamics as a measurement
//!   of the linear states) is empty.
//! - The gyro bias is a near-static parameter seen only through the attitude
//!   drift the compass observes. Carried by the particles it would collapse
//!   onto a few values (with the initial 0.02 rad/s spread and 300
//!   particles, the survivors are 5 mrad/s off within a second), so it gets
//!   a random walk (`[process] gyro_bias_random_walk` x
//!   `gyro_bias_walk_scale`) and, with the attitude, a Liu-West kernel move
//!   after every resampling (`kernel_bandwidth`), which keeps the mean and
//!   covariance (and the attitude-bias correlation) of the weighted cloud: a
//!   regularisation, (74), of the particle part. Giving each particle a
//!   Kalman filter of the bias, measured by its own drawn rates (exact given
//!   the path), was tried first: each particle then commits to the bias of
//!   its first step, and the compass must select among 3-D bias draws as
//!   before (1.7 m on the quick mission, case 1, N = 300).
//! - Discretisation: the Kalman prediction is the exact Jacobian of the
//!   propagation's Heun/trapezoid step (second order in `dt`), with the
//!   accelerometer noise entering as the step's mean force.
//! - Pseudo-ranges are linearised per particle at its Kalman mean
//!   (residuals there, line-of-sight rows from the host's linearisation about
//!   `p_ref`); DVL, fix and depth are linear.
//! - Compass: a prior much wider than the compass (the initial 20 mrad
//!   against 1-2 mrad) leaves one particle after the first update, off by
//!   several mrad, and only the gyro noise would move the cloud back (a
//!   minute of 2-3 mrad yaw error seen without it). The compass is
//!   therefore applied by progressive correction (Musso, Oudjane & Le Gland
//!   2001): in stages `lambda_1 + .. = 1` of its log-likelihood, each the
//!   largest of a fixed grid (`left 2^(-k/4)`, [`tempering_step`]) that
//!   keeps `N_eff >= progressive_ess N`, with a resampling and
//!   a Liu-West kernel move of the attitudes (which keeps their mean and
//!   covariance, not the exact intermediate posterior) between stages. The
//!   moved particles keep their Kalman parts.
//! - The initial attitude is drawn with the diagonal of the initial
//!   attitude covariance when its full factor does not exist (the blocks
//!   the Kalman filters hold are zero in the particles' spread).
//! - Everything in f32 (the GPU's precision), with the Joseph-form update
//!   and the packed symmetric covariance of [`crate::backend::cpu::kf`].
//!
//! The estimate is the mixture's: the weighted mean of the particles'
//! Kalman means and attitudes, the covariance of the means plus the
//! weighted mean of the Kalman covariances. Its moments (and the Liu-West
//! kernel's) are [`crate::backend::cpu::error_moments`]'s, in the GPU's
//! reduction tree, so the device reduces them where the population lives.

use super::config::RbpfParams;
use super::core::{initial_error_covariance, spread_population, ParticleCore};
use crate::backend::cpu::estimate::Moments;
use crate::backend::cpu::estimate::{ess, tree_max};
use crate::backend::cpu::expfix::exp_nonpositive;
use crate::backend::cpu::inject::Pinned;
use crate::backend::cpu::kf::{sym, ScalarObs, LB, LP, LV, NL, NSYM};
use crate::backend::cpu::kf_store::KfStore;
use crate::backend::cpu::normalize::normalize;
use crate::backend::cpu::propagate::ImuStep;
use crate::backend::cpu::rbpf_kernel::{RbpfKernel, KMAX};
use crate::backend::cpu::rbpf_update::{helmert, PseudorangeRows, RbpfObs};
use crate::backend::cpu::store::Particles;
use crate::backend::cpu::weight::WeightInput;
use crate::backend::cpu::RngKey;
use crate::filter::api::{SensorKind, UpdateOutcome};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::filter::kalman::chi2::gate_threshold;
use crate::particles::state::{StateModel, IBG, IQ};
use crate::Result;

use super::config::ParticleConfig;
use super::rbpf_stages::RbpfStages;

/// The initial population: attitudes drawn from `init`'s attitude
/// covariance and gyro biases from zero with `[initial] sigma_gyro_bias`;
/// every particle's Kalman filter at `init`'s velocity and position with
/// `init`'s covariance of them and the accelerometer bias at zero with
/// `[initial] sigma_accel_bias` (the biases only when the filter carries
/// them).
pub fn initial_population(
    pcfg: &ParticleConfig,
    fcfg: &FilterConfig,
    init: &InitialState,
    key: &RngKey,
) -> (Particles, KfStore) {
    let r = &pcfg.rbpf;
    let model = StateModel::Bias16;
    let cov = initial_error_covariance(model, init, fcfg, [false, false, true, r.gyro_bias, false]);
    let p = spread_population(model, pcfg.particles, init, &cov, key);
    let mut p0 = [0.0f32; NSYM];
    for a in 0..6 {
        for b in a..6 {
            p0[sym(a, b)] = init.cov[(a, b)] as f32;
        }
    }
    if r.accel_bias {
        let s = fcfg.initial.sigma_accel_bias;
        for k in 0..3 {
            p0[sym(LB + k, LB + k)] = (s * s) as f32;
        }
    }
    (p, KfStore::filled(pcfg.particles, &p0))
}

/// The IMU steps' sigmas as the Rao-Blackwellised filter uses them: the
/// gyro noise times `attitude_noise_scale`, the gyro-bias walk times
/// `gyro_bias_walk_scale` (zero without the bias), the accelerometer-bias
/// walk zero without that bias.
pub fn adjust_steps(steps: &mut [ImuStep], r: &RbpfParams) {
    for st in steps {
        st.sigma[1] = (f64::from(st.sigma[1]) * r.attitude_noise_scale) as f32;
        st.sigma[2] = if r.gyro_bias {
            (f64::from(st.sigma[2]) * r.gyro_bias_walk_scale) as f32
        } else {
            0.0
        };
        if !r.accel_bias {
            st.sigma[3] = 0.0;
        }
    }
}

/// Add the weighted mean of the Kalman covariances of `[v, p, b_a]` to the
/// moments' 15-state error covariance `[v, p, theta, b_g, b_a]` (the
/// mixture's covariance; see the module docs).
pub fn add_kalman_covariance(m: &mut Moments, mean_p: &[f32; NSYM]) {
    let n = m.n_err;
    let err = |a: usize| if a >= LB { 12 + a - LB } else { a };
    for a in 0..NL {
        for b in 0..NL {
            m.cov[err(a) * n + err(b)] += mean_p[sym(a, b)];
        }
    }
}

/// The measurement as rows of the Kalman part; `None` for the compass,
/// which weighs the attitude.
pub fn observation(inp: &WeightInput) -> Option<RbpfObs> {
    let row = |off: usize, h: [f32; 3], z: f32, inv_var: f32| ScalarObs {
        off,
        h,
        z,
        r: 1.0 / inv_var,
    };
    const E: [[f32; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    Some(match inp {
        WeightInput::Compass(_) => return None,
        WeightInput::Dvl(d) => {
            let m = d.geom.matrix();
            RbpfObs::Rows(
                (0..4)
                    .map(|i| {
                        let h = [0, 1, 2].map(|j| m[(i, j)] as f32);
                        row(LV, h, d.beams[i], d.inv_var)
                    })
                    .collect(),
            )
        }
        WeightInput::Fix(f) => RbpfObs::Rows(
            (0..3)
                .map(|k| row(LP, E[k], f.z_rel[k], f.inv_var[k]))
                .collect(),
        ),
        WeightInput::Depth(d) => RbpfObs::Rows(vec![row(LP, E[2], d.z_rel, d.inv_var)]),
        WeightInput::Pseudorange(pr) => {
            let u = helmert(pr.sats.len());
            let rows = u
                .iter()
                .map(|uk| {
                    [0, 1, 2].map(|j| {
                        uk.iter()
                            .zip(&pr.sats)
                            .map(|(c, s)| c * f64::from(s.los_unit[j]))
                            .sum::<f64>() as f32
                    })
                })
                .collect();
            RbpfObs::Pseudoranges(PseudorangeRows {
                sats: pr.sats.clone(),
                helmert: u
                    .iter()
                    .map(|r| r.iter().map(|&x| x as f32).collect())
                    .collect(),
                rows,
                var: 1.0 / pr.inv_var,
            })
        }
    })
}

/// Weigh the population by the measurement on `stages`: the Kalman
/// updates and their innovation likelihoods, or the compass likelihood of
/// the attitudes.
pub fn weigh(
    core: &mut ParticleCore,
    inp: &WeightInput,
    stages: &mut dyn RbpfStages,
) -> Result<()> {
    match observation(inp) {
        Some(obs) => stages.kalman_update(core, &obs),
        None => compass_update(core, inp, stages),
    }
}

/// Rows in a measurement of the linear part (its dimension).
fn dim(obs: &RbpfObs) -> usize {
    match obs {
        RbpfObs::Rows(r) => r.len(),
        RbpfObs::Pseudoranges(pr) => pr.rows.len(),
    }
}

/// The gate of a measurement of the linear part: rejected when even the
/// particle that explains it best has a NIS above `[gates]`'s chi-square
/// threshold for the sensor (an outlier for every hypothesis; each
/// particle's Kalman filter would otherwise take it), `None` to apply it.
/// GPS rejections go to the glitch logic ([`super::gps_gate::rbpf_rejected`]:
/// a reset only onto a run of fixes that agree with each other, undone by
/// fixes that agree with the track before it). After a run of rejections of
/// `[gates] reset_after_s` the measured sub-state of every particle's Kalman
/// filter is reset from the measurement instead (`pin`: the position of a fix or an
/// epoch's least-squares fix, the velocity inverted from the DVL beams), as
/// the Kalman filters' glitch reset does; a depth run opens the gate.
pub fn gate(
    core: &mut ParticleCore,
    inp: &WeightInput,
    sensor: SensorKind,
    pin: Option<&Pinned>,
    stages: &mut dyn RbpfStages,
) -> Result<Option<UpdateOutcome>> {
    let Some(obs) = observation(inp) else {
        return Ok(None);
    };
    let threshold = gate_threshold(core.setup.cfg.gates.sigmas(sensor), dim(&obs));
    if core.kf.is_none() || !threshold.is_finite() {
        return Ok(None);
    }
    let nis = f64::from(stages.min_nis(core, &obs)?);
    let key = sensor.name();
    if nis <= threshold {
        core.rejected_since.remove(key);
        if super::gps_gate::is_gps(sensor) {
            core.glitch.accepted();
        }
        return Ok(None);
    }
    if super::gps_gate::is_gps(sensor) {
        // the glitch test reads the positions' moments
        stages.state_to_host(core)?;
        return Ok(Some(super::gps_gate::rbpf_rejected(
            core, sensor, pin, nis, threshold,
        )));
    }
    let t = core.t;
    let since = *core.rejected_since.entry(key.to_string()).or_insert(t);
    let after = core.setup.cfg.gates.reset_after(sensor);
    if after > 0.0 && t - since >= after {
        core.rejected_since.remove(key);
        core.stats.note(format!(
            "rbpf: {sensor} rejected for {:.2} s: reset from it at t = {t}",
            t - since
        ));
        return Ok(match pin {
            Some(p) => {
                stages.edit_on_host(core)?;
                reset_from(core, p);
                Some(UpdateOutcome::Reset { sensor })
            }
            None => None,
        });
    }
    core.stats.note(format!(
        "rbpf: {sensor} at t = {t} rejected: no particle explains it (least NIS {nis:.3e} > {threshold:.1})"
    ));
    Ok(Some(UpdateOutcome::Rejected {
        sensor,
        nis,
        threshold,
    }))
}

/// Reset the pinned sub-state (position or velocity) of every particle's
/// Kalman filter: its mean to the measurement's, its covariance block to the
/// measurement's, its correlations with the rest dropped.
pub fn reset_from(core: &mut ParticleCore, pin: &Pinned) {
    let (off, mean, cov) = match *pin {
        Pinned::Position { mean, sigma } => {
            let c = [0, 1, 2]
                .map(|a| [0, 1, 2].map(|b| if a == b { sigma[a] * sigma[a] } else { 0.0 }));
            (LP, mean, c)
        }
        Pinned::Velocity { mean, chol } => {
            let c = [0, 1, 2]
                .map(|a| [0, 1, 2].map(|b| (0..3).map(|k| chol[a][k] * chol[b][k]).sum::<f32>()));
            (LV, mean, c)
        }
        Pinned::Attitude { .. } => return,
    };
    let Some((kf, _)) = core.kf.as_mut() else {
        return;
    };
    let base = [crate::particles::state::IV, crate::particles::state::IP][off / 3];
    for i in 0..core.p.len() {
        for k in 0..3 {
            core.p.comp_mut(base + k)[i] = mean[k];
        }
    }
    let mut cols = kf.elements_mut();
    for a in 0..NL {
        for b in a..NL {
            let (ia, ib) = (a >= off && a < off + 3, b >= off && b < off + 3);
            let v = if ia && ib {
                Some(cov[a - off][b - off])
            } else if ia || ib {
                Some(0.0)
            } else {
                None
            };
            if let Some(v) = v {
                cols[sym(a, b)].fill(v);
            }
        }
    }
}

/// Candidate tempering exponents per stage: `left 2^(-k/4)`, `k = 0 ..
/// TEMPER_CANDIDATES - 1` (down to `left / 256`).
pub const TEMPER_CANDIDATES: usize = 33;

/// N_eff (70) of the log-weights `logw + lambda ll` in f32: the maximum by
/// the reduction tree, the shifted weights by the integer `exp`
/// ([`exp_nonpositive`], the shaders' bits), the sums by the tree.
pub fn ess_tempered(logw: &[f32], ll: &[f32], lambda: f32) -> f32 {
    let x: Vec<f32> = logw.iter().zip(ll).map(|(a, b)| a + lambda * b).collect();
    let m = tree_max(&x);
    if !m.is_finite() {
        return 0.0;
    }
    let w: Vec<f32> = x.iter().map(|v| exp_nonpositive(v - m)).collect();
    ess(&w)
}

/// The stage's exponent: the largest candidate `left 2^(-k/4)` with
/// `N_eff(logw + lambda ll) >= target`, or the smallest candidate when none
/// keeps it (a fixed grid, so the GPU evaluates the same candidates in one
/// pass and picks the same one).
pub fn tempering_step(logw: &[f32], ll: &[f32], left: f32, target: f32) -> f32 {
    // the multipliers rounded once from f64 (the table a shader is handed)
    let cand = |k: usize| left * (2.0f64.powf(-(k as f64) / 4.0) as f32);
    (0..TEMPER_CANDIDATES)
        .map(cand)
        .find(|&l| ess_tempered(logw, ll, l) >= target)
        .unwrap_or_else(|| cand(TEMPER_CANDIDATES - 1))
}

/// The Liu-West kernel of bandwidth `h` for the particle part (attitude,
/// and the gyro bias when carried) from the population's moments `m`
/// under the current weights.
fn particle_kernel(core: &ParticleCore, m: &Moments, h: f64) -> RbpfKernel {
    let d = if core.pcfg.rbpf.gyro_bias { 6 } else { 3 };
    let mut cov = [[0.0f32; KMAX]; KMAX];
    for (a, row) in cov.iter_mut().enumerate().take(d) {
        for (b, x) in row.iter_mut().enumerate().take(d) {
            *x = m.cov[(6 + a) * m.n_err + 6 + b];
        }
    }
    let q = [m.mean[IQ], m.mean[IQ + 1], m.mean[IQ + 2], m.mean[IQ + 3]];
    let bg = [m.mean[IBG], m.mean[IBG + 1], m.mean[IBG + 2]];
    RbpfKernel::new(d, q, bg, &cov, h as f32)
}

/// Resample (particles and covariances) on `stages` and, with a positive
/// bandwidth, move the attitudes there by the kernel built on the host
/// from the moments before resampling (reduced by `stages`).
fn resample_and_move(core: &mut ParticleCore, h: f64, stages: &mut dyn RbpfStages) -> Result<()> {
    let kernel = if h > 0.0 {
        let m = stages.moments(core)?;
        Some(particle_kernel(core, &m, h))
    } else {
        None
    };
    stages.resample(core)?;
    if let Some(k) = kernel {
        let s = core.next_step();
        stages.kernel_move(core, &k, s)?;
    }
    Ok(())
}

/// The compass update by progressive correction (see the module docs): the
/// log-likelihood added in stages; between stages the weights are
/// normalised, the population resampled and the attitudes moved. A stage's
/// resampling and move take the update's next two step-counter values.
/// A failed resampling (or stage of the engine) is the update's error, as
/// in [`after_weight`].
pub fn compass_update(
    core: &mut ParticleCore,
    inp: &WeightInput,
    stages: &mut dyn RbpfStages,
) -> Result<()> {
    let r = core.pcfg.rbpf;
    let n = core.n();
    let target = (r.progressive_ess * n as f64) as f32;
    let mut left = 1.0f32;
    for stage in 0..r.progressive_stages.max(1) {
        let ll = stages.loglik(core, inp)?;
        let last = stage + 1 >= r.progressive_stages || target <= 0.0;
        let lambda = if last {
            left
        } else {
            tempering_step(&core.logw, &ll, left, target)
        };
        for (w, l) in core.logw.iter_mut().zip(&ll) {
            *w += lambda * l;
        }
        left -= lambda;
        if last || left <= 0.0 {
            return Ok(());
        }
        let _ = normalize(&mut core.logw, &mut core.w);
        core.pstats.progressive += 1;
        resample_and_move(core, r.progressive_bandwidth, stages)?;
    }
    Ok(())
}

/// The step after weighting: resample (particles and covariances) when the
/// policy asks or the weights collapsed, with the attitude kernel when
/// `kernel_bandwidth > 0`.
pub fn after_weight(
    core: &mut ParticleCore,
    ess: f32,
    degenerate: bool,
    stages: &mut dyn RbpfStages,
) -> Result<()> {
    if degenerate || core.wants_resample(ess) {
        resample_and_move(core, core.pcfg.rbpf.kernel_bandwidth, stages)?;
    }
    Ok(())
}
