//! Every compute pipeline, compiled once per context, and [`Step`]: one
//! kernel bound to its buffers and its parameter uniform, ready to record.
//!
//! Binding 0 of every kernel is its [`KernelParams`] uniform; the rest are
//! the storage buffers the entry point uses, numbered as in its WGSL file.

use std::sync::OnceLock;

use super::context::{Access, Bindings, GpuBuffer, GpuContext, Kernel, Recorder};
use super::layout::KernelParams;
use super::shaders::kernel_source;
use crate::{Error, Result};

/// One kernel entry point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum KernelId {
    /// `philox_test.wgsl::philox_words`.
    PhiloxWords,
    /// `philox_test.wgsl::philox_normals`.
    PhiloxNormals,
    /// `propagate.wgsl::propagate`.
    Propagate,
    /// `reduce.wgsl::reduce_max`.
    ReduceMax,
    /// `reduce.wgsl::reduce_sum`.
    ReduceSum,
    /// `reduce.wgsl::reduce_sum_sq`.
    ReduceSumSq,
    /// `reduce.wgsl::exp_weights`.
    ExpWeights,
    /// `reduce.wgsl::weight_stats`.
    WeightStats,
    /// `reduce.wgsl::moments_mean`.
    MomentsMean,
    /// `reduce.wgsl::moments_finalize`.
    MomentsFinalize,
    /// `reduce.wgsl::moments_cov`.
    MomentsCov,
    /// `scan.wgsl::scan_block`.
    ScanBlock,
    /// `scan.wgsl::scan_add`.
    ScanAdd,
    /// `resample.wgsl::systematic`.
    Systematic,
    /// `resample.wgsl::stratified`.
    Stratified,
    /// `resample.wgsl::multinomial`.
    Multinomial,
    /// `resample.wgsl::metropolis`.
    Metropolis,
    /// `resample.wgsl::gather`.
    Gather,
    /// `resample.wgsl::reset_weights`.
    ResetWeights,
    /// `weight.wgsl::weight_dvl`.
    WeightDvl,
    /// `weight.wgsl::weight_compass`.
    WeightCompass,
    /// `weight.wgsl::weight_fix`.
    WeightFix,
    /// `weight.wgsl::weight_depth`.
    WeightDepth,
    /// `weight.wgsl::weight_pseudorange`.
    WeightPseudorange,
    /// `normalize.wgsl::normalize_weights`.
    NormalizeWeights,
    /// `normalize.wgsl::decide`.
    Decide,
    /// `normalize.wgsl::after_resample`.
    AfterResample,
    /// `jitter.wgsl::jitter`.
    Jitter,
    /// `jitter.wgsl::shift_positions`.
    ShiftPositions,
    /// `resample.wgsl::partial_resample`.
    PartialResample,
    /// `regularize.wgsl::kernel_from_moments`.
    KernelFromMoments,
    /// `mapr.wgsl::replacement_count`.
    ReplacementCount,
    /// `mapr.wgsl::nominate_histogram`.
    NominateHistogram,
    /// `mapr.wgsl::nominate_digit`.
    NominateDigit,
    /// `mapr.wgsl::nominate_ties`.
    NominateTies,
    /// `mapr.wgsl::nominate_mark`.
    NominateMark,
    /// `mapr.wgsl::nominate_compact`.
    NominateCompact,
    /// `mapr.wgsl::nominated_exp`.
    NominatedExp,
    /// `mapr.wgsl::replacement_weight`.
    ReplacementWeight,
    /// `mapr.wgsl::mapr_move`.
    MaprMove,
    /// `inject.wgsl::mcl_inject`.
    MclInject,
    /// `residual.wgsl::residual_counts`.
    ResidualCounts,
    /// `residual.wgsl::residual_draw`.
    ResidualDraw,
    /// `rbpf_propagate.wgsl::rbpf_propagate`.
    RbpfPropagate,
    /// `rbpf_update.wgsl::rbpf_update`.
    RbpfUpdate,
    /// `rbpf_update.wgsl::rbpf_update_pseudoranges`.
    RbpfUpdatePseudoranges,
    /// `rbpf_kernel.wgsl::rbpf_kernel`.
    RbpfKernel,
    /// `auxiliary.wgsl::look_ahead`.
    LookAhead,
    /// `auxiliary.wgsl::first_stage_decide`.
    FirstStageDecide,
    /// `auxiliary.wgsl::second_stage`.
    SecondStage,
    /// `auxiliary.wgsl::keep_proposal`.
    KeepProposal,
    /// `auxiliary.wgsl::merge_first_stage`.
    MergeFirstStage,
    /// `error_moments.wgsl::align_quaternions`.
    AlignQuaternions,
    /// `error_moments.wgsl::error_rows`.
    ErrorRows,
}

use Access::{Read as R, ReadWrite as W, Uniform as U};

impl KernelId {
    /// Every kernel, in [`Kernels`] order.
    pub const ALL: [KernelId; 54] = [
        KernelId::PhiloxWords,
        KernelId::PhiloxNormals,
        KernelId::Propagate,
        KernelId::ReduceMax,
        KernelId::ReduceSum,
        KernelId::ReduceSumSq,
        KernelId::ExpWeights,
        KernelId::WeightStats,
        KernelId::MomentsMean,
        KernelId::MomentsFinalize,
        KernelId::MomentsCov,
        KernelId::ScanBlock,
        KernelId::ScanAdd,
        KernelId::Systematic,
        KernelId::Stratified,
        KernelId::Multinomial,
        KernelId::Metropolis,
        KernelId::Gather,
        KernelId::ResetWeights,
        KernelId::WeightDvl,
        KernelId::WeightCompass,
        KernelId::WeightFix,
        KernelId::WeightDepth,
        KernelId::WeightPseudorange,
        KernelId::NormalizeWeights,
        KernelId::Decide,
        KernelId::AfterResample,
        KernelId::Jitter,
        KernelId::ShiftPositions,
        KernelId::PartialResample,
        KernelId::KernelFromMoments,
        KernelId::ReplacementCount,
        KernelId::NominateHistogram,
        KernelId::NominateDigit,
        KernelId::NominateTies,
        KernelId::NominateMark,
        KernelId::NominateCompact,
        KernelId::NominatedExp,
        KernelId::ReplacementWeight,
        KernelId::MaprMove,
        KernelId::MclInject,
        KernelId::ResidualCounts,
        KernelId::ResidualDraw,
        KernelId::RbpfPropagate,
        KernelId::RbpfUpdate,
        KernelId::RbpfUpdatePseudoranges,
        KernelId::RbpfKernel,
        KernelId::LookAhead,
        KernelId::FirstStageDecide,
        KernelId::SecondStage,
        KernelId::KeepProposal,
        KernelId::MergeFirstStage,
        KernelId::AlignQuaternions,
        KernelId::ErrorRows,
    ];

    /// (shader file, entry point, bindings after the params uniform).
    fn spec(self) -> (&'static str, &'static str, &'static [(u32, Access)]) {
        match self {
            KernelId::PhiloxWords => ("philox_test", "philox_words", &[(1, W)]),
            KernelId::PhiloxNormals => ("philox_test", "philox_normals", &[(1, W)]),
            KernelId::Propagate => ("propagate", "propagate", &[(1, R), (2, W), (3, U)]),
            KernelId::ReduceMax => ("reduce", "reduce_max", &[(1, R), (4, W)]),
            KernelId::ReduceSum => ("reduce", "reduce_sum", &[(1, R), (4, W)]),
            KernelId::ReduceSumSq => ("reduce", "reduce_sum_sq", &[(1, R), (4, W)]),
            KernelId::ExpWeights => ("reduce", "exp_weights", &[(1, R), (2, R), (4, W)]),
            KernelId::WeightStats => ("reduce", "weight_stats", &[(1, R), (2, R), (3, R), (4, W)]),
            KernelId::MomentsMean => ("reduce", "moments_mean", &[(1, R), (2, R), (4, W)]),
            KernelId::MomentsFinalize => ("reduce", "moments_finalize", &[(1, R), (2, R), (4, W)]),
            KernelId::MomentsCov => ("reduce", "moments_cov", &[(1, R), (2, R), (3, R), (4, W)]),
            KernelId::ScanBlock => ("scan", "scan_block", &[(1, R), (2, W), (3, W)]),
            KernelId::ScanAdd => ("scan", "scan_add", &[(2, W), (4, R)]),
            KernelId::Systematic => ("resample", "systematic", &[(1, R), (6, R), (2, W)]),
            KernelId::Stratified => ("resample", "stratified", &[(1, R), (6, R), (2, W)]),
            KernelId::Multinomial => ("resample", "multinomial", &[(1, R), (6, R), (2, W)]),
            KernelId::Metropolis => ("resample", "metropolis", &[(1, R), (6, R), (2, W)]),
            KernelId::Gather => ("resample", "gather", &[(3, R), (4, R), (5, W)]),
            KernelId::ResetWeights => ("resample", "reset_weights", &[(6, R), (7, W)]),
            KernelId::WeightDvl => ("weight", "weight_dvl", &[(1, R), (2, R), (3, W)]),
            KernelId::WeightCompass => ("weight", "weight_compass", &[(1, R), (2, R), (3, W)]),
            KernelId::WeightFix => ("weight", "weight_fix", &[(1, R), (2, R), (3, W)]),
            KernelId::WeightDepth => ("weight", "weight_depth", &[(1, R), (2, R), (3, W)]),
            KernelId::WeightPseudorange => {
                ("weight", "weight_pseudorange", &[(1, R), (2, R), (3, W)])
            }
            KernelId::NormalizeWeights => {
                ("normalize", "normalize_weights", &[(1, R), (2, W), (3, W)])
            }
            KernelId::Decide => ("normalize", "decide", &[(1, R), (4, W), (5, W)]),
            KernelId::AfterResample => ("normalize", "after_resample", &[(2, W), (3, W), (4, W)]),
            KernelId::Jitter => ("jitter", "jitter", &[(1, R), (2, W), (3, R)]),
            KernelId::ShiftPositions => ("jitter", "shift_positions", &[(2, W), (4, R)]),
            KernelId::PartialResample => {
                ("resample", "partial_resample", &[(1, R), (8, R), (2, W)])
            }
            KernelId::KernelFromMoments => (
                "regularize",
                "kernel_from_moments",
                &[(1, R), (2, R), (3, R), (4, R), (5, W)],
            ),
            KernelId::ReplacementCount => {
                ("mapr", "replacement_count", &[(3, W), (10, R), (16, W)])
            }
            KernelId::NominateHistogram => {
                ("mapr", "nominate_histogram", &[(1, W), (3, W), (4, W)])
            }
            KernelId::NominateDigit => ("mapr", "nominate_digit", &[(3, W), (4, W)]),
            KernelId::NominateTies => ("mapr", "nominate_ties", &[(1, W), (3, W), (5, W)]),
            KernelId::NominateMark => (
                "mapr",
                "nominate_mark",
                &[(1, W), (2, R), (3, W), (5, W), (6, R), (7, W), (8, W)],
            ),
            KernelId::NominateCompact => ("mapr", "nominate_compact", &[(5, W), (6, R), (9, W)]),
            KernelId::NominatedExp => ("mapr", "nominated_exp", &[(1, W), (5, W), (8, W), (11, R)]),
            KernelId::ReplacementWeight => {
                ("mapr", "replacement_weight", &[(3, W), (11, R), (12, R)])
            }
            KernelId::MaprMove => (
                "mapr",
                "mapr_move",
                &[(1, W), (3, W), (9, W), (14, W), (15, R), (16, W), (17, W)],
            ),
            KernelId::MclInject => ("inject", "mcl_inject", &[(1, R), (2, W), (3, R), (5, W)]),
            KernelId::ResidualCounts => (
                "residual",
                "residual_counts",
                &[(1, R), (2, R), (5, R), (7, R), (3, W)],
            ),
            KernelId::ResidualDraw => (
                "residual",
                "residual_draw",
                &[(2, R), (4, R), (5, R), (7, R), (6, W)],
            ),
            KernelId::RbpfPropagate => (
                "rbpf_propagate",
                "rbpf_propagate",
                &[(1, R), (2, W), (3, U), (4, W)],
            ),
            KernelId::RbpfUpdate => (
                "rbpf_update",
                "rbpf_update",
                &[(1, R), (2, W), (3, W), (4, W), (5, W)],
            ),
            KernelId::RbpfUpdatePseudoranges => (
                "rbpf_update",
                "rbpf_update_pseudoranges",
                &[(2, W), (3, W), (4, W), (5, W), (6, R)],
            ),
            KernelId::RbpfKernel => ("rbpf_kernel", "rbpf_kernel", &[(1, R), (2, W)]),
            KernelId::LookAhead => ("auxiliary", "look_ahead", &[(2, R), (3, R), (4, W)]),
            KernelId::FirstStageDecide => (
                "auxiliary",
                "first_stage_decide",
                &[(1, R), (5, W), (6, W), (7, W)],
            ),
            KernelId::SecondStage => (
                "auxiliary",
                "second_stage",
                &[(3, R), (4, W), (6, W), (8, R), (9, R), (10, R)],
            ),
            KernelId::KeepProposal => ("auxiliary", "keep_proposal", &[(6, W), (11, R), (12, W)]),
            KernelId::MergeFirstStage => {
                ("auxiliary", "merge_first_stage", &[(5, W), (6, W), (7, W)])
            }
            KernelId::AlignQuaternions => (
                "error_moments",
                "align_quaternions",
                &[(1, R), (2, R), (4, W)],
            ),
            KernelId::ErrorRows => (
                "error_moments",
                "error_rows",
                &[(1, R), (2, R), (3, R), (4, W)],
            ),
        }
    }

    fn index(self) -> usize {
        KernelId::ALL
            .iter()
            .position(|&k| k == self)
            .unwrap_or_default()
    }
}

/// All pipelines of one context.
#[derive(Debug)]
pub struct Kernels {
    list: Vec<Kernel>,
}

impl Kernels {
    /// Compiles every kernel on `ctx` (about a second on lavapipe).
    pub fn new(ctx: &GpuContext) -> Result<Kernels> {
        let mut list = Vec::with_capacity(KernelId::ALL.len());
        let mut sources: Vec<(&str, String)> = Vec::new();
        for id in KernelId::ALL {
            let (file, entry, rest) = id.spec();
            if !sources.iter().any(|(f, _)| *f == file) {
                sources.push((file, kernel_source(file)?));
            }
            let source = sources
                .iter()
                .find(|(f, _)| *f == file)
                .map(|(_, s)| s.as_str())
                .unwrap_or_default();
            let mut bindings = vec![(0, U)];
            bindings.extend_from_slice(rest);
            list.push(ctx.kernel(&format!("{file}::{entry}"), source, entry, &bindings)?);
        }
        Ok(Kernels { list })
    }

    /// The shared context and its kernels, built on first use.
    pub fn shared() -> Result<(&'static GpuContext, &'static Kernels)> {
        static SHARED: OnceLock<std::result::Result<Kernels, String>> = OnceLock::new();
        let ctx = GpuContext::shared()?;
        let k = SHARED
            .get_or_init(|| Kernels::new(ctx).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| Error::Other(e.clone()))?;
        Ok((ctx, k))
    }

    /// The pipeline of `id`.
    pub fn get(&self, id: KernelId) -> &Kernel {
        &self.list[id.index()]
    }
}

/// One kernel with its parameters and buffers bound: a dispatch of
/// `params.dims.groups` workgroups when recorded.
#[derive(Debug)]
pub struct Step {
    id: KernelId,
    params: KernelParams,
    uniform: GpuBuffer,
    bindings: Bindings,
}

impl Step {
    /// Binds `buffers` (the kernel's storage bindings in order, after the
    /// params uniform, which this creates from `params`).
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        id: KernelId,
        params: KernelParams,
        buffers: &[&GpuBuffer],
    ) -> Result<Step> {
        let uniform = ctx.uniform(&format!("{id:?} params"), &params)?;
        let mut all = vec![&uniform];
        all.extend_from_slice(buffers);
        let bindings = ctx.bind(k.get(id), &all)?;
        Ok(Step {
            id,
            params,
            uniform,
            bindings,
        })
    }

    /// The step's parameters.
    pub fn params(&self) -> &KernelParams {
        &self.params
    }

    /// Replaces the parameters (an upload; it lands before the next
    /// submission runs, so a command buffer sees one value per step).
    pub fn set_params(&mut self, ctx: &GpuContext, params: KernelParams) -> Result<()> {
        self.params = params;
        ctx.write(&self.uniform, 0, std::slice::from_ref(&params))
    }

    /// Sets the filter step (Philox counter word 1) the next submission
    /// draws with (an upload of the parameters).
    pub fn set_step(&mut self, ctx: &GpuContext, step: u32) -> Result<()> {
        let mut p = self.params;
        p.rng.step = step;
        self.set_params(ctx, p)
    }

    /// Records the dispatch.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        ctx.dispatch(rec, k.get(self.id), &self.bindings, self.params.dims.groups)
    }
}

/// Records `steps` in order.
pub fn record_all(ctx: &GpuContext, k: &Kernels, rec: &mut Recorder, steps: &[Step]) -> Result<()> {
    steps.iter().try_for_each(|s| s.record(ctx, k, rec))
}
