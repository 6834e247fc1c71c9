//! The CPU reference path: f32 twins of the GPU compute shaders, one file and
//! one function per stage, named like the shader
//! (`shaders/propagate.wgsl` <-> [`propagate::propagate`]).
//!
//! Every stage processes particle `i` on its own, from Philox counters
//! `(particle = i, step = k, stream = s)` ([`crate::backend::streams`]), in
//! the order a GPU thread computes it; rayon splits the population into
//! fixed chunks of [`CHUNK`] particles, so the result does not depend on the
//! number of threads. Reductions ([`estimate`]) sum pairwise over blocks of
//! [`estimate::BLOCK`] in a fixed tree, block partials again by the same
//! tree, so they too are bit-identical for any thread count.
//!
//! | stage | file | what |
//! |---|---|---|
//! | store | [`store`] | structure-of-arrays population, 10- or 16-state |
//! | propagate | [`propagate`] | a batch of IMU samples per particle, process noise |
//! | rbpf_propagate | [`rbpf_propagate`] | the Rao-Blackwellised filter's prediction: attitude drawn, per-particle Kalman prediction |
//! | rbpf_update | [`rbpf_update`] | per-particle Kalman updates (DVL, fix, depth, pseudo-ranges), innovation likelihoods |
//! | kf, kf_store | [`kf`], [`kf_store`] | the per-particle Kalman filter (packed covariance, Joseph update) and its store |
//! | rbpf_kernel | [`rbpf_kernel`] | Liu-West move of the Rao-Blackwellised filter's attitudes and gyro biases |
//! | weight | [`weight`] | log-likelihood of each measurement type, added to the log-weights |
//! | normalize | [`normalize`] | log-weights to normalised weights (max, exp, sum) |
//! | resample | [`resample`] | ancestors by the schemes of (73), from Philox uniforms |
//! | gather | [`gather`] | copy ancestors into the other (ping-pong) store |
//! | jitter | [`jitter`] | regularisation kernel (74) / roughening |
//! | inject | [`inject`] | likelihood draws of a pinned sub-state (75) |
//! | mapr | [`mapr`] | MAPR's partial resampling (SPEC, "MAPR notes") |
//! | estimate | [`estimate`] | tree reductions: sums, max, weighted mean and covariance |
//! | expfix | [`expfix`] | the integer `exp` of the shifted weights (`shaders/shared/expfix.wgsl`) |
//! | reduce | [`reduce`] | the GPU reduction kernels' twins (workgroup tree order) |
//! | scan | [`scan`] | the GPU multi-pass scan's twin |
//! | trig | [`trig`] | straight-line `atan2` and `asin` (the compass weight's, bit for bit the shader's) |

pub mod auxiliary;
pub mod error_moments;
pub mod estimate;
pub mod expfix;
pub mod gather;
pub mod inject;
pub mod jitter;
pub mod kf;
pub mod kf_store;
pub mod mapr;
pub mod normalize;
pub mod propagate;
pub mod rbpf_kernel;
pub mod rbpf_propagate;
pub mod rbpf_update;
pub mod reduce;
pub mod regularize;
pub mod resample;
pub mod residual;
pub mod scan;
pub mod store;
pub mod trig;
pub mod weight;

/// Particles per rayon task. Fixed (not derived from the thread count), so
/// the split of the work never changes the result.
pub const CHUNK: usize = 4096;

/// Apply `f` to every item (chunks of a stage): on the rayon pool when
/// there is more than one, inline otherwise (one chunk gains nothing from
/// the pool and would pay a cross-thread hand-off per call). The work per
/// item is the same either way, so the result is too.
pub fn for_each_item<I, F>(items: Vec<I>, f: F)
where
    I: Send,
    F: Fn(I) + Sync + Send,
{
    use rayon::prelude::*;
    if items.len() > 1 {
        items.into_par_iter().for_each(f);
    } else {
        items.into_iter().for_each(f);
    }
}

/// Map every item to a result, in item order (see [`for_each_item`]).
pub fn map_items<I, R, F>(items: Vec<I>, f: F) -> Vec<R>
where
    I: Send,
    R: Send,
    F: Fn(I) -> R + Sync + Send,
{
    use rayon::prelude::*;
    if items.len() > 1 {
        items.into_par_iter().map(f).collect()
    } else {
        items.into_iter().map(f).collect()
    }
}

/// The Philox key material of one filter: the run seed and the filter index
/// ([`crate::rng::philox_key`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RngKey {
    /// The run's 64-bit seed.
    pub seed: u64,
    /// The filter's index in the run or batch.
    pub filter: u32,
}

impl RngKey {
    /// Four standard normals for `(particle, step, stream)`.
    #[inline]
    pub fn normals4(&self, particle: u32, step: u32, stream: u32) -> [f32; 4] {
        crate::rng::normals4(self.seed, self.filter, particle, step, stream)
    }

    /// Four uniforms in (0, 1) for `(particle, step, stream)`.
    #[inline]
    pub fn uniforms4(&self, particle: u32, step: u32, stream: u32) -> [f32; 4] {
        crate::rng::uniforms4(self.seed, self.filter, particle, step, stream)
    }

    /// Standard normals of particles `first..first + L` for `(step,
    /// stream)`, `K` Box-Muller pairs ([`crate::rng::normals4_lanes`]).
    #[inline(always)]
    pub fn normals4_lanes<const L: usize, const K: usize>(
        &self,
        first: u32,
        step: u32,
        stream: u32,
    ) -> [[f32; L]; 4] {
        crate::rng::normals4_lanes::<L, K>(self.seed, self.filter, first, step, stream)
    }

    /// [`RngKey::normals4_lanes`] for any `L` particle indices.
    #[inline(always)]
    pub fn normals4_at<const L: usize, const K: usize>(
        &self,
        particles: [u32; L],
        step: u32,
        stream: u32,
    ) -> [[f32; L]; 4] {
        crate::rng::normals4_at::<L, K>(self.seed, self.filter, particles, step, stream)
    }

    /// The Philox words of `L` particle indices, word-major
    /// ([`crate::rng::words4_at`]).
    #[inline(always)]
    pub fn words4_at<const L: usize>(
        &self,
        particles: [u32; L],
        step: u32,
        stream: u32,
    ) -> [[u32; L]; 4] {
        crate::rng::words4_at(self.seed, self.filter, particles, step, stream)
    }

    /// The four raw Philox words for `(particle, step, stream)`.
    #[inline]
    pub fn words(&self, particle: u32, step: u32, stream: u32) -> [u32; 4] {
        crate::rng::philox_words(self.seed, self.filter, particle, step, stream)
    }
}
