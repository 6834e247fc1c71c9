//! `shaders/error_moments.wgsl` (with `reduce.wgsl`'s moments passes,
//! `gpu::error_moments::ErrorMoments`) against its CPU twin
//! `backend::cpu::error_moments`: two populations side by side (different
//! references, a third of the quaternions sign-flipped), 16 and 10
//! components, N = 256 (one moments block) and N = 3000 (two, so the
//! collapse pass runs).
//! Runs on any adapter (lavapipe in CI); without one it fails unless
//! `AUVNAV_SKIP_GPU=1` and `CI` is unset ([`gpu_or_skip`]).
//!
//! Tolerance: the kernels are the twin's `+ - * /` and `sqrt` in its order,
//! so a driver that rounds them correctly and fuses no multiply-add
//! (lavapipe) gives its bits (the count of differing values is printed).
//! The bound allows a driver that contracts `a * b + c`: each product or
//! sum then rounds once less, which moves a mean or a covariance element by
//! a few ulps of the magnitudes summed, under `1e-5` of its row's scale.
#![cfg(feature = "gpu")]

use auvnav::backend::cpu::error_moments::{align_quaternions, assemble, error_moments, error_rows};
use auvnav::backend::cpu::reduce::{segmented_sum, weighted_cov_rows, weighted_means_rows};
use auvnav::backend::cpu::store::Particles;
use auvnav::backend::gpu::{gpu_or_skip, GpuOps};
use auvnav::particles::state::{StateModel, IP, IQ, IV};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const B: usize = 2;
const TOL: f32 = 1e-5;

/// `B * N` particles of `model` about two different means, weights in
/// (0, 1], and one reference per population.
fn population(model: StateModel, seed: u64, n: usize) -> (Particles, Vec<f32>, Vec<u32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut p = Particles::zeros(model, B * n);
    let nx = model.nx();
    for i in 0..B * n {
        let f = (i / n) as f32;
        let mut s = [0.0f32; 16];
        for k in 0..3 {
            s[IV + k] = 1.5 * (1.0 - k as f32) + rng.random_range(-0.05..0.05);
            s[IP + k] = 10.0 * f + rng.random_range(-4.0..4.0);
        }
        for x in s.iter_mut().take(nx).skip(IQ + 4) {
            *x = rng.random_range(-0.02..0.02);
        }
        let half = 0.5 * (0.3 + f + rng.random_range(-0.2f32..0.2));
        let (a, b) = (
            rng.random_range(-0.1f32..0.1),
            rng.random_range(-0.1f32..0.1),
        );
        let q = [half.cos(), a, b, half.sin()];
        let qn = q.iter().map(|v| v * v).sum::<f32>().sqrt();
        let sign = if rng.random_range(0..3) == 0 {
            -1.0
        } else {
            1.0
        };
        for k in 0..4 {
            s[IQ + k] = sign * q[k] / qn;
        }
        p.set(i, &s);
    }
    let w: Vec<f32> = (0..B * n).map(|_| rng.random_range(1e-3f32..1.0)).collect();
    let reference = vec![17, (n as u32 * 4) / 5];
    (p, w, reference)
}

/// Values whose bits differ, and asserts each within `TOL` of its
/// row's scale (`scale(k)`).
fn compare(what: &str, cpu: &[f32], gpu: &[f32], scale: impl Fn(usize) -> f32) -> usize {
    assert_eq!(cpu.len(), gpu.len(), "{what}: lengths");
    let mut differ = 0;
    for (k, (a, b)) in cpu.iter().zip(gpu).enumerate() {
        if a.to_bits() != b.to_bits() {
            differ += 1;
        }
        let s = scale(k).max(1e-30);
        assert!(
            (a - b).abs() <= TOL * s,
            "{what}[{k}]: cpu {a:e}, gpu {b:e} (scale {s:e})"
        );
    }
    differ
}

#[test]
fn error_moments_match_the_cpu() {
    if gpu_or_skip().is_none() {
        return;
    }
    let ops = GpuOps::shared().expect("kernels");
    for (model, seed, n) in [
        (StateModel::Bias16, 5u64, 256usize),
        (StateModel::Bias16, 7, 3000),
        (StateModel::Nav10, 6, 3000),
    ] {
        let (p, w, reference) = population(model, seed, n);
        let nx = model.nx();
        let rows: Vec<&[f32]> = (0..nx).map(|c| p.comp(c)).collect();
        let wsum = segmented_sum(&w, n, B);
        // the CPU chain of backend::cpu::error_moments
        let aligned = align_quaternions(&rows, &reference, n);
        let aligned_rows: Vec<&[f32]> = aligned.chunks_exact(B * n).collect();
        let means = weighted_means_rows(&w, &wsum, &aligned_rows, n);
        let errors = error_rows(&rows, &reference, &means, n);
        let error_rows_: Vec<&[f32]> = errors.chunks_exact(B * n).collect();
        let zeros = vec![0.0f32; error_rows_.len() * B];
        let cov = weighted_cov_rows(&w, &wsum, &error_rows_, &zeros, n);
        // the device's
        let state: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
        let (g_means, g_cov) = ops
            .error_moments(&w, &wsum, &state, &reference, (n as u32, nx as u32))
            .expect("gpu error moments");
        let d_means = compare("means", &means, &g_means, |k| means[k].abs().max(1.0));
        let n_err = nx - 1;
        let diag = |a: usize, seg: usize| {
            // pair index of (a, a) in the row-major upper triangle
            let q = a * n_err - a * (a.saturating_sub(1)) / 2;
            cov[q * B + seg]
        };
        let pair = |q: usize| {
            let mut a = 0;
            let mut rest = q;
            while rest >= n_err - a {
                rest -= n_err - a;
                a += 1;
            }
            (a, a + rest)
        };
        let d_cov = compare("covariance", &cov, &g_cov, |k| {
            let (a, e) = pair(k / B);
            (diag(a, k % B) * diag(e, k % B)).sqrt()
        });
        eprintln!(
            "error moments, nx = {nx}, B = {B} x N = {n}: {d_means} of {} means and \
             {d_cov} of {} covariance words differ in their bits",
            means.len(),
            cov.len()
        );
        // the filter's one-population path gives what the device gives
        let mut one = Particles::zeros(model, n);
        for i in 0..n {
            one.set(i, &p.get(i));
        }
        let cpu_m = error_moments(&one, &w[..n], reference[0] as usize);
        let (m1, c1) = ops
            .error_moments(
                &w[..n],
                &wsum[..1],
                &one_state(&one),
                &reference[..1],
                (n as u32, nx as u32),
            )
            .expect("gpu error moments, one population");
        let q = [IQ, IQ + 1, IQ + 2, IQ + 3].map(|c| one.comp(c)[reference[0] as usize]);
        let gpu_m = assemble(wsum[0], &m1, &c1, q);
        assert_eq!(cpu_m.n_err, gpu_m.n_err);
        compare("one population's mean", &cpu_m.mean, &gpu_m.mean, |k| {
            cpu_m.mean[k].abs().max(1.0)
        });
        let s = cpu_m.cov.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        compare("one population's covariance", &cpu_m.cov, &gpu_m.cov, |_| s);
    }
}

/// The component rows of `p`, one after another.
fn one_state(p: &Particles) -> Vec<f32> {
    (0..p.model().nx())
        .flat_map(|c| p.comp(c).iter().copied())
        .collect()
}
