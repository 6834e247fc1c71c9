//! The bootstrap filter's stages per particle-step, CPU (rayon) and GPU
//! (wgpu, whatever adapter is present), over N = 10^3 .. 10^5 (set
//! `AUVNAV_BENCH_MAX_N=1000000` to go to 10^6): the same stages, inputs and
//! timed regions as `auvnav bench` (`auvnav::bench`; see its module docs
//! for what one iteration of each stage is). Throughput is in
//! particle-steps, so criterion's elements/s inverts to ns per
//! particle-step. The GPU iterations submit one command buffer each and
//! the device wait is inside the timed region (`iter_custom`). Thread
//! count of the CPU path: `RAYON_NUM_THREADS`. Without an adapter the GPU
//! group is skipped with a message.

use std::time::Duration;

use auvnav::bench::cpu::CpuBench;
use auvnav::bench::{BenchInputs, Stage, StageRunner};
use criterion::measurement::WallTime;
use criterion::{
    criterion_group, criterion_main, BenchmarkGroup, BenchmarkId, Criterion, Throughput,
};

/// IMU steps per propagate batch (as `auvnav bench`'s default `--steps`).
const STEPS: usize = 10;

fn counts() -> Vec<usize> {
    let max = std::env::var("AUVNAV_BENCH_MAX_N")
        .ok()
        .and_then(|s| auvnav::bench::parse_counts(&s).ok())
        .and_then(|v| v.first().copied())
        .unwrap_or(100_000);
    [1_000, 10_000, 100_000, 1_000_000, 10_000_000]
        .into_iter()
        .filter(|&n| n <= max)
        .collect()
}

fn stages(group: &mut BenchmarkGroup<'_, WallTime>, r: &mut dyn StageRunner) {
    let n = r.n();
    for stage in Stage::ALL {
        if !r.supports(stage) {
            eprintln!(
                "{}: not on this backend yet, skipped (N = {n})",
                stage.name()
            );
            continue;
        }
        group.throughput(Throughput::Elements(r.elements(stage)));
        group.bench_function(BenchmarkId::new(stage.name(), n), |b| {
            b.iter_custom(|iters| r.run(stage, iters).expect("stage runs"))
        });
    }
}

fn configure(group: &mut BenchmarkGroup<'_, WallTime>) {
    group.sample_size(10);
    group.warm_up_time(Duration::from_millis(300));
    group.measurement_time(Duration::from_secs(2));
}

fn cpu(c: &mut Criterion) {
    let inp = BenchInputs::seed().expect("inputs");
    let mut group = c.benchmark_group(format!(
        "stages cpu ({} threads)",
        rayon::current_num_threads()
    ));
    configure(&mut group);
    for n in counts() {
        let mut b = CpuBench::new(&inp, n, STEPS).expect("population");
        stages(&mut group, &mut b);
    }
    group.finish();
}

#[cfg(feature = "gpu")]
fn gpu(c: &mut Criterion) {
    use auvnav::backend::gpu::Kernels;
    use auvnav::bench::gpu::GpuBench;
    let (ctx, k) = match Kernels::shared() {
        Ok(x) => x,
        Err(e) => {
            eprintln!("skipping the GPU stages: no GPU adapter ({e})");
            return;
        }
    };
    let inp = BenchInputs::seed().expect("inputs");
    let mut group = c.benchmark_group(format!("stages gpu ({})", ctx.adapter_info().name));
    configure(&mut group);
    for n in counts() {
        let mut b = GpuBench::new(ctx, k, &inp, n, STEPS).expect("population");
        stages(&mut group, &mut b);
    }
    group.finish();
}

#[cfg(not(feature = "gpu"))]
fn gpu(_: &mut Criterion) {
    eprintln!("skipping the GPU stages: built without the `gpu` feature");
}

criterion_group!(benches, cpu, gpu);
criterion_main!(benches);
