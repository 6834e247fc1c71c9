//! CPU twin of `shaders/scan.wgsl`: the segmented multi-pass inclusive
//! prefix sum (the CDF `D_w` of (73)) in the GPU's order of operations.
//!
//! Level pass [`scan_block`]: each block of [`SCAN_BLOCK`] = 256 threads x
//! [`SCAN_PER_THREAD`] elements of a segment is scanned as the workgroup
//! does it: thread `t` scans its 4 elements sequentially (`a_k`), the 256
//! thread totals are scanned by Hillis-Steele (`I_t`, exclusive `E_t =
//! I_{t-1}`), and element `k` of thread `t` becomes `min(E_t + a_k, I_t)`;
//! the block total `I_255` goes to the next level. [`scan_add`] offsets block
//! `j` by the upper level's inclusive values: `min(O_j + v, J_j)` with
//! `O_j = J_{j-1}` (0 for the first block). For non-negative inputs the
//! result never decreases (the shader file gives the argument), so no
//! resampling search meets a CDF that steps down at a block boundary, and
//! the GPU and this twin give the same bits (only `+` and `min`, both
//! correctly rounded).
//!
//! The sequential `resampling::inclusive_scan` is the reference both are
//! compared with (about 1e-6 relative).

use rayon::prelude::*;

/// Threads per scan workgroup (`WG` in layout.wgsl).
pub const SCAN_THREADS: usize = 256;
/// Elements one thread scans sequentially (`SCAN_PER_THREAD`).
pub const SCAN_PER_THREAD: usize = 4;
/// Elements per scan block (`SCAN_BLOCK`).
pub const SCAN_BLOCK: usize = SCAN_THREADS * SCAN_PER_THREAD;

/// Blocks of [`SCAN_BLOCK`] per segment of `seg_len` elements (at least 1).
pub fn scan_blocks(seg_len: usize) -> usize {
    seg_len.div_ceil(SCAN_BLOCK).max(1)
}

/// Scans one block (`x`, at most [`SCAN_BLOCK`] elements, the rest zero)
/// into `out` (same length) and returns the block total `I_255`. A short
/// block is scanned padded with zeros, the values the shader's threads read
/// past the end.
fn block(x: &[f32], out: &mut [f32]) -> f32 {
    let whole = (
        <&[f32; SCAN_BLOCK]>::try_from(x),
        <&mut [f32; SCAN_BLOCK]>::try_from(&mut *out),
    );
    if let (Ok(x), Ok(out)) = whole {
        return scan_whole(x, out);
    }
    let mut padded = [0.0f32; SCAN_BLOCK];
    padded[..x.len()].copy_from_slice(x);
    let mut scanned = [0.0f32; SCAN_BLOCK];
    let total = scan_whole(&padded, &mut scanned);
    out.copy_from_slice(&scanned[..out.len()]);
    total
}

/// [`full_block`], compiled for AVX2 where the CPU has it.
#[inline]
fn scan_whole(x: &[f32; SCAN_BLOCK], out: &mut [f32; SCAN_BLOCK]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { full_block_avx2(x, out) };
    }
    full_block(x, out)
}

/// [`full_block`] compiled for AVX2 (the same operations, eight threads'
/// values per instruction).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn full_block_avx2(x: &[f32; SCAN_BLOCK], out: &mut [f32; SCAN_BLOCK]) -> f32 {
    full_block(x, out)
}

/// The inclusive Hillis-Steele scan of the 256 thread totals, as the
/// workgroup runs it: at offset `o = 1, 2, 4, ...`, every thread `t >= o`
/// adds the value thread `t - o` held before the step.
#[inline(always)]
fn hillis_steele(v: &mut [f32; SCAN_THREADS]) {
    let mut o = 1;
    while o < SCAN_THREADS {
        let old = *v;
        for t in o..SCAN_THREADS {
            v[t] += old[t - o];
        }
        o <<= 1;
    }
}

/// [`block`] of a whole block: the same additions and `min`s, thread
/// totals and partial sums kept word-major (`a[k][t]`) so that each step
/// runs over all 256 threads at once.
#[inline(always)]
fn full_block(x: &[f32; SCAN_BLOCK], out: &mut [f32; SCAN_BLOCK]) -> f32 {
    // the four partial sums below are written out for four elements a thread
    const _: () = assert!(SCAN_PER_THREAD == 4);
    let mut a = [[0.0f32; SCAN_THREADS]; SCAN_PER_THREAD];
    for (t, c) in x.chunks_exact(SCAN_PER_THREAD).enumerate() {
        a[0][t] = c[0];
        a[1][t] = a[0][t] + c[1];
        a[2][t] = a[1][t] + c[2];
        a[3][t] = a[2][t] + c[3];
    }
    let mut v = a[SCAN_PER_THREAD - 1];
    hillis_steele(&mut v);
    for (t, y) in out.chunks_exact_mut(SCAN_PER_THREAD).enumerate() {
        let e = if t > 0 { v[t - 1] } else { 0.0 };
        for (k, yk) in y.iter_mut().enumerate() {
            *yk = (e + a[k][t]).min(v[t]);
        }
    }
    v[SCAN_THREADS - 1]
}

/// Level pass (shader `scan_block`): scans each block of each segment of
/// `src` into `dst` (same length, `segments * seg_len`) and returns the
/// block totals, `segments * scan_blocks(seg_len)` of them, segment-major.
pub fn scan_block(src: &[f32], dst: &mut [f32], seg_len: usize, segments: usize) -> Vec<f32> {
    let blocks = scan_blocks(seg_len);
    let mut totals = vec![0.0f32; segments * blocks];
    if seg_len == 0 {
        return totals;
    }
    dst.par_chunks_mut(seg_len)
        .zip(src.par_chunks(seg_len))
        .zip(totals.par_chunks_mut(blocks))
        .for_each(|((d, s), t)| {
            d.par_chunks_mut(SCAN_BLOCK)
                .zip(s.par_chunks(SCAN_BLOCK))
                .zip(t.par_iter_mut())
                .for_each(|((d, s), t)| *t = block(s, d));
        });
    totals
}

/// Offset pass (shader `scan_add`): block `j` of each segment of `dst`
/// becomes `min(O_j + v, J_j)`, `J = up` (the scanned block totals of this
/// level, `scan_blocks(seg_len)` per segment) and `O_j = J_{j-1}`, 0 for
/// `j = 0`.
pub fn scan_add(up: &[f32], dst: &mut [f32], seg_len: usize) {
    let blocks = scan_blocks(seg_len);
    if seg_len == 0 {
        return;
    }
    dst.par_chunks_mut(seg_len)
        .zip(up.par_chunks(blocks))
        .for_each(|(d, j)| {
            d.par_chunks_mut(SCAN_BLOCK)
                .enumerate()
                .for_each(|(b, chunk)| {
                    let offset = if b > 0 { j[b - 1] } else { 0.0 };
                    let clip = j[b];
                    for y in chunk {
                        *y = (offset + *y).min(clip);
                    }
                });
        });
}

/// The whole multi-pass scan, as the GPU dispatches it: `scan_block` level
/// by level until a level has one block per segment, then `scan_add` back
/// down. `cdf` receives the inclusive prefix sum of each segment of `w`.
/// Returns the number of levels.
pub fn segmented_scan(w: &[f32], cdf: &mut [f32], seg_len: usize, segments: usize) -> usize {
    let mut levels: Vec<(usize, Vec<f32>)> = Vec::new();
    let mut totals = scan_block(w, cdf, seg_len, segments);
    let mut len = scan_blocks(seg_len);
    while len > 1 {
        let mut scanned = vec![0.0f32; totals.len()];
        let next = scan_block(&totals, &mut scanned, len, segments);
        levels.push((len, scanned));
        totals = next;
        len = scan_blocks(len);
    }
    // Back down: each level's scanned totals offset the level below.
    for i in (1..levels.len()).rev() {
        let (lower, upper) = levels.split_at_mut(i);
        let (below_len, below) = &mut lower[i - 1];
        scan_add(&upper[0].1, below, *below_len);
    }
    if let Some((_, up)) = levels.first() {
        scan_add(up, cdf, seg_len);
    }
    levels.len() + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shader's block scan written thread by thread, as the module docs
    /// give it (any length up to a block, zeros past the end; the thread
    /// totals' Hillis-Steele step shared): the reference [`block`] is
    /// checked against.
    fn reference_block(x: &[f32], out: &mut [f32]) -> f32 {
        let mut a = [[0.0f32; SCAN_PER_THREAD]; SCAN_THREADS];
        let mut v = [0.0f32; SCAN_THREADS];
        for (t, (at, vt)) in a.iter_mut().zip(v.iter_mut()).enumerate() {
            let mut acc = 0.0f32;
            for (k, ak) in at.iter_mut().enumerate() {
                let x = x.get(t * SCAN_PER_THREAD + k).copied().unwrap_or(0.0);
                acc = if k == 0 { x } else { acc + x };
                *ak = acc;
            }
            *vt = acc;
        }
        hillis_steele(&mut v);
        for (j, y) in out.iter_mut().enumerate() {
            let (t, k) = (j / SCAN_PER_THREAD, j % SCAN_PER_THREAD);
            let e = if t > 0 { v[t - 1] } else { 0.0 };
            *y = (e + a[t][k]).min(v[t]);
        }
        v[SCAN_THREADS - 1]
    }

    /// The block scan (word-major, AVX2 where the CPU has it, short blocks
    /// padded) gives the bits of the thread-by-thread reference, over whole
    /// and short blocks of uneven weights with zeros, subnormals and values
    /// that round.
    #[test]
    fn the_block_scan_is_the_thread_by_thread_loop_bit_for_bit() {
        let mut h = 0x9e37_79b9u32;
        for case in 0..200 {
            let len = [SCAN_BLOCK, 1, 3, 999, SCAN_BLOCK - 1][case % 5];
            let x: Vec<f32> = (0..len)
                .map(|i| {
                    h ^= h << 13;
                    h ^= h >> 17;
                    h ^= h << 5;
                    match (h >> 28, case % 3) {
                        (0, _) => 0.0,
                        (1, 0) => f32::from_bits(h >> 12), // subnormal
                        _ => (h >> 8) as f32 * 1e-3 * 0.1f32.powi((i % 7) as i32),
                    }
                })
                .collect();
            let (mut fast, mut general) = (vec![0.0; len], vec![0.0; len]);
            let tf = block(&x, &mut fast);
            let tg = reference_block(&x, &mut general);
            assert_eq!(tf.to_bits(), tg.to_bits(), "case {case}: block total");
            for (j, (f, g)) in fast.iter().zip(&general).enumerate() {
                assert_eq!(f.to_bits(), g.to_bits(), "case {case}, element {j}");
            }
        }
    }

    #[test]
    fn integer_weights_scan_exactly_across_levels() {
        // Small integers add exactly, so the tree order cannot change them.
        for (n, b) in [
            (1, 1),
            (5, 3),
            (1024, 2),
            (1025, 1),
            (5000, 2),
            (1_100_000, 1),
        ] {
            let w: Vec<f32> = (0..n * b).map(|i| (i % 3) as f32).collect();
            let mut cdf = vec![0.0; w.len()];
            segmented_scan(&w, &mut cdf, n, b);
            for (s, seg) in cdf.chunks(n).enumerate() {
                let mut acc = 0.0f64;
                for (i, &c) in seg.iter().enumerate() {
                    acc += f64::from(w[s * n + i]);
                    assert_eq!(f64::from(c), acc, "n {n} segment {s} element {i}");
                }
            }
        }
    }

    #[test]
    fn uneven_weights_scan_monotone_and_close_to_sequential() {
        // Weights spanning 12 decades, 3 levels at this N.
        let n = 1_300_000;
        let w: Vec<f32> = (0..n)
            .map(|i| {
                let h = (i as u32).wrapping_mul(2_654_435_761);
                10f32.powf((h >> 8) as f32 / (1u32 << 24) as f32 * 12.0 - 12.0)
            })
            .collect();
        let mut cdf = vec![0.0; n];
        assert_eq!(segmented_scan(&w, &mut cdf, n, 1), 3);
        assert!(cdf.windows(2).all(|p| p[1] >= p[0]), "the scan steps down");
        let mut acc = 0.0f64;
        for (i, (&c, &x)) in cdf.iter().zip(&w).enumerate() {
            acc += f64::from(x);
            assert!(
                (f64::from(c) - acc).abs() <= 2e-6 * acc,
                "element {i}: {c} vs {acc}"
            );
        }
    }
}
