//! The performance study (SPEC, "Who uses it"): `auvnav bench --filter
//! <kind>` times the particle filter `auvnav run` builds, per stage and per
//! backend ([`filter_bench`]: the CPU [`crate::filter::particle::ParticleFilter`]
//! with its own stage clock; [`filter_gpu`]: the
//! [`crate::filter::particle::GpuParticleFilter`] with the context's kernel
//! clock), with the roofline accounting of [`roofline`] (bytes and flops
//! per particle of every stage and kernel, the host's and the device's
//! measured copy bandwidth, each stage's achieved bandwidth and its
//! fraction of it, the step's memory floor, the predicted H100 step) and
//! the figure of [`figure`].
//!
//! Every figure is **nanoseconds per particle-step**. The record's keys
//! (stable, SPEC "CLI contract"):
//!
//! | key | what | per |
//! |---|---|---|
//! | `step_ns` | wall time of the mission loop: `--steps` IMU steps of the seed mission's schedule with their updates (7 DVL, 20 compass, 1 depth per second), then one estimate (the output; on the GPU the device wait) | particle and IMU step |
//! | `propagate_ns` | the propagate stage of that loop | particle and IMU step |
//! | `weight_mix_ns` | its weight stage (the update mix) | particle and update |
//! | `resample_ns` | the rest of each update: normalise, the kind's step after weighting (resampling, kernels, injection), gates | particle and update |
//! | `sir_step_ns` | wall time of one IMU step and one DVL update (the numpy baseline's step), an estimate closing each sample | particle and step |
//! | `weight_ns` | the weight stage of that SIR loop (one DVL update) | particle and update |
//! | `noise` | the random draws alone of one propagation step ([`crate::backend::cpu::propagate::imu_noise_sum`]); CPU only | particle and step |
//! | `host_device_words_per_update` | words moved between host and device by the mission loop's updates and estimates (both ways), GPU Rao-Blackwellised filter only (`gpu::rbpf_stages::Traffic`) | N words and update |
//!
//! `stages` (`sir_stages` for the SIR loop) holds every CPU stage or GPU
//! kernel with its calls, ns per call and per IMU step, bytes and flops
//! per particle, achieved GB/s and `roofline_fraction`. On the CPU the
//! stage clock runs inside the timed samples (the figures are those of
//! the median sample, and `*_min` of the fastest), and
//! `propagate_ns + u (weight_mix_ns + resample_ns) <= step_ns` holds with
//! `u` the sample's updates per IMU step (the stages partition the loop
//! but for the estimate). On the GPU the stage figures come from one more
//! sample with each kernel its own submission and wait
//! (`stage_timing: "submission"`; the adapter's timestamp queries are
//! reported, `timestamp_query`, not used), so they hold a submission
//! latency each and do not add up to `step_ns`, which is timed without.
//! The GPU path runs every kind of `--filter` (bootstrap, regularised, MCL,
//! auxiliary and MAPR through the update plan; the Rao-Blackwellised
//! filter with its population on the device); a kind without one would get
//! a GPU record whose `error` says so, listed under `unsupported`, and the
//! command would still succeed.
//!
//! `benches/filters.rs` is the criterion twin of `step_ns` (the same
//! filter objects and mission); [`inputs`] has the seeded inputs, [`grid`]
//! the options and the grid, [`report`] the JSON and the table.

pub mod figure;
pub mod filter_bench;
#[cfg(feature = "gpu")]
pub mod filter_gpu;
pub mod grid;
pub mod inputs;
pub mod report;
pub mod roofline;

pub use grid::{
    check_filter, parse_backends, parse_counts, run_grid, Backend, BenchOptions, BENCH_FILTERS,
};
pub use inputs::{BenchInputs, MissionRates};
pub use report::{BenchRecord, BenchReport, StageFigure};

/// How long and how often to time one stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingOptions {
    /// Timed samples; the report gives their median and minimum.
    pub repeats: usize,
    /// Wall time one sample should last at least (s): the iteration count
    /// is calibrated from one warm-up iteration so a sample lasts about
    /// this long (at least one iteration).
    pub sample_s: f64,
    /// The CPU filter runs its stages apart in the GPU's order
    /// (`--cpu-staged`) instead of fusing a resampling with the move after
    /// it (the default; the same numbers, [`crate::filter::particle::staged`]).
    pub cpu_staged: bool,
}

impl Default for TimingOptions {
    fn default() -> Self {
        TimingOptions {
            repeats: 5,
            sample_s: 0.2,
            cpu_staged: false,
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_odd_even_empty() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
