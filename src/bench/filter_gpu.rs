//! The GPU half of `auvnav bench --filter <kind>` ([`super::filter_bench`]
//! has the phases): the object `auvnav run --backend gpu` builds
//! ([`crate::filter::particle::gpu::gpu_filter`]), on the shared context. The timed samples run
//! with the kernel clock off (one device wait per estimate, as in a run);
//! one more sample of each phase runs with it on
//! ([`crate::backend::gpu::kernel_clock`], `stage_timing: "submission"`)
//! for the per-kernel figures, their bytes ([`super::roofline::gpu_kernel`])
//! and their fraction of the device's measured copy bandwidth.

use std::collections::BTreeMap;

use super::filter_bench::{
    bench_particle_config, calibrate, median_and_min, sample, Mission, Phase, Sample,
};
use super::inputs::{BenchInputs, BENCH_SEED};
use super::report::{BenchRecord, StageFigure};
use super::roofline::{gpu_kernel, H100_TBPS};
use super::TimingOptions;
use crate::backend::gpu::kernel_clock::KernelClock;
use crate::backend::gpu::layout::{MOMENT_BLOCK, SCAN_BLOCK, WG};
use crate::backend::gpu::GpuContext;
use crate::filter::api::Filter;
use crate::filter::config::FilterConfig;
use crate::filter::particle::config::ParticleKind;
use crate::filter::particle::gpu::rbpf_stages::Traffic;
use crate::filter::particle::GpuRbpfFilter;
use crate::log::MissionMeta;
use crate::particles::resampling::ResamplingScheme;
use crate::Result;

/// The GPU filter of `kind` on `n` particles, as `auvnav run --backend
/// gpu` builds it (an error for a kind without a GPU path).
pub fn gpu_filter(
    kind: ParticleKind,
    n: usize,
    resampling: ResamplingScheme,
    m: &Mission,
) -> Result<Box<dyn Filter>> {
    crate::filter::particle::gpu::gpu_filter(
        kind,
        &bench_particle_config(n, resampling),
        &FilterConfig::default(),
        &m.initial_state(),
        &MissionMeta::default(),
        BENCH_SEED,
    )
}

/// The filter a GPU record times: [`gpu_filter`]'s, with the
/// Rao-Blackwellised filter kept as itself for its host-device traffic.
enum BenchFilter {
    Rbpf(Box<GpuRbpfFilter>),
    Other(Box<dyn Filter>),
}

impl BenchFilter {
    fn new(
        kind: ParticleKind,
        n: usize,
        resampling: ResamplingScheme,
        m: &Mission,
    ) -> Result<BenchFilter> {
        Ok(if kind == ParticleKind::Rbpf {
            BenchFilter::Rbpf(Box::new(GpuRbpfFilter::new(
                &bench_particle_config(n, resampling),
                &FilterConfig::default(),
                &m.initial_state(),
                &MissionMeta::default(),
                BENCH_SEED,
            )?))
        } else {
            BenchFilter::Other(gpu_filter(kind, n, resampling, m)?)
        })
    }

    fn get(&mut self) -> &mut dyn Filter {
        match self {
            BenchFilter::Rbpf(f) => f.as_mut(),
            BenchFilter::Other(f) => f.as_mut(),
        }
    }

    fn traffic(&self) -> Option<Traffic> {
        match self {
            BenchFilter::Rbpf(f) => Some(f.traffic()),
            BenchFilter::Other(_) => None,
        }
    }
}

/// True for a kernel of the weight stage.
fn is_weight(label: &str) -> bool {
    label.starts_with("weight::")
}

fn is_propagate(label: &str) -> bool {
    label == "propagate::propagate" || label == "rbpf_propagate::rbpf_propagate"
}

/// Per-kernel figures of one kernel-clocked sample of `steps` IMU steps.
/// A kernel dispatched over fewer workgroups than one per block of
/// particles (a reduction's or scan's passes over partials, per-block
/// statistics) counts its share: its bytes per particle scale by
/// `min(1, workgroups block / (calls N))`.
fn kernel_figures(
    c: &KernelClock,
    n: usize,
    nx: usize,
    steps: u64,
    dev_gbps: Option<f64>,
) -> BTreeMap<String, StageFigure> {
    c.kernels
        .iter()
        .map(|(label, kt)| {
            let tr = gpu_kernel(label, nx).map(|mut t| {
                let items = kt.workgroups as f64 * f64::from(items_per_workgroup(label));
                let share = (items / (kt.calls.max(1) as f64 * n as f64)).min(1.0);
                t.bytes *= share;
                t.flops *= share;
                t
            });
            let f = StageFigure::new(kt.time.as_secs_f64(), n, kt.calls, steps, tr, dev_gbps);
            (label.clone(), f)
        })
        .collect()
}

/// Elements one workgroup takes: `SCAN_BLOCK` in the scans,
/// `MOMENT_BLOCK` in the moments passes, `WG` (one per invocation) in
/// every other kernel.
fn items_per_workgroup(label: &str) -> u32 {
    if label.starts_with("scan::") {
        SCAN_BLOCK
    } else if label == "reduce::moments_mean" || label == "reduce::moments_cov" {
        MOMENT_BLOCK
    } else {
        WG
    }
}

/// Sum of the kernels' times (s) that `pick` selects.
fn secs_of(c: &KernelClock, pick: impl Fn(&str) -> bool) -> f64 {
    c.kernels
        .iter()
        .filter(|(l, _)| pick(l))
        .map(|(_, kt)| kt.time.as_secs_f64())
        .sum()
}

/// The re-centring after an estimate: once per estimate, no part of the
/// SIR step.
const SHIFT: &str = "jitter::shift_positions";

/// Bytes per particle of one iteration of a clocked sample of `iters`
/// iterations (the kernels with a fixed count; `sir` leaves out
/// [`SHIFT`]).
fn bytes_per_iteration(figs: &BTreeMap<String, StageFigure>, iters: u64, sir: bool) -> f64 {
    figs.iter()
        .filter(|(l, _)| !(sir && *l == SHIFT))
        .filter_map(|(_, f)| f.bytes_per_particle.map(|b| b * f.calls as f64))
        .sum::<f64>()
        / iters.max(1) as f64
}

/// Dispatches per SIR iteration (without [`SHIFT`]).
fn dispatches_per_iteration(figs: &BTreeMap<String, StageFigure>, iters: u64) -> f64 {
    figs.iter()
        .filter(|(l, _)| *l != SHIFT)
        .map(|(_, f)| f.calls as f64)
        .sum::<f64>()
        / iters.max(1) as f64
}

/// Times the GPU filter of `kind` on `n` particles into a record; an
/// error for a kind the GPU path lacks (the caller keeps it on the record
/// as "does not run on the GPU").
#[allow(clippy::too_many_arguments)]
pub fn time_gpu(
    ctx: &GpuContext,
    kind: ParticleKind,
    resampling: ResamplingScheme,
    inp: &BenchInputs,
    n: usize,
    steps: usize,
    opts: &TimingOptions,
    dev_gbps: Option<f64>,
) -> Result<BenchRecord> {
    let mut m = Mission::new(inp);
    let mut f = BenchFilter::new(kind, n, resampling, &m)?;
    let nx = if kind == ParticleKind::Rbpf {
        16
    } else {
        bench_particle_config(n, resampling).model.nx()
    };
    let mut rec = BenchRecord::empty("gpu", n, steps);
    rec.stage_timing = Some("submission".into());
    rec.state_components = Some(nx);
    rec.adapter = Some(ctx.adapter_info().name.clone());
    for phase in [Phase::Mission(steps as u64), Phase::Sir] {
        let iters = calibrate(f.get(), &mut m, phase, opts)?;
        let mut samples = Vec::new();
        for _ in 0..opts.repeats.max(1) {
            samples.push(sample(f.get(), &mut m, phase, iters)?);
        }
        let (med, min) = median_and_min(&samples);
        let (med, min) = (med.clone(), min.clone());
        // one more sample, each kernel its own submission (the SIR
        // sample's closing estimate outside the clock: it is no part of
        // the step)
        ctx.set_kernel_clock(true);
        let before = f.traffic();
        let clocked = match phase {
            Phase::Mission(_) => sample(f.get(), &mut m, phase, iters),
            Phase::Sir => (0..iters)
                .try_for_each(|_| m.run_sir(f.get()).map(|_| ()))
                .map(|()| Sample {
                    secs: 0.0,
                    steps: iters,
                    updates: iters,
                    clock: None,
                }),
        };
        let after = f.traffic();
        let clock = ctx.set_kernel_clock(false).unwrap_or_default();
        let clocked = clocked?;
        std::hint::black_box(f.get().estimate());
        let nn = n as f64;
        let per = |secs: f64, count: u64| (count > 0).then(|| secs * 1e9 / (nn * count as f64));
        let figs = kernel_figures(&clock, n, nx, clocked.steps, dev_gbps);
        let prop = secs_of(&clock, is_propagate);
        let weight = secs_of(&clock, is_weight);
        let rest = secs_of(&clock, |l| !is_propagate(l) && !is_weight(l));
        match phase {
            Phase::Mission(_) => {
                rec.iters.insert("mission".into(), iters);
                rec.step_ns = per(med.secs, med.steps);
                rec.step_ns_min = per(min.secs, min.steps);
                rec.propagate_ns = per(prop, clocked.steps);
                rec.weight_mix_ns = per(weight, clocked.updates);
                rec.resample_ns = per(rest, clocked.updates);
                let bytes = bytes_per_iteration(&figs, iters, false) / steps.max(1) as f64;
                rec.set_floor(bytes, dev_gbps);
                rec.stages = figs;
                rec.host_device_words_per_update = before
                    .zip(after)
                    .filter(|_| clocked.updates > 0)
                    .map(|(a, b)| {
                        let words = (b.words_up - a.words_up) + (b.words_down - a.words_down);
                        words as f64 / (clocked.updates as f64 * nn)
                    });
            }
            Phase::Sir => {
                rec.iters.insert("sir".into(), iters);
                rec.sir_step_ns = per(med.secs, med.updates);
                rec.sir_step_ns_min = per(min.secs, min.updates);
                rec.weight_ns = per(weight, clocked.updates);
                // the predicted H100 step: this step's bytes at N = 10^6 over
                // 3.35 TB/s (bandwidth-bound; dispatch latency left out)
                let b = bytes_per_iteration(&figs, iters, true);
                rec.sir_bytes_per_particle = Some(b);
                rec.h100_step_ms_at_1e6 = Some(b * 1e6 / (H100_TBPS * 1e12) * 1e3);
                rec.sir_dispatches = Some(dispatches_per_iteration(&figs, iters));
                rec.sir_stages = figs;
            }
        }
    }
    if kind == ParticleKind::Rbpf {
        // its updates are device kernels and host stages on read-back
        // N-word vectors and 16-word states (`gpu::rbpf_stages`: the
        // ancestors, the Liu-West kernel, the transfers): the kernel clock
        // sees only the device's part, so there is no device figure of the
        // update, no device floor and no H100 step to predict from the
        // kernels
        rec.weight_mix_ns = None;
        rec.resample_ns = None;
        rec.weight_ns = None;
        rec.floor_ns = None;
        rec.floor_fraction = None;
        rec.bytes_per_particle_step = None;
        rec.h100_step_ms_at_1e6 = None;
        rec.sir_bytes_per_particle = None;
    }
    Ok(rec)
}
