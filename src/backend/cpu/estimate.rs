//! Reductions in the GPU's tree order: sums and maxima over the population,
//! the effective sample size (70), and the weighted mean and covariance the
//! filters report.
//!
//! Order (the GPU's workgroup reduction, mirrored exactly): the particles are
//! cut into blocks of [`BLOCK`]; a block is padded with the identity and
//! reduced in place by halving strides, `a[t] = op(a[t], a[t + s])` for
//! `t < s`, `s = 128, 64, ..., 1`; the block results are reduced again by
//! the same rule, block after block, until one value is left. Blocks are
//! independent, so rayon may run them on any thread: the result is the same
//! bit for bit. (The GPU helper's `reduce.rs` will hold the shader twin of
//! this tree; until it lands the filters use this one.)
//!
//! Precision: a pairwise f32 sum of N terms has a relative error of about
//! `log2(N) * 6e-8` (1.2e-6 at 10^6), where a sequential sum has `N * 6e-8`.

use super::{map_items, CHUNK};

use super::store::Particles;
use crate::particles::state::{State, IBA, IBG, IQ, IV};

/// Block (workgroup) size of the reduction tree.
pub const BLOCK: usize = 256;

/// The in-block tree: `a[t] = op(a[t], a[t + s])`, `s = BLOCK/2 .. 1`.
#[inline]
fn block_tree(a: &mut [f32], op: impl Fn(f32, f32) -> f32) -> f32 {
    let mut s = BLOCK / 2;
    while s > 0 {
        for t in 0..s {
            a[t] = op(a[t], a[t + s]);
        }
        s /= 2;
    }
    a[0]
}

/// Reduce `value(0) .. value(n-1)` with `op` (identity `id`) in the tree
/// order of the module docs. `n == 0` gives `id`.
pub fn tree_reduce<V, O>(n: usize, id: f32, op: O, value: V) -> f32
where
    V: Fn(usize) -> f32 + Sync,
    O: Fn(f32, f32) -> f32 + Sync + Copy,
{
    if n == 0 {
        return id;
    }
    // groups of blocks, one rayon item per CHUNK particles
    let per = CHUNK / BLOCK;
    let nb = n.div_ceil(BLOCK);
    let groups: Vec<usize> = (0..nb.div_ceil(per)).collect();
    let mut partials: Vec<f32> = map_items(groups, |g| {
        (g * per..((g + 1) * per).min(nb))
            .map(|b| {
                let mut a = [id; BLOCK];
                let start = b * BLOCK;
                for (t, slot) in a.iter_mut().enumerate().take((n - start).min(BLOCK)) {
                    *slot = value(start + t);
                }
                block_tree(&mut a, op)
            })
            .collect::<Vec<f32>>()
    })
    .concat();
    while partials.len() > 1 {
        partials = partials
            .chunks(BLOCK)
            .map(|c| {
                let mut a = [id; BLOCK];
                a[..c.len()].copy_from_slice(c);
                block_tree(&mut a, op)
            })
            .collect();
    }
    partials[0]
}

/// Tree sum of a slice.
pub fn tree_sum(x: &[f32]) -> f32 {
    tree_reduce(x.len(), 0.0, |a, b| a + b, |i| x[i])
}

/// Tree maximum of a slice (NaNs are skipped by `f32::max`; `-inf` for an
/// empty slice or all NaN).
pub fn tree_max(x: &[f32]) -> f32 {
    tree_reduce(x.len(), f32::NEG_INFINITY, f32::max, |i| x[i])
}

/// `m` sums at once: `fill(start, len, rows)` writes, for the block of
/// particles `start .. start + len`, value `r` of particle `start + t` into
/// `rows[r * BLOCK + t]` (the rest of each row is zero on entry). Each row is
/// reduced by the block tree, then row `r` of every block by
/// [`tree_reduce`]. Returns the `m` totals.
pub fn tree_sum_many<F>(n: usize, m: usize, fill: F) -> Vec<f32>
where
    F: Fn(usize, usize, &mut [f32]) + Sync,
{
    if n == 0 {
        return vec![0.0; m];
    }
    let per = CHUNK / BLOCK;
    let nb = n.div_ceil(BLOCK);
    let groups: Vec<usize> = (0..nb.div_ceil(per)).collect();
    let partials: Vec<Vec<f32>> = map_items(groups, |g| {
        let mut rows = vec![0.0f32; m * BLOCK];
        (g * per..((g + 1) * per).min(nb))
            .map(|b| {
                rows.fill(0.0);
                let start = b * BLOCK;
                fill(start, (n - start).min(BLOCK), &mut rows);
                rows.chunks_mut(BLOCK)
                    .map(|row| block_tree(row, |a, b| a + b))
                    .collect::<Vec<f32>>()
            })
            .collect::<Vec<Vec<f32>>>()
    })
    .concat();
    (0..m)
        .map(|r| tree_reduce(partials.len(), 0.0, |a, b| a + b, |b| partials[b][r]))
        .collect()
}

/// Effective sample size, eq. (70), `(sum w)^2 / sum w^2` with tree sums;
/// 0 when there is no finite positive mass.
pub fn ess(w: &[f32]) -> f32 {
    let s = tree_sum_many(w.len(), 2, |start, len, rows| {
        for t in 0..len {
            let x = w[start + t];
            rows[t] = x;
            rows[BLOCK + t] = x * x;
        }
    });
    let e = s[0] * s[0] / s[1];
    if s[1] > 0.0 && e.is_finite() {
        e
    } else {
        0.0
    }
}

/// Index of the largest weight (the lowest index among equals; NaNs never
/// win), 0 for an empty slice. Chunk maxima combined in chunk order.
pub fn argmax(w: &[f32]) -> usize {
    let best = map_items(w.chunks(CHUNK).enumerate().collect(), |(k, c)| {
        let mut bi = 0;
        let mut bv = f32::NEG_INFINITY;
        for (j, &x) in c.iter().enumerate() {
            if x > bv {
                bv = x;
                bi = j;
            }
        }
        (bv, k * CHUNK + bi)
    });
    let mut out = (f32::NEG_INFINITY, 0usize);
    for b in best {
        if b.0 > out.0 {
            out = b;
        }
    }
    out.1
}

/// Weighted moments of a population (see [`weighted_moments`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    /// Total weight.
    pub sum_w: f32,
    /// Weighted mean state; the quaternion is the normalised weighted sum of
    /// the sign-aligned quaternions.
    pub mean: State,
    /// Covariance of the error `e = [v - v_mean, p - p_mean, theta, (b_g -
    /// mean, b_a - mean)]` (`n_err x n_err`, row-major), with the body-frame
    /// attitude error `theta = 2 vec(q_mean^-1 (x) q_i)` (sign-aligned; the
    /// small-angle rotation vector of Estimate's `cov_nav`).
    pub cov: Vec<f32>,
    /// `n_err` (9 or 15).
    pub n_err: usize,
}

/// `q_a^-1 (x) q_b` for unit quaternions (f32, scalar first).
#[inline]
pub fn quat_conj_mul(a: &[f32; 4], b: &[f32; 4]) -> [f32; 4] {
    [
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3],
        a[0] * b[1] - a[1] * b[0] - a[2] * b[3] + a[3] * b[2],
        a[0] * b[2] + a[1] * b[3] - a[2] * b[0] - a[3] * b[1],
        a[0] * b[3] - a[1] * b[2] + a[2] * b[1] - a[3] * b[0],
    ]
}

/// The error vector of particle state `s` about `mean` (see [`Moments`]).
#[inline]
pub fn error_vector(s: &State, mean: &State, n_err: usize) -> [f32; 15] {
    let mut e = [0.0f32; 15];
    for k in 0..6 {
        e[k] = s[IV + k] - mean[IV + k];
    }
    let qm = [mean[IQ], mean[IQ + 1], mean[IQ + 2], mean[IQ + 3]];
    let qi = [s[IQ], s[IQ + 1], s[IQ + 2], s[IQ + 3]];
    let d = quat_conj_mul(&qm, &qi);
    let sgn = if d[0] < 0.0 { -2.0 } else { 2.0 };
    e[6] = sgn * d[1];
    e[7] = sgn * d[2];
    e[8] = sgn * d[3];
    if n_err == 15 {
        for k in 0..3 {
            e[9 + k] = s[IBG + k] - mean[IBG + k];
            e[12 + k] = s[IBA + k] - mean[IBA + k];
        }
    }
    e
}

/// The quaternion of a weighted mean state `mean` (the weighted sum of the
/// sign-aligned quaternions) normalised, or set to `q_ref` where its norm
/// is not positive and finite.
pub fn normalize_mean_quaternion(mean: &mut State, q_ref: [f32; 4]) {
    let qn = (mean[IQ] * mean[IQ]
        + mean[IQ + 1] * mean[IQ + 1]
        + mean[IQ + 2] * mean[IQ + 2]
        + mean[IQ + 3] * mean[IQ + 3])
        .sqrt();
    if qn > 0.0 && qn.is_finite() {
        for k in 0..4 {
            mean[IQ + k] /= qn;
        }
    } else {
        mean[IQ..IQ + 4].copy_from_slice(&q_ref);
    }
}

/// Weighted mean and covariance of the population with (not necessarily
/// normalised) weights `w`, quaternions sign-aligned with `q_ref` before
/// averaging. Two passes (mean, then centred second moments), each a fused
/// [`tree_sum_many`]. A zero total weight gives a zero mean and covariance
/// with `sum_w = 0`.
pub fn weighted_moments(p: &Particles, w: &[f32], q_ref: [f32; 4]) -> Moments {
    let model = p.model();
    let nx = model.nx();
    let n_err = model.n_err();
    let n = p.len();
    // pass 1: sum w, sum w x_c (quaternion sign-aligned)
    let s1 = tree_sum_many(n, 1 + nx, |start, len, rows| {
        for t in 0..len {
            let i = start + t;
            let wi = w[i];
            rows[t] = wi;
            let dot = q_ref[0] * p.comp(IQ)[i]
                + q_ref[1] * p.comp(IQ + 1)[i]
                + q_ref[2] * p.comp(IQ + 2)[i]
                + q_ref[3] * p.comp(IQ + 3)[i];
            let sg = if dot < 0.0 { -1.0 } else { 1.0 };
            for c in 0..nx {
                let v = p.comp(c)[i];
                let v = if (IQ..IQ + 4).contains(&c) { sg * v } else { v };
                rows[(1 + c) * BLOCK + t] = wi * v;
            }
        }
    });
    let sum_w = s1[0];
    let mut mean = [0.0f32; 16];
    if !(sum_w > 0.0 && sum_w.is_finite()) {
        mean[IQ] = 1.0;
        return Moments {
            sum_w: 0.0,
            mean,
            cov: vec![0.0; n_err * n_err],
            n_err,
        };
    }
    for c in 0..nx {
        mean[c] = s1[1 + c] / sum_w;
    }
    normalize_mean_quaternion(&mut mean, q_ref);
    // pass 2: centred second moments, upper triangle a <= b
    let m = n_err * (n_err + 1) / 2;
    let s2 = tree_sum_many(n, m, |start, len, rows| {
        // error vectors of the block, component-major, then each product
        // row over the block at once (the same products as particle by
        // particle: `(w e_a) e_b`)
        let mut we = [[0.0f32; BLOCK]; 15];
        let mut eb = [[0.0f32; BLOCK]; 15];
        for t in 0..len {
            let i = start + t;
            let e = error_vector(&p.get(i), &mean, n_err);
            let wi = w[i];
            for a in 0..n_err {
                we[a][t] = wi * e[a];
                eb[a][t] = e[a];
            }
        }
        let mut r = 0;
        for a in 0..n_err {
            for b in a..n_err {
                let row = &mut rows[r * BLOCK..r * BLOCK + len];
                for t in 0..len {
                    row[t] = we[a][t] * eb[b][t];
                }
                r += 1;
            }
        }
    });
    let mut cov = vec![0.0f32; n_err * n_err];
    let mut r = 0;
    for a in 0..n_err {
        for b in a..n_err {
            let v = s2[r] / sum_w;
            cov[a * n_err + b] = v;
            cov[b * n_err + a] = v;
            r += 1;
        }
    }
    Moments {
        sum_w,
        mean,
        cov,
        n_err,
    }
}
