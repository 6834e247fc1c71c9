//! CPU twin of `shaders/error_moments.wgsl`: the weighted moments of a
//! population in its error space ([`Moments`]: the mean state with its
//! quaternion normalised, the covariance of the error vector
//! `[v, p, theta, (b_g, b_a)]` with `theta = 2 vec(q_mean^-1 (x) q_i)`),
//! reduced in the GPU's tree order (`cpu::reduce`'s moments passes) so that
//! the device computes it where the population lives and gives these bits.
//!
//! The chain, the same on both sides:
//! 1. [`align_quaternions`]: each particle's state with its quaternion
//!    sign-aligned to the reference particle's (the heaviest, chosen on
//!    the host from the weights);
//! 2. their weighted means ([`super::reduce::weighted_means_rows`]);
//! 3. [`error_rows`]: each particle's error vector about that mean, its
//!    quaternion normalised ([`normalized_mean`]; the reference's when the
//!    norm is not positive and finite);
//! 4. the weighted covariance of the error rows about zero
//!    ([`super::reduce::weighted_cov_rows`]; `e - 0 = e`, so the products are
//!    `(w e_a) e_b`).
//!
//! It is `estimate::weighted_moments`'s arithmetic per particle, with the
//! moments passes' tree instead of `tree_sum_many`'s, so the two agree to
//! f32 rounding (tested). The Rao-Blackwellised filter uses this one on
//! both backends (its estimate and its Liu-West kernel's constants).

use super::estimate::{error_vector, normalize_mean_quaternion, Moments};
use super::reduce::{segmented_sum, weighted_cov_rows, weighted_means_rows};
use super::store::Particles;
use crate::particles::state::IQ;

/// The quaternion of particle `g` in component rows `rows`.
fn quat_at(rows: &[&[f32]], g: usize) -> [f32; 4] {
    [IQ, IQ + 1, IQ + 2, IQ + 3].map(|c| rows[c][g])
}

/// Shader `align_quaternions`: the state rows of `segments` populations of
/// `seg_len` particles (`rows[c][seg * seg_len + i]`), each particle's
/// quaternion multiplied by the sign of its dot product with the quaternion
/// of its segment's reference particle `reference[seg]` (-1 below zero).
/// Returns the aligned rows, component-major (`c * stride + g`).
pub fn align_quaternions(rows: &[&[f32]], reference: &[u32], seg_len: usize) -> Vec<f32> {
    let stride = rows.first().map_or(0, |r| r.len());
    let mut out = vec![0.0f32; rows.len() * stride];
    for g in 0..stride {
        let seg = g / seg_len.max(1);
        let r = quat_at(rows, seg * seg_len + reference[seg] as usize);
        let q = quat_at(rows, g);
        let dot = r[0] * q[0] + r[1] * q[1] + r[2] * q[2] + r[3] * q[3];
        let sg = if dot < 0.0 { -1.0 } else { 1.0 };
        for (c, row) in rows.iter().enumerate() {
            let v = row[g];
            out[c * stride + g] = if (IQ..IQ + 4).contains(&c) { sg * v } else { v };
        }
    }
    out
}

/// The mean state of segment `seg` from the means of the aligned rows
/// (`means[c * segments + seg]`) with its quaternion normalised, or set to
/// `q_ref` where the norm is not positive and finite (as
/// `estimate::weighted_moments` does).
pub fn normalized_mean(means: &[f32], segments: usize, seg: usize, q_ref: [f32; 4]) -> [f32; 16] {
    let nx = means.len() / segments.max(1);
    let mut m = [0.0f32; 16];
    for (c, x) in m.iter_mut().enumerate().take(nx) {
        *x = means[c * segments + seg];
    }
    normalize_mean_quaternion(&mut m, q_ref);
    m
}

/// Shader `error_rows`: each particle's error vector about its segment's
/// [`normalized_mean`] (the body-frame attitude error `2 vec(q_m^-1 (x)
/// q_i)`, sign-aligned; `estimate::error_vector`'s operations), `n_err =
/// components - 1` rows, component-major (`a * stride + g`).
pub fn error_rows(rows: &[&[f32]], reference: &[u32], means: &[f32], seg_len: usize) -> Vec<f32> {
    let stride = rows.first().map_or(0, |r| r.len());
    let n_err = rows.len().saturating_sub(1);
    let segments = reference.len().max(1);
    let mut out = vec![0.0f32; n_err * stride];
    let mean_of: Vec<[f32; 16]> = (0..segments)
        .map(|seg| {
            let q_ref = quat_at(rows, seg * seg_len + reference[seg] as usize);
            normalized_mean(means, segments, seg, q_ref)
        })
        .collect();
    for g in 0..stride {
        let m = &mean_of[g / seg_len.max(1)];
        let mut st = [0.0f32; 16];
        for (c, row) in rows.iter().enumerate() {
            st[c] = row[g];
        }
        let e = error_vector(&st, m, n_err);
        for (a, x) in e.iter().enumerate().take(n_err) {
            out[a * stride + g] = *x;
        }
    }
    out
}

/// The [`Moments`] of one population from what the chain produced: the
/// weight sum, the aligned rows' means (`nx`), the error covariance's upper
/// triangle (pairs row-major) and the reference quaternion. A total weight
/// that is not positive and finite gives `estimate::weighted_moments`'s
/// answer for it (zero mean with a unit quaternion, zero covariance).
pub fn assemble(sum_w: f32, means: &[f32], cov_pairs: &[f32], q_ref: [f32; 4]) -> Moments {
    let n_err = means.len().saturating_sub(1);
    if !(sum_w > 0.0 && sum_w.is_finite()) {
        let mut mean = [0.0f32; 16];
        mean[IQ] = 1.0;
        return Moments {
            sum_w: 0.0,
            mean,
            cov: vec![0.0; n_err * n_err],
            n_err,
        };
    }
    let mut cov = vec![0.0f32; n_err * n_err];
    let mut r = 0;
    for a in 0..n_err {
        for b in a..n_err {
            cov[a * n_err + b] = cov_pairs[r];
            cov[b * n_err + a] = cov_pairs[r];
            r += 1;
        }
    }
    Moments {
        sum_w,
        mean: normalized_mean(means, 1, 0, q_ref),
        cov,
        n_err,
    }
}

/// The error-space moments of `p` under weights `w` (not necessarily
/// normalised), quaternions aligned to particle `reference`'s: the chain
/// of the module docs on the host.
pub fn error_moments(p: &Particles, w: &[f32], reference: usize) -> Moments {
    let n = p.len();
    let nx = p.model().nx();
    let rows: Vec<&[f32]> = (0..nx).map(|c| p.comp(c)).collect();
    let q_ref = quat_at(&rows, reference);
    let wsum = segmented_sum(w, n, 1);
    let reference = [reference as u32];
    let aligned = align_quaternions(&rows, &reference, n);
    let aligned_rows: Vec<&[f32]> = aligned.chunks_exact(n.max(1)).collect();
    let means = weighted_means_rows(w, &wsum, &aligned_rows, n);
    if !(wsum[0] > 0.0 && wsum[0].is_finite()) {
        return assemble(wsum[0], &means, &[], q_ref);
    }
    let errors = error_rows(&rows, &reference, &means, n);
    let error_rows: Vec<&[f32]> = errors.chunks_exact(n.max(1)).collect();
    let zeros = vec![0.0f32; error_rows.len()];
    let cov = weighted_cov_rows(w, &wsum, &error_rows, &zeros, n);
    assemble(wsum[0], &means, &cov, q_ref)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::estimate::weighted_moments;
    use crate::particles::state::{StateModel, IBA, IBG, IP, IV};

    /// A population of `n` 16-state particles spread about a mean with
    /// some quaternions sign-flipped.
    fn population(n: usize) -> (Particles, Vec<f32>) {
        let mut p = Particles::zeros(StateModel::Bias16, n);
        let w: Vec<f32> = (0..n).map(|i| 0.5 + ((i * 7) % 11) as f32 / 11.0).collect();
        for i in 0..n {
            let x = i as f32;
            let mut s = p.get(i);
            for k in 0..3 {
                s[IV + k] = 1.0 + 0.01 * ((x * (k + 1) as f32).sin());
                s[IP + k] = 10.0 * k as f32 + 0.3 * ((x * 0.7 + k as f32).cos());
                s[IBG + k] = 1e-3 * ((x * 1.3 + k as f32).sin());
                s[IBA + k] = 1e-2 * ((x * 0.9 + k as f32).cos());
            }
            let (a, b) = (0.02 * x.sin(), 0.03 * (x * 0.5).cos());
            let q = [1.0, a, b, 0.01];
            let qn = q.iter().map(|v| v * v).sum::<f32>().sqrt();
            let sign = if i % 3 == 0 { -1.0 } else { 1.0 };
            for k in 0..4 {
                s[IQ + k] = sign * q[k] / qn;
            }
            p.set(i, &s);
        }
        (p, w)
    }

    #[test]
    fn agrees_with_the_estimates_moments_to_rounding() {
        // Same per-particle arithmetic, another summation tree: equal to a
        // few f32 ulps of the magnitudes (the tolerance is 1e-5 relative).
        for n in [1usize, 5, 300, 5000] {
            let (p, w) = population(n);
            let best = crate::backend::cpu::estimate::argmax(&w);
            let q = [IQ, IQ + 1, IQ + 2, IQ + 3].map(|c| p.comp(c)[best]);
            let a = weighted_moments(&p, &w, q);
            let b = error_moments(&p, &w, best);
            assert_eq!(a.n_err, b.n_err);
            let close = |x: f32, y: f32, scale: f32| (x - y).abs() <= 1e-5 * scale.max(1e-12);
            assert!(close(a.sum_w, b.sum_w, a.sum_w), "{n}: sum_w");
            for c in 0..16 {
                assert!(close(a.mean[c], b.mean[c], 30.0), "{n}: mean {c}");
            }
            let scale = a.cov.iter().fold(0.0f32, |m, x| m.max(x.abs()));
            for (k, (x, y)) in a.cov.iter().zip(&b.cov).enumerate() {
                assert!(close(*x, *y, scale), "{n}: cov {k}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn two_particles_give_the_exact_mixture() {
        // Weights 1 and 3, positions 1 m and 3 m north, the same attitude
        // with opposite signs: mean 2.5 m, variance 0.75 m^2, no attitude
        // spread (the sign is aligned away).
        let mut p = Particles::zeros(StateModel::Bias16, 2);
        for (i, (north, sign)) in [(1.0f32, 1.0f32), (3.0, -1.0)].into_iter().enumerate() {
            let mut s = p.get(i);
            s[IP] = north;
            s[IQ] = sign;
            p.set(i, &s);
        }
        let m = error_moments(&p, &[1.0, 3.0], 1);
        assert_eq!(m.sum_w, 4.0);
        assert_eq!(m.mean[IP], 2.5);
        assert_eq!(&m.mean[IQ..IQ + 4], &[-1.0, 0.0, 0.0, 0.0]);
        assert_eq!(m.cov[3 * 15 + 3], 0.75);
        let others: f32 = m.cov.iter().map(|x| x.abs()).sum::<f32>() - 0.75;
        assert_eq!(others, 0.0);
    }

    #[test]
    fn zero_weight_gives_the_degenerate_answer() {
        let (p, _) = population(10);
        let m = error_moments(&p, &[0.0; 10], 0);
        assert_eq!(m.sum_w, 0.0);
        assert_eq!(m.mean[IQ], 1.0);
        assert!(m.cov.iter().all(|&x| x == 0.0));
    }
}
