//! Stage `rbpf_update` (twin of `shaders/rbpf_update.wgsl`): a measurement of
//! the Rao-Blackwellised filter's linear part (DVL beams, GPS fix, depth,
//! pseudo-ranges) applied to every particle's Kalman filter, and the
//! innovation's log-likelihood `log p(z | attitude path, z_1:k-1)` ADDED to
//! the particle's log-weight (Schon, Gustafsson & Nordlund 2005, the weight
//! of the marginalised particle filter). The compass, which sees only the
//! attitude, weighs the particles through the bootstrap's compass weight
//! ([`super::weight`]) instead.
//!
//! Every measurement is a sequence of scalar rows with independent noise
//! ([`ScalarObs`]), applied one after the other ([`super::kf`]): the four
//! DVL beams (30) on `v` (independent beam noise), the fix's three axes on
//! `p`, the depth (31) on `p_d`. Pseudo-ranges (27): the receiver clock
//! is removed by the Helmert contrasts of the epoch (`u_k = (1, .., 1, -k,
//! 0, ..) / sqrt(k (k + 1))`, `k = 1 .. n - 1`, orthonormal and orthogonal
//! to `(1, .., 1)`), whose noise is again independent with the pseudo-range
//! variance; each particle evaluates the satellites' residuals at its own
//! Kalman mean (the per-particle linearisation point) and uses the host's
//! line-of-sight vectors (about `p_ref`; they differ from the particle's own
//! by `|p - p_ref| / 2e7`, below f32 resolution) for the rows.

use super::for_each_item;
use super::kf::{kf_update_batch, ScalarObs, LP, NL, NSYM};
use super::kf_store::{KfChunkMut, KfStore};
use super::rbpf_propagate::RBPF_CHUNK;
use super::rbpf_propagate::{kf_mean, put_kf_mean};
use super::store::{ChunkMut, Particles};
use crate::sensors::gps::PseudorangeLinearisation;
use nalgebra::Vector3;

/// A pseudo-range epoch prepared on the host: the satellites' linearisations
/// (about `p_ref`, `ref_pos` zero, as the bootstrap's weight takes them)
/// and the Helmert rows.
#[derive(Debug, Clone, PartialEq)]
pub struct PseudorangeRows {
    /// One linearisation per satellite.
    pub sats: Vec<PseudorangeLinearisation<f32>>,
    /// `u[k][s]`, `k = 0 .. n - 2`: the Helmert contrasts (see the module
    /// docs).
    pub helmert: Vec<Vec<f32>>,
    /// `h[k] = sum_s u[k][s] e_s`, the rows over the position (computed in
    /// f64 on the host).
    pub rows: Vec<[f32; 3]>,
    /// Pseudo-range variance (m^2).
    pub var: f32,
}

/// A measurement of the linear part.
#[derive(Debug, Clone, PartialEq)]
pub enum RbpfObs {
    /// Scalar rows whose `z` is the measured value: the innovation is `z - h
    /// . x` at the mean as updated by the rows before.
    Rows(Vec<ScalarObs>),
    /// A pseudo-range epoch.
    Pseudoranges(PseudorangeRows),
}

/// The Helmert contrasts of an `n`-satellite epoch, `n - 1` rows of `n`
/// (f64; see the module docs).
pub fn helmert(n: usize) -> Vec<Vec<f64>> {
    (1..n)
        .map(|k| {
            let c = 1.0 / ((k * (k + 1)) as f64).sqrt();
            (0..n)
                .map(|s| match s.cmp(&k) {
                    std::cmp::Ordering::Less => c,
                    std::cmp::Ordering::Equal => -(k as f64) * c,
                    std::cmp::Ordering::Greater => 0.0,
                })
                .collect()
        })
        .collect()
}

/// The pseudo-range rows of one particle with Kalman mean `x`: each
/// satellite's residual at the particle's position, combined by the Helmert
/// rows, as measured values `z_k = sum_s u_ks r_s + h_k . p` (so that the
/// first innovation is `sum_s u_ks r_s`).
#[inline]
pub fn pseudorange_scalar_rows(pr: &PseudorangeRows, x: &[f32; NL]) -> Vec<ScalarObs> {
    let pos = Vector3::new(x[LP], x[LP + 1], x[LP + 2]);
    let res: Vec<f32> = pr.sats.iter().map(|s| s.residual(&pos, 0.0)).collect();
    pr.helmert
        .iter()
        .zip(&pr.rows)
        .map(|(u, h)| {
            let mut nu = 0.0f32;
            for (us, rs) in u.iter().zip(&res) {
                nu += us * rs;
            }
            let hx = h[0] * pos[0] + h[1] * pos[1] + h[2] * pos[2];
            ScalarObs {
                off: LP,
                h: *h,
                z: nu + hx,
                r: pr.var,
            }
        })
        .collect()
}

/// One particle: its Kalman filter updated with `obs`; returns the
/// log-likelihood (`-inf` for NaN) and the NIS.
#[inline]
pub fn rbpf_update_particle(s: &mut [f32; 16], cov: &mut [f32; NSYM], obs: &RbpfObs) -> (f32, f32) {
    let mut x = kf_mean(s);
    let (ll, nis) = match obs {
        RbpfObs::Rows(rows) => kf_update_batch(&mut x, cov, rows),
        RbpfObs::Pseudoranges(pr) => {
            let rows = pseudorange_scalar_rows(pr, &x);
            kf_update_batch(&mut x, cov, &rows)
        }
    };
    put_kf_mean(s, &x);
    if ll.is_nan() {
        (f32::NEG_INFINITY, f32::INFINITY)
    } else {
        (ll, nis)
    }
}

fn update_chunk(c: &mut ChunkMut<'_>, k: &mut KfChunkMut<'_>, logw: &mut [f32], obs: &RbpfObs) {
    for j in 0..c.len {
        let mut s = c.load(j);
        let mut cov = k.load(j);
        logw[j] += rbpf_update_particle(&mut s, &mut cov, obs).0;
        c.store(j, &s);
        k.store(j, &cov);
    }
}

/// Stage `rbpf_update`: every particle's Kalman filter updated with `obs`
/// and its log-likelihood added to `logw`, in parallel over chunks of
/// [`RBPF_CHUNK`].
pub fn rbpf_update(p: &mut Particles, kf: &mut KfStore, logw: &mut [f32], obs: &RbpfObs) {
    let items: Vec<_> = p
        .chunks_mut(RBPF_CHUNK)
        .into_iter()
        .zip(kf.chunks_mut(RBPF_CHUNK))
        .zip(logw.chunks_mut(RBPF_CHUNK))
        .collect();
    for_each_item(items, |((mut c, mut k), lw)| {
        update_chunk(&mut c, &mut k, lw, obs)
    });
}

/// The smallest NIS over the population of `obs`, the particles left
/// unchanged (the gate's dry run: [`rbpf_update_particle`] on copies), with
/// the fixed reduction order of [`super::estimate::tree_reduce`].
pub fn rbpf_min_nis(p: &Particles, kf: &KfStore, obs: &RbpfObs) -> f32 {
    super::estimate::tree_reduce(p.len(), f32::INFINITY, f32::min, |i| {
        let (mut s, mut cov) = (p.get(i), kf.get(i));
        rbpf_update_particle(&mut s, &mut cov, obs).1
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_helmert_rows_are_orthonormal_and_orthogonal_to_the_clock() {
        for n in 2..=12 {
            let u = helmert(n);
            assert_eq!(u.len(), n - 1);
            for (a, ua) in u.iter().enumerate() {
                let sum: f64 = ua.iter().sum();
                assert!(sum.abs() < 1e-12, "row {a} of n = {n} sums to {sum}");
                for (b, ub) in u.iter().enumerate() {
                    let d: f64 = ua.iter().zip(ub).map(|(x, y)| x * y).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((d - want).abs() < 1e-12, "n = {n}: <u{a}, u{b}> = {d}");
                }
            }
        }
    }
}
