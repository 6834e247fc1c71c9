//! One-shot GPU operations: upload the inputs, plan, record one command
//! buffer, submit, read the result back (one submission, one round trip
//! each). For equivalence tests, benches and tools, not for a filter loop,
//! which keeps its plans and its state on the device.

use super::context::GpuContext;
use super::error_moments::ErrorMoments;
use super::kernels::{KernelId, Kernels, Step};
use super::layout::{Dims, ImuStep, KernelParams, RngParams, SegmentKeys};
use super::propagate::Propagate;
use super::reduce::{Moments, ReduceOp, Reduction, WeightChain};
use super::resample::{Gather, Resample, ResampleStage, ALWAYS};
use super::scan::Scan;
use super::weight::Weight;
use crate::backend::cpu::weight::WeightInput;
use crate::particles::resampling::ResamplingScheme;
use crate::{Error, Result};

/// The context and kernels every one-shot call runs on.
#[derive(Debug, Clone, Copy)]
pub struct GpuOps<'a> {
    /// The context.
    pub ctx: &'a GpuContext,
    /// Its kernels.
    pub k: &'a Kernels,
}

fn count(len: usize, what: &str) -> Result<u32> {
    u32::try_from(len).map_err(|_| Error::param(what, format!("{len} elements; at most 2^32 - 1")))
}

fn segments_of(len: usize, n: u32) -> Result<u32> {
    if n == 0 || !len.is_multiple_of(n as usize) {
        return Err(Error::param(
            "particles",
            format!("{len} values are not whole segments of {n}"),
        ));
    }
    count(len / n as usize, "segments")
}

impl<'a> GpuOps<'a> {
    /// The shared context and kernels.
    pub fn shared() -> Result<GpuOps<'static>> {
        let (ctx, k) = Kernels::shared()?;
        Ok(GpuOps { ctx, k })
    }

    /// Philox words of counters `(i, step, stream)`, `i in 0..n`, under
    /// `philox_key(seed, filter_base)` (shader `philox_words`).
    pub fn philox_words(&self, rng: RngParams, stream: u32, n: u32) -> Result<Vec<[u32; 4]>> {
        self.philox(KernelId::PhiloxWords, rng, stream, n)
    }

    /// `rng::normals4` of the same counters, as f32 bits (shader
    /// `philox_normals`).
    pub fn philox_normals(&self, rng: RngParams, stream: u32, n: u32) -> Result<Vec<[f32; 4]>> {
        let words = self.philox(KernelId::PhiloxNormals, rng, stream, n)?;
        Ok(words.into_iter().map(|w| w.map(f32::from_bits)).collect())
    }

    fn philox(&self, id: KernelId, rng: RngParams, stream: u32, n: u32) -> Result<Vec<[u32; 4]>> {
        let out = self.ctx.storage("philox words", 4 * u64::from(n))?;
        let params = KernelParams {
            rng,
            stream,
            ..KernelParams::with_dims(Dims::elementwise(n, 1)?)
        };
        let step = Step::new(self.ctx, self.k, id, params, &[&out])?;
        let mut rec = self.ctx.recorder();
        step.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit_and_read(rec, &out, 0, u64::from(n))
    }

    /// Segmented reduction of `x` (segments of `n`), one value per segment.
    pub fn reduce(&self, op: ReduceOp, x: &[f32], n: u32) -> Result<Vec<f32>> {
        let segments = segments_of(x.len(), n)?;
        let input = self.ctx.storage_from("reduce input", x)?;
        let plan = Reduction::new(self.ctx, self.k, op, &input, n, segments)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        let result = plan.result_or(&input);
        self.ctx
            .submit_and_read(rec, result, 0, u64::from(segments))
    }

    /// The weight chain of log-weights `logw` (segments of `n`): shifted
    /// weights and `[max, sum, sum_sq, n_eff]` per segment.
    pub fn weights(&self, logw: &[f32], n: u32) -> Result<(Vec<f32>, Vec<[f32; 4]>)> {
        let segments = segments_of(logw.len(), n)?;
        let input = self.ctx.storage_from("log-weights", logw)?;
        let chain = WeightChain::new(self.ctx, self.k, &input, n, segments)?;
        let mut rec = self.ctx.recorder();
        chain.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        let w = self.ctx.read(chain.weights(), 0, logw.len() as u64)?;
        let stats = self.ctx.read(chain.stats(), 0, u64::from(segments))?;
        Ok((w, stats))
    }

    /// Weighted means and covariance upper triangles of `state`
    /// (`components` rows of `w.len()`), segments of `n`, with segment
    /// weight sums `wsum`.
    pub fn moments(
        &self,
        w: &[f32],
        wsum: &[f32],
        state: &[f32],
        n: u32,
        components: u32,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let segments = segments_of(w.len(), n)?;
        if state.len() != w.len() * components as usize || wsum.len() != segments as usize {
            return Err(Error::param(
                "state",
                "state or weight sums of the wrong length",
            ));
        }
        let wb = self.ctx.storage_from("weights", w)?;
        let sb = self.ctx.storage_from("weight sums", wsum)?;
        let xb = self.ctx.storage_from("state", state)?;
        let plan = Moments::new(self.ctx, self.k, &wb, &sb, &xb, n, segments, components)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        let pairs = components * (components + 1) / 2;
        let means = self
            .ctx
            .read(plan.means(), 0, u64::from(components * segments))?;
        let cov = self.ctx.read(plan.cov(), 0, u64::from(pairs * segments))?;
        Ok((means, cov))
    }

    /// The error-space moments of `state` (`nx` rows of `w.len()`),
    /// segments of `n`, with segment weight sums `wsum` and reference
    /// particles `reference` (one per segment): the aligned rows' means
    /// (`nx * segments`) and the error covariance's upper triangles
    /// (`pairs * segments`), `gpu::error_moments::ErrorMoments`.
    pub fn error_moments(
        &self,
        w: &[f32],
        wsum: &[f32],
        state: &[f32],
        reference: &[u32],
        (n, nx): (u32, u32),
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let segments = segments_of(w.len(), n)?;
        if state.len() != w.len() * nx as usize
            || wsum.len() != segments as usize
            || reference.len() != segments as usize
        {
            return Err(Error::param(
                "state",
                "state, weight sums or references of the wrong length",
            ));
        }
        let wb = self.ctx.storage_from("weights", w)?;
        let sb = self.ctx.storage_from("weight sums", wsum)?;
        let xb = self.ctx.storage_from("state", state)?;
        let plan = ErrorMoments::new(self.ctx, self.k, &wb, &sb, &xb, n, segments, nx)?;
        self.ctx.write(plan.reference(), 0, reference)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        let (m, pairs) = plan.words();
        let means = self.ctx.read(plan.means(), 0, u64::from(m * segments))?;
        let cov = self.ctx.read(plan.cov(), 0, u64::from(pairs * segments))?;
        Ok((means, cov))
    }

    /// Segmented inclusive scan of `w` (segments of `n`).
    pub fn scan(&self, w: &[f32], n: u32) -> Result<Vec<f32>> {
        let segments = segments_of(w.len(), n)?;
        let input = self.ctx.storage_from("scan input", w)?;
        let cdf = self.ctx.storage("cdf", w.len() as u64)?;
        let plan = Scan::new(self.ctx, self.k, &input, &cdf, n, segments)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit_and_read(rec, &cdf, 0, w.len() as u64)
    }

    /// Ancestors of every slot of every segment of `source` (the CDF; for
    /// Metropolis the weights), local indices.
    #[allow(clippy::too_many_arguments)]
    pub fn resample(
        &self,
        scheme: ResamplingScheme,
        source: &[f32],
        n: u32,
        rng: RngParams,
        stream: u32,
        n_iter: u32,
    ) -> Result<Vec<u32>> {
        let segments = segments_of(source.len(), n)?;
        let src = self.ctx.storage_from("resample source", source)?;
        let anc = self.ctx.storage("ancestors", source.len() as u64)?;
        // Zero stats: N_eff 0, so every filter resamples.
        let stats = self.ctx.storage("stats", 4 * u64::from(segments))?;
        let keys = SegmentKeys::filters(rng.seed(), rng.filter_base);
        let mut plan = Resample::new(
            self.ctx, self.k, scheme, &src, &stats, &anc, n, segments, keys, stream, n_iter, ALWAYS,
        )?;
        plan.set_step(self.ctx, rng.step)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit_and_read(rec, &anc, 0, source.len() as u64)
    }

    /// Ancestors of every slot of every segment of the weights `w`
    /// (segments of `n`, non-negative) by the whole stage
    /// ([`ResampleStage`]: the weights' scan, then the scheme's kernels;
    /// residual included), local indices; Metropolis runs `n_iter`
    /// iterations.
    pub fn resample_weights(
        &self,
        scheme: ResamplingScheme,
        w: &[f32],
        n: u32,
        rng: RngParams,
        stream: u32,
        n_iter: u32,
    ) -> Result<Vec<u32>> {
        let segments = segments_of(w.len(), n)?;
        let wb = self.ctx.storage_from("weights", w)?;
        let cdf = self.ctx.storage("cdf", w.len() as u64)?;
        let anc = self.ctx.storage("ancestors", w.len() as u64)?;
        // Zero stats: N_eff 0, so every filter resamples.
        let stats = self.ctx.storage("stats", 4 * u64::from(segments))?;
        let keys = SegmentKeys::filters(rng.seed(), rng.filter_base);
        let mut plan = ResampleStage::new(
            self.ctx, self.k, scheme, n_iter, &wb, &cdf, &stats, &anc, n, segments, keys, stream,
            ALWAYS,
        )?;
        plan.set_step(self.ctx, rng.step)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit_and_read(rec, &anc, 0, w.len() as u64)
    }

    /// The gather of `state` (`components` rows of `ancestors.len()`) by
    /// local `ancestors` (segments of `n`).
    pub fn gather(
        &self,
        ancestors: &[u32],
        state: &[f32],
        n: u32,
        components: u32,
    ) -> Result<Vec<f32>> {
        let segments = segments_of(ancestors.len(), n)?;
        let anc = self.ctx.storage_from("ancestors", ancestors)?;
        let a = self.ctx.storage_from("state a", state)?;
        let b = self.ctx.storage("state b", state.len() as u64)?;
        let plan = Gather::new(self.ctx, self.k, &anc, &a, &b, n, segments, components)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec, true)?;
        self.ctx.submit_and_read(rec, &b, 0, state.len() as u64)
    }

    /// `state` (`components` rows of `segments * n`) through `steps` (one
    /// batch for all filters, or one per filter when `per_filter`), filters
    /// keyed `(seed, filter_base + b)`, gravity `g`, with process noise.
    #[allow(clippy::too_many_arguments)]
    pub fn propagate(
        &self,
        state: &[f32],
        n: u32,
        components: u32,
        steps: &[ImuStep],
        per_filter: bool,
        seed: u64,
        filter_base: u32,
        g: f32,
    ) -> Result<Vec<f32>> {
        let total = count(state.len() / components.max(1) as usize, "particles")?;
        let segments = segments_of(total as usize, n)?;
        let per = if per_filter {
            steps.len() / segments as usize
        } else {
            steps.len()
        };
        let buf = self.ctx.storage_from("state", state)?;
        let plan = Propagate::new(
            self.ctx,
            self.k,
            &buf,
            n,
            segments,
            components,
            SegmentKeys::filters(seed, filter_base),
            count(per, "steps")?,
        )?;
        plan.set_batch(self.ctx, steps, per_filter, g, true)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit_and_read(rec, &buf, 0, state.len() as u64)
    }

    /// `logw` (segments of `n`) plus the log-likelihood of `inputs[b]` for
    /// the particles of segment `b` of `state` (`components` rows of
    /// `logw.len()`), as the weight kernel computes it.
    pub fn weight(
        &self,
        state: &[f32],
        logw: &[f32],
        n: u32,
        components: u32,
        inputs: &[WeightInput],
    ) -> Result<Vec<f32>> {
        let segments = segments_of(logw.len(), n)?;
        if state.len() != logw.len() * components as usize {
            return Err(Error::param("state", "state of the wrong length"));
        }
        let xb = self.ctx.storage_from("state", state)?;
        let lb = self.ctx.storage_from("log-weights", logw)?;
        let mut plan = Weight::new(self.ctx, self.k, &xb, &lb, n, segments)?;
        plan.set(self.ctx, inputs)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit_and_read(rec, &lb, 0, logw.len() as u64)
    }
}
