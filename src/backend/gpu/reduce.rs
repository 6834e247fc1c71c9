//! Dispatches of `shaders/reduce.wgsl` (twin: `backend/cpu/reduce.rs`):
//! segmented max/sum reductions as chains of passes, the weight chain
//! (maximum, shifted weights, sums, N_eff) and the weighted moments of the
//! state. Each plan binds its buffers once; recording it adds its dispatches
//! to a command buffer, with no host round trip.

use super::context::{GpuBuffer, GpuContext, Recorder};
use super::kernels::{record_all, KernelId, Kernels, Step};
use super::layout::{Dims, KernelParams, MOMENT_BLOCK, WG};
use crate::Result;

/// The reduction operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReduceOp {
    /// Maximum of sanitised values (NaN, -inf -> lowest finite).
    Max,
    /// Sum.
    Sum,
    /// Sum of squares.
    SumSq,
}

/// A multi-pass segmented reduction: pass 1 applies `op` to the input, the
/// later passes combine partials (max for `Max`, sum otherwise) until one
/// value per segment remains, as `cpu::reduce::segmented_*` does.
#[derive(Debug)]
pub struct Reduction {
    steps: Vec<Step>,
    buffers: Vec<GpuBuffer>,
}

impl Reduction {
    /// Plans the reduction of `input` (`segments` segments of `seg_len`).
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        op: ReduceOp,
        input: &GpuBuffer,
        seg_len: u32,
        segments: u32,
    ) -> Result<Reduction> {
        let (first, rest) = match op {
            ReduceOp::Max => (KernelId::ReduceMax, KernelId::ReduceMax),
            ReduceOp::Sum => (KernelId::ReduceSum, KernelId::ReduceSum),
            ReduceOp::SumSq => (KernelId::ReduceSumSq, KernelId::ReduceSum),
        };
        let mut plan = Reduction {
            steps: Vec::new(),
            buffers: Vec::new(),
        };
        plan.push(ctx, k, first, input, seg_len, segments)?;
        plan.collapse(ctx, k, rest, seg_len, segments)?;
        Ok(plan)
    }

    /// Plans sum passes over first-pass partials `input` (`len` partials
    /// per segment) until one value per segment remains; no pass when
    /// `len == 1` (then [`Reduction::result_or`] gives `input`).
    pub fn collapse_sums(
        ctx: &GpuContext,
        k: &Kernels,
        input: &GpuBuffer,
        len: u32,
        segments: u32,
    ) -> Result<Reduction> {
        let mut plan = Reduction {
            steps: Vec::new(),
            buffers: Vec::new(),
        };
        if len > 1 {
            plan.push(ctx, k, KernelId::ReduceSum, input, len, segments)?;
            plan.collapse(ctx, k, KernelId::ReduceSum, len, segments)?;
        }
        Ok(plan)
    }

    fn push(
        &mut self,
        ctx: &GpuContext,
        k: &Kernels,
        id: KernelId,
        input: &GpuBuffer,
        seg_len: u32,
        segments: u32,
    ) -> Result<()> {
        let (step, out) = pass(ctx, k, id, input, seg_len, segments)?;
        self.steps.push(step);
        self.buffers.push(out);
        Ok(())
    }

    /// Adds passes of `id` over the last output while it holds more than one
    /// value per segment (`seg_len` was the length before the last pass).
    fn collapse(
        &mut self,
        ctx: &GpuContext,
        k: &Kernels,
        id: KernelId,
        seg_len: u32,
        segments: u32,
    ) -> Result<()> {
        let mut len = seg_len.div_ceil(WG).max(1);
        while len > 1 {
            let Some(input) = self.buffers.last() else {
                break;
            };
            let (step, out) = pass(ctx, k, id, input, len, segments)?;
            self.steps.push(step);
            self.buffers.push(out);
            len = len.div_ceil(WG).max(1);
        }
        Ok(())
    }

    /// The per-segment results (`segments` values), `None` when the plan
    /// has no pass.
    pub fn result(&self) -> Option<&GpuBuffer> {
        if self.steps.is_empty() {
            None
        } else {
            self.buffers.last()
        }
    }

    /// The per-segment results, or `input` when the plan has no pass.
    pub fn result_or<'a>(&'a self, input: &'a GpuBuffer) -> &'a GpuBuffer {
        self.result().unwrap_or(input)
    }

    /// Passes recorded by [`Reduction::record`].
    pub fn passes(&self) -> usize {
        self.steps.len()
    }

    /// Records the passes.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        record_all(ctx, k, rec, &self.steps)
    }
}

/// One pass of `id` over `input`: its step and its output (one partial per
/// block of `WG`).
fn pass(
    ctx: &GpuContext,
    k: &Kernels,
    id: KernelId,
    input: &GpuBuffer,
    seg_len: u32,
    segments: u32,
) -> Result<(Step, GpuBuffer)> {
    let dims = Dims::blocked(seg_len, segments, WG)?;
    let out = ctx.storage(&format!("{id:?} partials"), u64::from(dims.groups))?;
    let step = Step::new(ctx, k, id, KernelParams::with_dims(dims), &[input, &out])?;
    Ok((step, out))
}

/// The weight chain of one filter step: from log-weights to shifted weights
/// `w = exp(logw - max)` (for the scan and the resampler) and one
/// `WeightStats` per segment `[max, sum, sum_sq, n_eff]`
/// (twin: `cpu::reduce::normalize_segments`).
#[derive(Debug)]
pub struct WeightChain {
    max: Reduction,
    exp: Step,
    sum: Reduction,
    sum_sq: Reduction,
    stats_step: Step,
    weights: GpuBuffer,
    stats: GpuBuffer,
}

impl WeightChain {
    /// Plans the chain for `logw` (`segments` filters of `n` particles).
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        logw: &GpuBuffer,
        n: u32,
        segments: u32,
    ) -> Result<Self> {
        let max = Reduction::new(ctx, k, ReduceOp::Max, logw, n, segments)?;
        let dims = Dims::elementwise(n, segments)?;
        // uniform until the first update normalises them (an estimate may
        // come before any measurement)
        let weights = ctx.storage_from("weights", &vec![1.0 / n.max(1) as f32; dims.len()])?;
        let maxima = max.result_or(logw);
        let exp = Step::new(
            ctx,
            k,
            KernelId::ExpWeights,
            KernelParams::with_dims(dims),
            &[logw, maxima, &weights],
        )?;
        let sum = Reduction::new(ctx, k, ReduceOp::Sum, &weights, n, segments)?;
        let sum_sq = Reduction::new(ctx, k, ReduceOp::SumSq, &weights, n, segments)?;
        let stats = ctx.storage("weight stats", 4 * u64::from(segments))?;
        let per_segment = Dims::elementwise(1, segments)?;
        let stats_step = Step::new(
            ctx,
            k,
            KernelId::WeightStats,
            KernelParams::with_dims(per_segment),
            &[
                maxima,
                sum.result_or(&weights),
                sum_sq.result_or(&weights),
                &stats,
            ],
        )?;
        Ok(WeightChain {
            max,
            exp,
            sum,
            sum_sq,
            stats_step,
            weights,
            stats,
        })
    }

    /// Shifted weights, `segments * n`.
    pub fn weights(&self) -> &GpuBuffer {
        &self.weights
    }

    /// Weight sums, one per segment.
    pub fn sums(&self) -> &GpuBuffer {
        self.sum.result_or(&self.weights)
    }

    /// `WeightStats` of each segment, four f32 each.
    pub fn stats(&self) -> &GpuBuffer {
        &self.stats
    }

    /// Records the chain.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.max.record(ctx, k, rec)?;
        self.exp.record(ctx, k, rec)?;
        self.sum.record(ctx, k, rec)?;
        self.sum_sq.record(ctx, k, rec)?;
        self.stats_step.record(ctx, k, rec)
    }
}

/// Channels one moments workgroup reduces together (`GROUP` in reduce.wgsl).
pub const MOMENT_GROUP: u32 = 8;

/// The first moments pass's grid: every block of `dims` once per group of
/// [`MOMENT_GROUP`] of the `channels` (one tree per workgroup).
fn channel_groups(dims: Dims, channels: u32) -> Result<Dims> {
    let groups = dims
        .groups
        .checked_mul(channels.div_ceil(MOMENT_GROUP).max(1))
        .ok_or_else(|| crate::Error::param("particles", "too many moment workgroups"))?;
    Ok(Dims { groups, ..dims })
}

/// One chain of the moments: a first pass of `kernel` writing per-block
/// partial sums of `channels` channels (its inputs, then the partials
/// buffer, bound in that order), their collapse, and the division by the
/// segments' weight sums (`moments_finalize`) into `out`, `channels *
/// segments`.
#[derive(Debug)]
struct ChannelSums {
    first: Step,
    sums: Reduction,
    last: Step,
    _partials: GpuBuffer,
    out: GpuBuffer,
}

impl ChannelSums {
    #[allow(clippy::too_many_arguments)]
    fn new(
        ctx: &GpuContext,
        k: &Kernels,
        (kernel, label): (KernelId, &str),
        inputs: &[&GpuBuffer],
        wsum: &GpuBuffer,
        (n, segments): (u32, u32),
        components: u32,
        channels: u32,
    ) -> Result<ChannelSums> {
        let dims = Dims::blocked(n, segments, MOMENT_BLOCK)?;
        let stride = n * segments;
        let partials = ctx.storage(
            &format!("{label} partials"),
            u64::from(dims.groups) * u64::from(channels),
        )?;
        let mut bind: Vec<&GpuBuffer> = inputs.to_vec();
        bind.push(&partials);
        let first = Step::new(
            ctx,
            k,
            kernel,
            KernelParams {
                components,
                stride,
                ..KernelParams::with_dims(channel_groups(dims, channels)?)
            },
            &bind,
        )?;
        let sums = Reduction::collapse_sums(ctx, k, &partials, dims.blocks, channels * segments)?;
        let out = ctx.storage(label, u64::from(channels * segments))?;
        let last = Step::new(
            ctx,
            k,
            KernelId::MomentsFinalize,
            KernelParams {
                components: channels,
                stride,
                ..KernelParams::with_dims(Dims::elementwise(channels, segments)?)
            },
            &[sums.result_or(&partials), wsum, &out],
        )?;
        Ok(ChannelSums {
            first,
            sums,
            last,
            _partials: partials,
            out,
        })
    }

    fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.first.record(ctx, k, rec)?;
        self.sums.record(ctx, k, rec)?;
        self.last.record(ctx, k, rec)
    }
}

/// Weighted means of the rows of a structure-of-arrays buffer (twin:
/// `cpu::reduce::weighted_means_rows`): means at `c * segments + b`.
#[derive(Debug)]
pub struct WeightedMeans(ChannelSums);

impl WeightedMeans {
    /// Plans the means of `rows` (`components` rows of `segments * n`)
    /// under `weights` with segment sums `wsum`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        weights: &GpuBuffer,
        wsum: &GpuBuffer,
        rows: &GpuBuffer,
        n: u32,
        segments: u32,
        components: u32,
    ) -> Result<WeightedMeans> {
        Ok(WeightedMeans(ChannelSums::new(
            ctx,
            k,
            (KernelId::MomentsMean, "means"),
            &[weights, rows],
            wsum,
            (n, segments),
            components,
            components,
        )?))
    }

    /// Means, `components * segments`.
    pub fn means(&self) -> &GpuBuffer {
        &self.0.out
    }

    /// Records the passes.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.0.record(ctx, k, rec)
    }
}

/// Weighted covariance of the rows of a structure-of-arrays buffer about
/// given means (twin: `cpu::reduce::weighted_cov_rows`): the upper
/// triangle at `q * segments + b`.
#[derive(Debug)]
pub struct Covariance(ChannelSums);

impl Covariance {
    /// Plans the covariance of `rows` (`components` rows of `segments *
    /// n`) about `means` (`c * segments + b`) under `weights` with segment
    /// sums `wsum`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        weights: &GpuBuffer,
        wsum: &GpuBuffer,
        rows: &GpuBuffer,
        means: &GpuBuffer,
        n: u32,
        segments: u32,
        components: u32,
    ) -> Result<Covariance> {
        Ok(Covariance(ChannelSums::new(
            ctx,
            k,
            (KernelId::MomentsCov, "covariance"),
            &[weights, rows, means],
            wsum,
            (n, segments),
            components,
            components * (components + 1) / 2,
        )?))
    }

    /// Covariance upper triangles, `pairs * segments`.
    pub fn cov(&self) -> &GpuBuffer {
        &self.0.out
    }

    /// Records the passes.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.0.record(ctx, k, rec)
    }
}

/// Weighted mean and covariance of a structure-of-arrays state (twin:
/// `cpu::reduce::weighted_moments`): means at `c * segments + b`, the upper
/// triangle of the covariance at `q * segments + b`.
#[derive(Debug)]
pub struct Moments {
    mean: WeightedMeans,
    cov: Covariance,
}

impl Moments {
    /// Plans the moments of `state` (`components` rows of `segments * n`)
    /// under `weights` with segment sums `wsum`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        weights: &GpuBuffer,
        wsum: &GpuBuffer,
        state: &GpuBuffer,
        n: u32,
        segments: u32,
        components: u32,
    ) -> Result<Moments> {
        let mean = WeightedMeans::new(ctx, k, weights, wsum, state, n, segments, components)?;
        let cov = Covariance::new(
            ctx,
            k,
            weights,
            wsum,
            state,
            mean.means(),
            n,
            segments,
            components,
        )?;
        Ok(Moments { mean, cov })
    }

    /// Means, `components * segments`.
    pub fn means(&self) -> &GpuBuffer {
        self.mean.means()
    }

    /// Covariance upper triangles, `pairs * segments`.
    pub fn cov(&self) -> &GpuBuffer {
        self.cov.cov()
    }

    /// Records the mean and covariance passes.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.mean.record(ctx, k, rec)?;
        self.cov.record(ctx, k, rec)
    }
}
