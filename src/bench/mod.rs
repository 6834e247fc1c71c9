//! Per-stage timing of the bootstrap particle filter (SPEC, "Who uses it":
//! the performance study; the `auvnav bench` subcommand and
//! `benches/stages.rs` both run what is here, so there is one timing code).
//!
//! Every figure is **nanoseconds per particle-step**: the wall time of a
//! timed batch of iterations divided by (iterations x particles x the steps
//! one iteration does). The stages, each a [`Stage`]:
//!
//! | stage | one iteration | per |
//! |---|---|---|
//! | `propagate` | one batch of `K` IMU steps (`--steps`, default 10) | particle and IMU step |
//! | `weight` | one DVL update, eq. (30) (the update the chapter's filters apply most densely and the one `benches/numpy_bootstrap.py` uses) | particle and update |
//! | `weight_mix` | the seed mission's submerged update mix, 7 DVL + 20 compass (26) + 1 depth (31) updates (their rates in Hz) | particle and update |
//! | `resample` | the update tail: the log-weights put in place (a copy of stored ones, standing for the weight stage's output), normalise (max, exp, sum, N_eff), inclusive scan, systematic resampling (73), gather into the other store, log-weights reset | particle and update |
//! | `sir_step` | one whole step as the numpy baseline times it: propagate one IMU step, one DVL weight, the resample tail | particle and step |
//! | `noise` | the random draws alone of one propagation step ([`crate::backend::cpu::propagate::imu_noise_sum`]: two Philox4x32-10 blocks and three Box-Muller pairs per particle), the share of `propagate` and `sir_step` the counter-based RNG costs; CPU only | particle and step |
//!
//! and one derived figure, `step_ns`, the whole bootstrap filter per IMU step
//! at the seed mission's rates ([`MissionRates`]), resampling after every
//! update (SIR: the worst case; the filter's default policy resamples only
//! when N_eff < 0.5 N):
//!
//! ```text
//! step_ns = propagate_ns + u * (weight_mix_ns + resample_ns),
//! u = (f_dvl + f_compass + f_depth) / f_imu = (7 + 20 + 1) / 100 = 0.28
//! ```
//!
//! (GPS is applied only at the surface and is left out of the submerged mix.)
//! `step_ns` is formed from the medians (and, for `step_ns_min`, from the
//! minima) of its parts.
//!
//! The GPU path's timed region holds the submissions and one device wait
//! (`submit` of every iteration's command buffer, then `wait`): the time
//! until the device has finished, as a filter that submits one command
//! buffer per measurement interval and waits at its output rate sees it.
//! Until the GPU weight kernel exists, the GPU `weight`, `weight_mix`,
//! `sir_step` and `step` figures are `None` (see
//! `gpu::GpuBench::record_weight`, the one function to fill in).
//!
//! Files: [`inputs`] (the seeded population, IMU samples and measurements),
//! [`cpu`] (the rayon path), `gpu` (the wgpu path, feature `gpu`), [`grid`]
//! (the (backend, N) grid and its options), [`report`] (JSON and the table).

pub mod cpu;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod grid;
pub mod inputs;
pub mod report;

use std::time::Duration;

use crate::Result;

pub use grid::{check_filter, parse_backends, parse_counts, run_grid, Backend, BenchOptions};
pub use inputs::{BenchInputs, MissionRates};
pub use report::{BenchRecord, BenchReport};

/// One timed stage (see the module docs for what an iteration does).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// A batch of `K` IMU steps.
    Propagate,
    /// One DVL update.
    Weight,
    /// The seed mission's update mix (7 DVL, 20 compass, 1 depth).
    WeightMix,
    /// Normalise, scan, systematic resampling, gather, reset.
    Resample,
    /// Propagate one IMU step, one DVL weight, the resample tail.
    SirStep,
    /// The random draws of one propagation step alone (CPU only).
    Noise,
}

impl Stage {
    /// Every stage, in the order they are run and printed.
    pub const ALL: [Stage; 6] = [
        Stage::Propagate,
        Stage::Weight,
        Stage::WeightMix,
        Stage::Resample,
        Stage::SirStep,
        Stage::Noise,
    ];

    /// The stage's name (the JSON key without `_ns`).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Propagate => "propagate",
            Stage::Weight => "weight",
            Stage::WeightMix => "weight_mix",
            Stage::Resample => "resample",
            Stage::SirStep => "sir_step",
            Stage::Noise => "noise",
        }
    }
}

/// A population set up for timing its stages on one backend.
pub trait StageRunner {
    /// Particles.
    fn n(&self) -> usize;

    /// True when this backend has the stage (the GPU has no weight kernel
    /// yet).
    fn supports(&self, stage: Stage) -> bool;

    /// Particle-steps one iteration of `stage` does (`n * K` for
    /// propagate, `n * 28` for the update mix, `n` otherwise).
    fn elements(&self, stage: Stage) -> u64;

    /// Runs `iters` iterations of `stage` and returns their wall time,
    /// device wait included. Errors on an unsupported stage or a backend
    /// failure.
    fn run(&mut self, stage: Stage, iters: u64) -> Result<Duration>;
}

/// How long and how often to time one stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingOptions {
    /// Timed samples; the report gives their median and minimum.
    pub repeats: usize,
    /// Wall time one sample should last at least (s): the iteration count
    /// is calibrated from one warm-up iteration so a sample lasts about
    /// this long (at least one iteration).
    pub sample_s: f64,
}

impl Default for TimingOptions {
    fn default() -> Self {
        TimingOptions {
            repeats: 5,
            sample_s: 0.2,
        }
    }
}

/// One stage's figures, ns per particle-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Median over the samples.
    pub median_ns: f64,
    /// Fastest sample.
    pub min_ns: f64,
    /// Iterations in each sample.
    pub iters: u64,
}

/// The median of `x` (mean of the middle two for an even count); NaN for
/// an empty slice.
pub fn median(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut v = x.to_vec();
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Times `stage` on `r`: one warm-up iteration (which also calibrates the
/// iteration count), then `opts.repeats` samples. `Ok(None)` when the
/// backend lacks the stage.
pub fn measure(
    r: &mut dyn StageRunner,
    stage: Stage,
    opts: &TimingOptions,
) -> Result<Option<Timing>> {
    if !r.supports(stage) {
        return Ok(None);
    }
    let warm = r.run(stage, 1)?.as_secs_f64().max(1e-9);
    let iters = ((opts.sample_s / warm).ceil() as u64).clamp(1, 1_000_000);
    let per = 1e9 / (iters as f64 * r.elements(stage) as f64);
    let mut samples = Vec::with_capacity(opts.repeats.max(1));
    for _ in 0..opts.repeats.max(1) {
        samples.push(r.run(stage, iters)?.as_secs_f64() * per);
    }
    Ok(Some(Timing {
        median_ns: median(&samples),
        min_ns: samples.iter().copied().fold(f64::INFINITY, f64::min),
        iters,
    }))
}

/// `propagate + u (weight_mix + resample)`, `None` when a part is missing
/// (see the module docs).
pub fn step_formula(
    propagate: Option<f64>,
    weight_mix: Option<f64>,
    resample: Option<f64>,
    updates_per_imu_step: f64,
) -> Option<f64> {
    Some(propagate? + updates_per_imu_step * (weight_mix? + resample?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_odd_even_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn step_formula_amortises_the_updates() {
        // 100 ns propagate, updates at 0.28 per IMU step of 50 + 150 ns
        let s = step_formula(Some(100.0), Some(50.0), Some(150.0), 0.28).expect("all parts");
        assert!((s - 156.0).abs() < 1e-12);
        assert_eq!(step_formula(Some(1.0), None, Some(1.0), 0.28), None);
    }

    /// A runner whose iterations take a known time, to check the
    /// per-particle-step arithmetic of `measure`.
    struct Sleepy;
    impl StageRunner for Sleepy {
        fn n(&self) -> usize {
            1000
        }
        fn supports(&self, stage: Stage) -> bool {
            stage != Stage::Weight
        }
        fn elements(&self, _: Stage) -> u64 {
            2000
        }
        fn run(&mut self, _: Stage, iters: u64) -> Result<Duration> {
            // report (not sleep) 2 ms per iteration: 1000 ns per element
            Ok(Duration::from_micros(2000 * iters))
        }
    }

    #[test]
    fn measure_divides_by_iterations_and_elements() {
        let opts = TimingOptions {
            repeats: 3,
            sample_s: 0.01,
        };
        let t = measure(&mut Sleepy, Stage::Propagate, &opts)
            .expect("runs")
            .expect("supported");
        assert_eq!(t.iters, 5);
        assert!((t.median_ns - 1000.0).abs() < 1e-6, "{t:?}");
        assert!((t.min_ns - 1000.0).abs() < 1e-6, "{t:?}");
        assert!(measure(&mut Sleepy, Stage::Weight, &opts)
            .expect("runs")
            .is_none());
    }
}
