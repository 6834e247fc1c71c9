//! CPU twin of `shaders/reduce.wgsl`: segmented max and sum reductions in the
//! GPU's tree order, the shifted weights `exp(logw - max)` with their summary
//! (N_eff, eq. (70)), and the weighted mean and covariance of a
//! structure-of-arrays state. Same blocks, same tree, same f32 operations as
//! the shader, so the two agree bit for bit where the operations are
//! correctly rounded (`+`, `*`, `max`) and to a few ulp where they are not
//! (`exp`, `/`).
//!
//! Segments: `segments` independent arrays of `seg_len` elements stored one
//! after another (B filters x N particles). A pass reduces each block of
//! [`REDUCE_BLOCK`] elements with the tree
//! `for s in 128, 64, .., 1 { t[l] = op(t[l], t[l + s]) for l < s }` and
//! writes one partial per block at `seg * blocks + blk`; the passes repeat
//! until one value per segment remains ([`segmented_sum`]).
//!
//! Weights as the GPU sees them: log-weights are classified on their bits,
//! NaN and -inf mean weight zero ([`LOWEST`]), +inf becomes [`HIGHEST`]; a
//! segment whose maximum is either is degenerate and gets weights 1
//! (uniform), as `resampling::normalize_log_weights` gives 1/N.

use rayon::prelude::*;

pub use super::expfix::{exp_nonpositive, EXP_FLOOR};

/// Elements per reduction block (the shader's workgroup size `WG`).
pub const REDUCE_BLOCK: usize = 256;
/// Particles one moments thread sums before the tree (`MOMENT_PER_THREAD`).
pub const MOMENT_PER_THREAD: usize = 8;
/// Particles per moments block (`MOMENT_BLOCK`).
pub const MOMENT_BLOCK: usize = REDUCE_BLOCK * MOMENT_PER_THREAD;
/// Max identity and the mark of a zero weight: the lowest finite f32.
pub const LOWEST: f32 = f32::MIN;
/// The mark of an infinite log-weight: the largest finite f32.
pub const HIGHEST: f32 = f32::MAX;
/// Below this many blocks a pass runs on one thread (rayon's overhead would
/// dominate).
const PAR_MIN_BLOCKS: usize = 16;

/// Blocks of `block` elements covering `len` elements (at least one).
pub fn block_count(len: usize, block: usize) -> usize {
    len.div_ceil(block).max(1)
}

/// A log-weight as the shader classifies it: NaN and -inf -> [`LOWEST`],
/// +inf -> [`HIGHEST`], anything else unchanged.
#[inline]
pub fn sanitize(x: f32) -> f32 {
    let bits = x.to_bits();
    if (bits & 0x7FFF_FFFF) > 0x7F80_0000 || bits == 0xFF80_0000 {
        LOWEST
    } else if bits == 0x7F80_0000 {
        HIGHEST
    } else {
        x
    }
}

/// The shader's max tree over one block; the result in `t[0]`.
#[inline]
pub fn tree_max(t: &mut [f32; REDUCE_BLOCK]) {
    let mut s = REDUCE_BLOCK / 2;
    while s > 0 {
        for l in 0..s {
            t[l] = t[l].max(t[l + s]);
        }
        s >>= 1;
    }
}

/// The shader's sum tree over one block; the result in `t[0]`.
#[inline]
pub fn tree_sum(t: &mut [f32; REDUCE_BLOCK]) {
    let mut s = REDUCE_BLOCK / 2;
    while s > 0 {
        for l in 0..s {
            t[l] += t[l + s];
        }
        s >>= 1;
    }
}

/// One pass: `out[seg * blocks + blk]` = `tree(load(block))`, blocks of
/// [`REDUCE_BLOCK`]; `load(seg, i)` gives element `i < seg_len` of segment
/// `seg`, `identity` fills the rest. `out.len()` is `segments * blocks`.
fn pass(
    seg_len: usize,
    out: &mut [f32],
    identity: f32,
    load: impl Fn(usize, usize) -> f32 + Sync,
    tree: fn(&mut [f32; REDUCE_BLOCK]),
) {
    let blocks = block_count(seg_len, REDUCE_BLOCK);
    let run = |(g, o): (usize, &mut f32)| {
        let (seg, blk) = (g / blocks, g % blocks);
        let mut t = [identity; REDUCE_BLOCK];
        let start = blk * REDUCE_BLOCK;
        for (l, v) in t.iter_mut().enumerate() {
            if start + l < seg_len {
                *v = load(seg, start + l);
            }
        }
        tree(&mut t);
        *o = t[0];
    };
    if out.len() >= PAR_MIN_BLOCKS {
        out.par_iter_mut().enumerate().for_each(run);
    } else {
        out.iter_mut().enumerate().for_each(run);
    }
}

/// One moments pass: like [`pass`] with blocks of [`MOMENT_BLOCK`], thread
/// `l` of block `blk` first summing the terms of `i = blk * MOMENT_BLOCK +
/// r * 256 + l` for `r = 0..MOMENT_PER_THREAD` in order (the shader's
/// loop), then the sum tree over the 256 thread sums. The terms come a row
/// of the block at a time: `row(seg, first, acc, set)` writes (`set`) or
/// adds the terms of particles `first .. first + acc.len()` of segment
/// `seg` into `acc` element by element, over contiguous slices, so the
/// loop vectorises; each thread's sum still takes its terms in the order
/// `r = 0, 1, ..`.
fn moment_pass(
    seg_len: usize,
    out: &mut [f32],
    row: impl Fn(usize, usize, &mut [f32], bool) + Sync,
) {
    let blocks = block_count(seg_len, MOMENT_BLOCK);
    let run = |(g, o): (usize, &mut f32)| {
        let (seg, blk) = (g / blocks, g % blocks);
        let mut t = [0.0f32; REDUCE_BLOCK];
        for r in 0..MOMENT_PER_THREAD {
            let base = blk * MOMENT_BLOCK + r * REDUCE_BLOCK;
            if base >= seg_len {
                break;
            }
            let valid = (seg_len - base).min(REDUCE_BLOCK);
            row(seg, base, &mut t[..valid], r == 0);
        }
        tree_sum(&mut t);
        *o = t[0];
    };
    if out.len() >= PAR_MIN_BLOCKS {
        out.par_iter_mut().enumerate().for_each(run);
    } else {
        out.iter_mut().enumerate().for_each(run);
    }
}

/// `acc[k] = term(k)` (`set`) or `acc[k] += term(k)`, for a moments row.
#[inline(always)]
fn put(acc: &mut [f32], set: bool, term: impl Fn(usize) -> f32) {
    if set {
        for (k, a) in acc.iter_mut().enumerate() {
            *a = term(k);
        }
    } else {
        for (k, a) in acc.iter_mut().enumerate() {
            *a += term(k);
        }
    }
}

/// Partials of one pass: `segments * block_count(seg_len, REDUCE_BLOCK)`.
fn partials(seg_len: usize, segments: usize) -> Vec<f32> {
    vec![0.0; segments * block_count(seg_len, REDUCE_BLOCK)]
}

/// One max pass over sanitised values (shader `reduce_max`).
pub fn reduce_max(src: &[f32], seg_len: usize, segments: usize) -> Vec<f32> {
    let mut out = partials(seg_len, segments);
    pass(
        seg_len,
        &mut out,
        LOWEST,
        |s, i| sanitize(src[s * seg_len + i]),
        tree_max,
    );
    out
}

/// One sum pass (shader `reduce_sum`).
pub fn reduce_sum(src: &[f32], seg_len: usize, segments: usize) -> Vec<f32> {
    let mut out = partials(seg_len, segments);
    pass(
        seg_len,
        &mut out,
        0.0,
        |s, i| src[s * seg_len + i],
        tree_sum,
    );
    out
}

/// One sum-of-squares pass (shader `reduce_sum_sq`).
pub fn reduce_sum_sq(src: &[f32], seg_len: usize, segments: usize) -> Vec<f32> {
    let mut out = partials(seg_len, segments);
    pass(
        seg_len,
        &mut out,
        0.0,
        |s, i| {
            let x = src[s * seg_len + i];
            x * x
        },
        tree_sum,
    );
    out
}

/// Repeats `next` passes over the partials of `first` until one value per
/// segment remains (the host loop of the GPU reduction).
fn collapse(
    cur: Vec<f32>,
    seg_len: usize,
    segments: usize,
    next: fn(&[f32], usize, usize) -> Vec<f32>,
) -> Vec<f32> {
    collapse_partials(cur, block_count(seg_len, REDUCE_BLOCK), segments, next)
}

/// [`collapse`] from `len` partials per segment.
fn collapse_partials(
    mut cur: Vec<f32>,
    mut len: usize,
    segments: usize,
    next: fn(&[f32], usize, usize) -> Vec<f32>,
) -> Vec<f32> {
    while len > 1 {
        cur = next(&cur, len, segments);
        len = block_count(len, REDUCE_BLOCK);
    }
    cur
}

/// Maximum of each segment's sanitised values, [`LOWEST`] for none.
pub fn segmented_max(src: &[f32], seg_len: usize, segments: usize) -> Vec<f32> {
    collapse(
        reduce_max(src, seg_len, segments),
        seg_len,
        segments,
        reduce_max,
    )
}

/// Sum of each segment in the GPU's tree order.
pub fn segmented_sum(src: &[f32], seg_len: usize, segments: usize) -> Vec<f32> {
    collapse(
        reduce_sum(src, seg_len, segments),
        seg_len,
        segments,
        reduce_sum,
    )
}

/// Sum of squares of each segment in the GPU's tree order.
pub fn segmented_sum_sq(src: &[f32], seg_len: usize, segments: usize) -> Vec<f32> {
    collapse(
        reduce_sum_sq(src, seg_len, segments),
        seg_len,
        segments,
        reduce_sum,
    )
}

/// Shifted weights (shader `exp_weights`): `w = exp_nonpositive(logw - m)`
/// with `m` the segment's maximum, 0 for a zero weight, 1 everywhere in a
/// degenerate segment (`m` is [`LOWEST`] or [`HIGHEST`]).
pub fn exp_weights(logw: &[f32], maxima: &[f32], seg_len: usize) -> Vec<f32> {
    logw.par_iter()
        .enumerate()
        .map(|(g, &l)| {
            let m = maxima[g / seg_len.max(1)];
            let l = sanitize(l);
            if m > LOWEST && m < HIGHEST {
                if l > LOWEST {
                    exp_nonpositive(l - m)
                } else {
                    0.0
                }
            } else {
                1.0
            }
        })
        .collect()
}

/// Per-segment weight summary (shader `weight_stats`): `[max, sum, sum_sq,
/// n_eff]` with `n_eff = sum^2 / sum_sq`, eq. (70), 0 when `sum_sq` is 0.
pub fn weight_stats(maxima: &[f32], sums: &[f32], sums_sq: &[f32]) -> Vec<[f32; 4]> {
    maxima
        .iter()
        .zip(sums)
        .zip(sums_sq)
        .map(|((&m, &s), &q)| [m, s, q, if q > 0.0 { (s * s) / q } else { 0.0 }])
        .collect()
}

/// The whole weight chain of the GPU (max, shifted weights, sums, summary)
/// for log-weights of `segments` filters of `seg_len` particles: returns the
/// shifted weights and one `[max, sum, sum_sq, n_eff]` per segment.
pub fn normalize_segments(
    logw: &[f32],
    seg_len: usize,
    segments: usize,
) -> (Vec<f32>, Vec<[f32; 4]>) {
    let maxima = segmented_max(logw, seg_len, segments);
    let w = exp_weights(logw, &maxima, seg_len);
    let sums = segmented_sum(&w, seg_len, segments);
    let sums_sq = segmented_sum_sq(&w, seg_len, segments);
    let stats = weight_stats(&maxima, &sums, &sums_sq);
    (w, stats)
}

/// First pass of the weighted mean (shader `moments_mean`): for each
/// component `c`, block sums of `w * x_c` at `(c * segments + seg) * blocks
/// + blk`, blocks of [`MOMENT_BLOCK`] summed as [`moment_pass`] does.
/// `rows[c][seg * seg_len + i]` is component `c` of particle `i` of
/// segment `seg` (one row per component, each `segments * seg_len` long).
pub fn moments_mean(w: &[f32], rows: &[&[f32]], seg_len: usize, segments: usize) -> Vec<f32> {
    let blocks = block_count(seg_len, MOMENT_BLOCK);
    let mut out = vec![0.0; rows.len() * segments * blocks];
    for (x, chunk) in rows.iter().zip(out.chunks_mut(segments * blocks)) {
        moment_pass(seg_len, chunk, |s, first, acc, set| {
            let at = s * seg_len + first;
            let (w, x) = (&w[at..at + acc.len()], &x[at..at + acc.len()]);
            put(acc, set, |k| w[k] * x[k]);
        });
    }
    out
}

/// First pass of the weighted covariance about `means` (shader
/// `moments_cov`): for each pair `c <= e` (row-major upper triangle, pair
/// index `q`), block sums of `(w * (x_c - m_c)) * (x_e - m_e)` at
/// `(q * segments + seg) * blocks + blk` (`moment_pass` blocks);
/// `means[c * segments + seg]`, `rows` as in [`moments_mean`].
pub fn moments_cov(
    w: &[f32],
    rows: &[&[f32]],
    means: &[f32],
    seg_len: usize,
    segments: usize,
) -> Vec<f32> {
    let components = rows.len();
    let blocks = block_count(seg_len, MOMENT_BLOCK);
    let pairs = components * (components + 1) / 2;
    let mut out = vec![0.0; pairs * segments * blocks];
    let mut chunks = out.chunks_mut(segments * blocks);
    for c in 0..components {
        for e in c..components {
            let Some(chunk) = chunks.next() else {
                return out;
            };
            let (xc, xe) = (rows[c], rows[e]);
            let (mc, me) = (&means[c * segments..], &means[e * segments..]);
            moment_pass(seg_len, chunk, |s, first, acc, set| {
                let at = s * seg_len + first;
                let len = acc.len();
                let (w, xc, xe) = (&w[at..at + len], &xc[at..at + len], &xe[at..at + len]);
                let (mc, me) = (mc[s], me[s]);
                put(acc, set, |k| (w[k] * (xc[k] - mc)) * (xe[k] - me));
            });
        }
    }
    out
}

/// Channel sums over weight sums (shader `moments_finalize`):
/// `out[k] = sums[k] / wsum[k % segments]`.
pub fn moments_finalize(sums: &[f32], wsum: &[f32]) -> Vec<f32> {
    let segments = wsum.len().max(1);
    sums.iter()
        .enumerate()
        .map(|(k, &s)| s / wsum[k % segments])
        .collect()
}

/// The rows of a flat state (`components` rows of `stride` values).
fn flat_rows(state: &[f32], stride: usize, components: usize) -> Vec<&[f32]> {
    (0..components)
        .map(|c| &state[c * stride..(c + 1) * stride])
        .collect()
}

/// The means of [`weighted_moments`] alone, over component rows (see
/// [`moments_mean`]): `[c * segments + seg]`.
pub fn weighted_means_rows(w: &[f32], wsum: &[f32], rows: &[&[f32]], seg_len: usize) -> Vec<f32> {
    let segments = wsum.len();
    let blocks = block_count(seg_len, MOMENT_BLOCK);
    let first = moments_mean(w, rows, seg_len, segments);
    let sums = collapse_partials(first, blocks, rows.len() * segments, reduce_sum);
    moments_finalize(&sums, wsum)
}

/// The means of [`weighted_moments`] alone: `[c * segments + seg]`.
pub fn weighted_means(
    w: &[f32],
    wsum: &[f32],
    state: &[f32],
    seg_len: usize,
    components: usize,
) -> Vec<f32> {
    let rows = flat_rows(state, seg_len * wsum.len(), components);
    weighted_means_rows(w, wsum, &rows, seg_len)
}

/// The weighted mean position offset (m, NED) of one population as the GPU
/// reads it back at an estimate: [`segmented_sum`] of the weights, then
/// [`weighted_means`] of the three position rows `positions` (`3 N`,
/// north, east, down). `None` when it is not finite (all weights zero).
pub fn position_mean(w: &[f32], positions: &[f32]) -> Option<[f32; 3]> {
    let n = w.len();
    let wsum = segmented_sum(w, n, 1);
    let m = weighted_means(w, &wsum, positions, n, 3);
    let d = [m[0], m[1], m[2]];
    d.iter().all(|x| x.is_finite()).then_some(d)
}

/// [`weighted_moments`] over component rows (see [`moments_mean`]).
pub fn weighted_moments_rows(
    w: &[f32],
    wsum: &[f32],
    rows: &[&[f32]],
    seg_len: usize,
) -> (Vec<f32>, Vec<f32>) {
    let means = weighted_means_rows(w, wsum, rows, seg_len);
    let cov = weighted_cov_rows(w, wsum, rows, &means, seg_len);
    (means, cov)
}

/// The covariance of [`weighted_moments`] alone, about given `means`
/// (`[c * segments + seg]`), over component rows (see [`moments_cov`]):
/// the upper triangle `[q * segments + seg]`.
pub fn weighted_cov_rows(
    w: &[f32],
    wsum: &[f32],
    rows: &[&[f32]],
    means: &[f32],
    seg_len: usize,
) -> Vec<f32> {
    let segments = wsum.len();
    let blocks = block_count(seg_len, MOMENT_BLOCK);
    let first = moments_cov(w, rows, means, seg_len, segments);
    let components = rows.len();
    let pairs = components * (components + 1) / 2;
    let sums = collapse_partials(first, blocks, pairs * segments, reduce_sum);
    moments_finalize(&sums, wsum)
}

/// Weighted mean and covariance of the state of each segment, in the GPU's
/// order: means `[c * segments + seg]` (units of the components) and the
/// upper triangle of the covariance `[q * segments + seg]` (pairs `c <= e`
/// row-major; units squared). `w` are the shifted weights and `wsum` their
/// segment sums ([`normalize_segments`]); `state` holds `components` rows of
/// `segments * seg_len` values.
pub fn weighted_moments(
    w: &[f32],
    wsum: &[f32],
    state: &[f32],
    seg_len: usize,
    components: usize,
) -> (Vec<f32>, Vec<f32>) {
    let rows = flat_rows(state, seg_len * wsum.len(), components);
    weighted_moments_rows(w, wsum, &rows, seg_len)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_sums_and_maxima_match_exact_cases() {
        // Integers below 2^24 add exactly in any order.
        let x: Vec<f32> = (0..70_000).map(|i| (i % 97) as f32).collect();
        let exact: f64 = x.iter().map(|&v| f64::from(v)).sum();
        assert_eq!(segmented_sum(&x, x.len(), 1), vec![exact as f32]);
        let seg = segmented_sum(&x, 7_000, 10);
        for (s, chunk) in seg.iter().zip(x.chunks(7_000)) {
            assert_eq!(*s as f64, chunk.iter().map(|&v| f64::from(v)).sum::<f64>());
        }
        let mut y = x.clone();
        y[12_345] = 500.0;
        y[50] = f32::NAN;
        assert_eq!(segmented_max(&y, y.len(), 1), vec![500.0]);
        assert_eq!(
            segmented_max(&[f32::NEG_INFINITY, f32::NAN], 2, 1),
            vec![LOWEST]
        );
    }

    #[test]
    fn weight_summary_of_a_known_set() {
        // logw = ln(1), ln(2), ln(4), -inf: shifted weights 1/4, 1/2, 1, 0.
        let logw = [0.0, 2f32.ln(), 4f32.ln(), f32::NEG_INFINITY];
        let (w, stats) = normalize_segments(&logw, 4, 1);
        for (got, want) in w.iter().zip([0.25, 0.5, 1.0, 0.0]) {
            assert!((got - want).abs() < 1e-6, "{w:?}");
        }
        let [m, s, q, n_eff] = stats[0];
        assert!((m - 4f32.ln()).abs() < 1e-7);
        assert!((s - 1.75).abs() < 1e-6 && (q - 1.3125).abs() < 1e-6);
        assert!((n_eff - 1.75 * 1.75 / 1.3125).abs() < 1e-5);
        // A degenerate segment gets uniform weights and N_eff = N.
        let (w, stats) = normalize_segments(&[f32::NAN; 3], 3, 1);
        assert_eq!(w, vec![1.0; 3]);
        assert_eq!(stats[0][3], 3.0);
    }

    #[test]
    fn moments_of_two_point_masses() {
        // Segment 0: x = 1 (w 1) and x = 3 (w 3): mean 2.5, var 0.75.
        // Segment 1: x = -2, -2: mean -2, var 0. Two components, x1 = 2 x0.
        let n = 2;
        let w = [1.0, 3.0, 1.0, 1.0];
        let x0 = [1.0, 3.0, -2.0, -2.0];
        let state: Vec<f32> = x0
            .iter()
            .copied()
            .chain(x0.iter().map(|v| 2.0 * v))
            .collect();
        let wsum = segmented_sum(&w, n, 2);
        let (means, cov) = weighted_moments(&w, &wsum, &state, n, 2);
        assert_eq!(means, vec![2.5, -2.0, 5.0, -4.0]);
        // pairs (0,0), (0,1), (1,1), each for segments 0 and 1.
        assert_eq!(cov, vec![0.75, 0.0, 1.5, 0.0, 3.0, 0.0]);
    }
}
