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
use super::jitter::{apply_kernel, jitter_normals_block, Kernel};
use super::propagate::LANES;
use super::store::Particles;
use super::{map_items, RngKey, CHUNK};
use crate::backend::streams;
use crate::rng::u32_to_unit_f32;
use crate::Result;

/// MAPR's replacement proportion `rho = clamp(1 - ess / n, rho_min, rho_max)`.
pub fn replace_fraction(ess: f32, n: usize, rho_min: f32, rho_max: f32) -> f32 {
    (1.0 - ess / n.max(1) as f32).clamp(rho_min, rho_max)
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

/// The log-weight of each replacement: `ln(sum_{nominated} exp(logw_i) / m)`
/// by log-sum-exp (`-inf` when every nominated log-weight is `-inf`).
pub fn replacement_log_weight(logw: &[f32], nominated: &[u32]) -> f32 {
    let m = nominated.len();
    if m == 0 {
        return f32::NEG_INFINITY;
    }
    let mx = nominated
        .iter()
        .map(|&i| logw[i as usize])
        .fold(f32::NEG_INFINITY, f32::max);
    if mx == f32::NEG_INFINITY {
        return f32::NEG_INFINITY;
    }
    let s: f64 = nominated
        .iter()
        .map(|&i| f64::from(logw[i as usize] - mx).exp())
        .sum();
    mx + (s / m as f64).ln() as f32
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
    let counts: Vec<usize> = map_items(tmp.chunks_mut(CHUNK), |mut c| {
        let mut injected = 0;
        let mut j = 0;
        while j < c.len {
            // a block of LANES slots (the last padded with its last slot):
            // split uniforms and kernel normals drawn for the block at once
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
                    None => apply_kernel(&mut s, &eps[l], mv.kernel),
                }
                c.store(j + l, &s);
            }
            j += m;
        }
        injected
    });
    for (j, &slot) in slots.iter().enumerate() {
        p.set(slot as usize, &tmp.get(j));
        logw[slot as usize] = mv.new_log_weight;
    }
    Ok(counts.iter().sum())
}
