//! Stage `mapr` (twin of `shaders/mapr.wgsl`): the partial resampling of
//! MAPR (Measurement Assisted Partial Resampling) as reconstructed in SPEC
//! ("MAPR notes"; the chapter gives only its outline in 5.3.7, and the rule
//! here is a reconstruction):
//!
//! 1. after weighting, normalise and compute N_eff (70);
//! 2. nominate the `m = round(rho N)` particles with the lowest weights,
//!    `rho = clamp(1 - N_eff / N, rho_min, rho_max)` ([`replace_fraction`],
//!    [`nominate`]; ties broken by index, so the set is unique);
//! 3. replace them: each nominated slot takes a copy of a kept particle
//!    drawn in proportion to the kept weights (the resample stage on the
//!    weights with the nominated set to zero), then, by a per-slot uniform
//!    below `beta`, either draws the sub-state its measurement pins from the
//!    measurement likelihood ([`super::inject`], (75)) or is jittered by the
//!    regularisation kernel ([`super::jitter`], (74), `h_opt` and `D_k` from
//!    the kept particles' weighted covariance);
//! 4. the kept particles keep their weights; the new ones share the mass of
//!    those they replace equally (`ln(sum_nominated w / m)` each, computed in
//!    the log domain so that it never underflows), so the total mass and the
//!    kept particles' relative weights are unchanged ([`replacement_log_weight`]).
//!
//! This stage does step 3's copy, draw and write-back and step 4's weights
//! for a given nomination and ancestors ([`mapr`]).

use super::inject::{inject_particle, Pinned};
use super::jitter::{apply_kernel_columns, jitter_normals_block, Kernel};
use super::propagate::LANES;
use super::reduce::{exp_nonpositive, sanitize, segmented_max, segmented_sum, LOWEST};
use super::store::{ChunkMut, Particles};
use super::{map_items, RngKey, CHUNK};
use crate::backend::streams;
use crate::rng::{ln_positive, u32_to_unit_f32};
use crate::Result;

/// MAPR's replacement proportion `rho = clamp(1 - ess inv_n, rho_min,
/// rho_max)`, `inv_n = 1 / N` in f32 (the shader multiplies by the host's
/// reciprocal; no division on the device).
pub fn replace_fraction(ess: f32, inv_n: f32, rho_min: f32, rho_max: f32) -> f32 {
    (1.0 - ess * inv_n).clamp(rho_min, rho_max)
}

/// The number of replacements `m = round(rho N)` (halves away from zero, as
/// `f32::round`; the shader's `round_half_up`), clamped to `1 ..= N - 1`.
pub fn replacement_count(rho: f32, n: usize) -> usize {
    let x = rho * n as f32;
    let r = x.floor();
    let m = if x - r >= 0.5 { r + 1.0 } else { r };
    (m.max(0.0) as usize).clamp(1, n.max(2) - 1)
}

/// Mark in `mask` (length N) the `m` particles with the lowest log-weights,
/// ties broken by the lower index (NaN sorts lowest); returns their indices
/// in increasing order. `m` is clamped to `0..=N`.
pub fn nominate(logw: &[f32], m: usize, mask: &mut [u8]) -> Vec<u32> {
    let n = logw.len();
    let m = m.min(n);
    mask.fill(0);
    if m == 0 {
        return Vec::new();
    }
    let key = |i: u32| {
        let l = logw[i as usize];
        if l.is_nan() {
            f32::NEG_INFINITY
        } else {
            l
        }
    };
    let mut idx: Vec<u32> = (0..n as u32).collect();
    if m < n {
        idx.select_nth_unstable_by(m - 1, |&a, &b| key(a).total_cmp(&key(b)).then(a.cmp(&b)));
    }
    let mut sel: Vec<u32> = idx[..m].to_vec();
    sel.sort_unstable();
    for &i in &sel {
        mask[i as usize] = 1;
    }
    sel
}

/// The log-weight of each replacement, `ln(sum_{nominated} exp(logw_i) / m)`,
/// in the GPU's order and arithmetic (twin of `mapr.wgsl`'s
/// `nominated_exp` and `replacement_weight`): `mx`, the tree maximum of the
/// nominated log-weights (the others masked to the lowest f32), then the
/// tree sum `s` of `exp_nonpositive(logw_i - mx)` over the nominated, and
/// `mx + (ln_positive(s) - ln_positive(m))`; `-inf` when no nominated
/// log-weight is finite.
pub fn replacement_log_weight(logw: &[f32], nominated: &[u32]) -> f32 {
    let n = logw.len();
    let m = nominated.len();
    if m == 0 {
        return f32::NEG_INFINITY;
    }
    let mut masked = vec![LOWEST; n];
    for &i in nominated {
        masked[i as usize] = logw[i as usize];
    }
    let mx = segmented_max(&masked, n, 1)[0];
    if mx == LOWEST {
        return f32::NEG_INFINITY;
    }
    let mut e = vec![0.0f32; n];
    for &i in nominated {
        e[i as usize] = exp_nonpositive(sanitize(logw[i as usize]) - mx);
    }
    let s = segmented_sum(&e, n, 1)[0];
    mx + (ln_positive(s) - ln_positive(m as f32))
}

/// What one MAPR replacement does.
#[derive(Debug, Clone, Copy)]
pub struct MaprMove<'a> {
    /// The kernel for the kernel draws (from the kept particles).
    pub kernel: &'a Kernel,
    /// The measurement's pinned sub-state, if it pins one.
    pub pin: Option<&'a Pinned>,
    /// Fraction `beta` of the replacements drawn from the measurement.
    pub beta: f32,
    /// Log-weight given to every replacement.
    pub new_log_weight: f32,
}

/// Stage `mapr`: slot `slots[j]` (sorted, the nominated set) becomes a copy
/// of kept particle `ancestors[j]`, then takes a measurement draw if its
/// uniform `(slot, step, streams::SPLIT)` is below `beta` and the measurement
/// pins a sub-state, else a kernel draw; its log-weight becomes
/// `new_log_weight`. Returns how many took a measurement draw. Ancestors
/// must not be nominated (they are drawn from weights that are zero on the
/// nominated set), so the copies read only kept particles.
pub fn mapr(
    p: &mut Particles,
    logw: &mut [f32],
    slots: &[u32],
    ancestors: &[u32],
    mv: &MaprMove<'_>,
    key: &RngKey,
    step: u32,
) -> Result<usize> {
    let mut tmp = Particles::zeros(p.model(), slots.len());
    super::gather::gather(p, ancestors, &mut tmp)?;
    let d = MoveDraw {
        slots,
        mv,
        cols: mv.kernel.columns(),
        key,
        step,
    };
    #[cfg(target_arch = "x86_64")]
    let avx2 = std::arch::is_x86_feature_detected!("avx2");
    let counts: Vec<usize> = map_items(tmp.chunks_mut(CHUNK), |mut c| {
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            // SAFETY: the CPU has AVX2 (checked above).
            return unsafe { move_chunk_avx2(&mut c, &d) };
        }
        move_chunk(&mut c, &d)
    });
    for (j, &slot) in slots.iter().enumerate() {
        p.set(slot as usize, &tmp.get(j));
        logw[slot as usize] = mv.new_log_weight;
    }
    Ok(counts.iter().sum())
}

/// What every chunk of one [`mapr`] call shares.
#[derive(Clone, Copy)]
struct MoveDraw<'a> {
    slots: &'a [u32],
    mv: &'a MaprMove<'a>,
    /// The kernel's [`Kernel::columns`], computed once per call.
    cols: [[f32; 16]; 15],
    key: &'a RngKey,
    step: u32,
}

/// One chunk of [`mapr`]'s moves (the nominated slots' copies), in blocks
/// of [`LANES`] slots (the last padded with its last slot): split uniforms
/// and kernel normals drawn for the block at once. Returns how many took a
/// measurement draw.
#[inline(always)]
fn move_chunk(c: &mut ChunkMut<'_>, d: &MoveDraw<'_>) -> usize {
    let MoveDraw {
        slots,
        mv,
        cols,
        key,
        step,
    } = *d;
    let mut injected = 0;
    let mut j = 0;
    while j < c.len {
        let m = LANES.min(c.len - j);
        let ids: [u32; LANES] = std::array::from_fn(|l| slots[c.start + j + l.min(m - 1)]);
        let split = key.words4_at(ids, step, streams::SPLIT)[0];
        let eps = jitter_normals_block(ids, step, key, mv.kernel.n_err);
        for l in 0..m {
            let slot = ids[l];
            let mut s = c.load(j + l);
            let meas = mv.pin.filter(|_| u32_to_unit_f32(split[l]) < mv.beta);
            match meas {
                Some(pin) => {
                    inject_particle(&mut s, slot, step, key, pin);
                    injected += 1;
                }
                None => apply_kernel_columns(&mut s, &eps[l], mv.kernel, &cols),
            }
            c.store(j + l, &s);
        }
        j += m;
    }
    injected
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
/// [`move_chunk`] compiled for AVX2 (Rust never fuses a multiply and an
/// add, so the bits are those of the baseline build).
unsafe fn move_chunk_avx2(c: &mut ChunkMut<'_>, d: &MoveDraw<'_>) -> usize {
    move_chunk(c, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_count_rounds_halves_up_and_stays_inside_the_population() {
        // 0.5 * 5 = 2.5 rounds to 3 (f32::round), 0.25 * 10 = 2.5 too
        assert_eq!(replacement_count(0.5, 5), 3);
        assert_eq!(replacement_count(0.25, 10), 3);
        assert_eq!(replacement_count(0.3, 10), 3);
        assert_eq!(replacement_count(0.05, 1000), 50);
        // never 0 and never all of them
        assert_eq!(replacement_count(0.0, 1000), 1);
        assert_eq!(replacement_count(1.0, 1000), 999);
        for n in [2usize, 3, 7, 100, 1001] {
            for k in 0..=100 {
                let rho = k as f32 / 100.0;
                let m = replacement_count(rho, n);
                let want = ((rho * n as f32).round() as usize).clamp(1, n - 1);
                assert_eq!(m, want, "rho {rho} n {n}");
            }
        }
    }

    #[test]
    fn the_fraction_follows_n_eff_inside_its_bounds() {
        let inv = 1.0 / 1000.0f32;
        assert_eq!(replace_fraction(1000.0, inv, 0.05, 0.5), 0.05);
        assert_eq!(replace_fraction(1.0, inv, 0.05, 0.5), 0.5);
        assert!((replace_fraction(800.0, inv, 0.05, 0.5) - 0.2).abs() < 1e-6);
    }
}
