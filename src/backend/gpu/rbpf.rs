//! Dispatch of the Rao-Blackwellised filter's kernels,
//! `shaders/rbpf_propagate.wgsl` (twin: `backend/cpu/rbpf_propagate.rs`),
//! `shaders/rbpf_update.wgsl` (twin: `backend/cpu/rbpf_update.rs`) and
//! `shaders/rbpf_kernel.wgsl` (twin: `backend/cpu/rbpf_kernel.rs`),
//! over a state buffer (16 components, rows `filters * n` apart) and a
//! covariance buffer (the 45 packed elements of [`crate::backend::cpu::kf`],
//! rows `filters * n` apart), and their one-shot forms on [`GpuOps`].

use bytemuck::{Pod, Zeroable};

use super::context::{GpuBuffer, GpuContext, Recorder};
use super::kernels::{KernelId, Kernels, Step};
use super::layout::{Dims, ImuStep, KernelParams, SegmentKeys};
use super::oneshot::GpuOps;
use super::propagate::ImuBatch;
pub use super::rbpf_measurement::{
    RbpfMeasurement, RbpfPseudoranges, RbpfRows, MAX_ROWS, MAX_SATS,
};
use crate::backend::cpu::kf::NSYM;
use crate::backend::cpu::rbpf_kernel::{RbpfKernel, KMAX};
use crate::backend::cpu::rbpf_update::RbpfObs;
use crate::{Error, Result};

/// State components of the Rao-Blackwellised filter's particles (the
/// 16-state store).
pub const RBPF_COMPONENTS: u32 = 16;
/// A planned `rbpf_propagate` of `state` and `cov` (see the module docs).
#[derive(Debug)]
pub struct RbpfPropagate {
    step: Step,
    batch: ImuBatch,
}

impl RbpfPropagate {
    /// Plans the propagation of `filters * n` particles keyed `keys`, with
    /// room for `capacity` IMU steps per filter.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        state: &GpuBuffer,
        cov: &GpuBuffer,
        n: u32,
        filters: u32,
        keys: SegmentKeys,
        capacity: u32,
    ) -> Result<RbpfPropagate> {
        keys.check(filters)?;
        let batch = ImuBatch::new(ctx, "rbpf propagate", capacity, filters)?;
        let params = KernelParams {
            components: RBPF_COMPONENTS,
            stride: n * filters,
            ..KernelParams::with_dims(Dims::elementwise(n, filters)?).with_keys(keys)
        };
        let step = Step::new(
            ctx,
            k,
            KernelId::RbpfPropagate,
            params,
            &[&batch.steps, state, &batch.prop, cov],
        )?;
        Ok(RbpfPropagate { step, batch })
    }

    /// Uploads the next batch (no wait): one batch for every filter
    /// (`per_filter = false`) or `filters` batches of equal length one after
    /// another, their sigmas already scaled (the RBPF filter's
    /// `adjust_steps`, `filter/particle/rbpf.rs`);
    /// `g` gravity (m/s^2).
    pub fn set_batch(
        &self,
        ctx: &GpuContext,
        steps: &[ImuStep],
        per_filter: bool,
        g: f32,
    ) -> Result<()> {
        self.batch.upload(ctx, steps, per_filter, g, true, true)
    }

    /// Records the dispatch.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.step.record(ctx, k, rec)
    }
}

/// A planned `rbpf_update` of `state`, `cov` and `logw` (see the module
/// docs), and its dry run into `nis`, for scalar rows (`rbpf_update`) or a
/// pseudo-range epoch (`rbpf_update_pseudoranges`), whichever was set last.
#[derive(Debug)]
pub struct RbpfUpdate {
    apply: Step,
    dry: Step,
    apply_pr: Step,
    dry_pr: Step,
    obs: GpuBuffer,
    prs: GpuBuffer,
    nis: GpuBuffer,
    filters: u32,
    pseudoranges: bool,
}

impl RbpfUpdate {
    /// Plans the update of `filters * n` particles.
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        state: &GpuBuffer,
        cov: &GpuBuffer,
        logw: &GpuBuffer,
        n: u32,
        filters: u32,
    ) -> Result<RbpfUpdate> {
        let obs = ctx.storage_from("rbpf rows", &vec![RbpfRows::zeroed(); filters as usize])?;
        let prs = ctx.storage_from(
            "rbpf pseudo-ranges",
            &vec![RbpfPseudoranges::zeroed(); filters as usize],
        )?;
        let nis = ctx.storage("rbpf nis", u64::from(n) * u64::from(filters))?;
        let params = |mode: u32| -> Result<KernelParams> {
            Ok(KernelParams {
                components: RBPF_COMPONENTS,
                stride: n * filters,
                n_iter: mode,
                ..KernelParams::with_dims(Dims::elementwise(n, filters)?)
            })
        };
        let bind = [&obs, state, cov, logw, &nis];
        let bind_pr = [state, cov, logw, &nis, &prs];
        let pr = KernelId::RbpfUpdatePseudoranges;
        Ok(RbpfUpdate {
            apply: Step::new(ctx, k, KernelId::RbpfUpdate, params(0)?, &bind)?,
            dry: Step::new(ctx, k, KernelId::RbpfUpdate, params(1)?, &bind)?,
            apply_pr: Step::new(ctx, k, pr, params(0)?, &bind_pr)?,
            dry_pr: Step::new(ctx, k, pr, params(1)?, &bind_pr)?,
            obs,
            prs,
            nis,
            filters,
            pseudoranges: false,
        })
    }

    /// Uploads the measurement of each filter (one per filter, all of one
    /// kind).
    pub fn set(&mut self, ctx: &GpuContext, obs: &[RbpfMeasurement]) -> Result<()> {
        if obs.len() != self.filters as usize {
            return Err(Error::param(
                "measurement",
                format!("{} measurements for {} filters", obs.len(), self.filters),
            ));
        }
        let rows: Vec<RbpfRows> = obs
            .iter()
            .filter_map(|m| match m {
                RbpfMeasurement::Rows(r) => Some(*r),
                RbpfMeasurement::Pseudoranges(_) => None,
            })
            .collect();
        let prs: Vec<RbpfPseudoranges> = obs
            .iter()
            .filter_map(|m| match m {
                RbpfMeasurement::Pseudoranges(p) => Some(**p),
                RbpfMeasurement::Rows(_) => None,
            })
            .collect();
        match (rows.len(), prs.len()) {
            (_, 0) => {
                self.pseudoranges = false;
                ctx.write(&self.obs, 0, &rows)
            }
            (0, _) => {
                self.pseudoranges = true;
                ctx.write(&self.prs, 0, &prs)
            }
            _ => Err(Error::param(
                "measurement",
                "rows and pseudo-range epochs in one update of a batch",
            )),
        }
    }

    /// Records the update (the Kalman updates and the log-weights).
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        let step = if self.pseudoranges {
            &self.apply_pr
        } else {
            &self.apply
        };
        step.record(ctx, k, rec)
    }

    /// Records the dry run: each particle's NIS into [`Self::nis`], nothing
    /// else written.
    pub fn record_dry(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        let step = if self.pseudoranges {
            &self.dry_pr
        } else {
            &self.dry
        };
        step.record(ctx, k, rec)
    }

    /// The dry run's per-particle NIS.
    pub fn nis(&self) -> &GpuBuffer {
        &self.nis
    }
}

/// One filter's Liu-West kernel as `rbpf_kernel.wgsl` reads it
/// (`RbpfMove`, 192 bytes; [`RbpfKernel`]'s fields, `h L` row-major).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RbpfMove {
    /// Moved components (3 or 6).
    pub d: u32,
    /// `a = sqrt(1 - h^2)`.
    pub shrink: f32,
    /// Padding.
    pub pad: [u32; 2],
    /// Weighted mean attitude (scalar first).
    pub q_mean: [f32; 4],
    /// Weighted mean gyro bias (rad/s), then padding.
    pub bg_mean: [f32; 4],
    /// `h L`, row-major 6 x 6 (rad, rad/s).
    pub l: [f32; KMAX * KMAX],
}

impl RbpfMove {
    /// The kernel's fields.
    pub fn from_kernel(k: &RbpfKernel) -> RbpfMove {
        let b = k.bg_mean;
        RbpfMove {
            d: k.d as u32,
            shrink: k.shrink,
            pad: [0; 2],
            q_mean: k.q_mean,
            bg_mean: [b[0], b[1], b[2], 0.0],
            l: std::array::from_fn(|i| k.l[i / KMAX][i % KMAX]),
        }
    }
}

/// A planned `rbpf_kernel` move of `state` (see the module docs).
#[derive(Debug)]
pub struct RbpfKernelMove {
    step: Step,
    moves: GpuBuffer,
    filters: u32,
}

impl RbpfKernelMove {
    /// Plans the move of `filters * n` particles keyed `keys`.
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        state: &GpuBuffer,
        n: u32,
        filters: u32,
        keys: SegmentKeys,
    ) -> Result<RbpfKernelMove> {
        keys.check(filters)?;
        let moves =
            ctx.storage_from("rbpf kernels", &vec![RbpfMove::zeroed(); filters as usize])?;
        let params = KernelParams {
            components: RBPF_COMPONENTS,
            stride: n * filters,
            ..KernelParams::with_dims(Dims::elementwise(n, filters)?).with_keys(keys)
        };
        let step = Step::new(ctx, k, KernelId::RbpfKernel, params, &[&moves, state])?;
        Ok(RbpfKernelMove {
            step,
            moves,
            filters,
        })
    }

    /// Uploads each filter's kernel and the step value (no wait).
    pub fn set(&mut self, ctx: &GpuContext, kernels: &[RbpfKernel], step: u32) -> Result<()> {
        if kernels.len() != self.filters as usize {
            return Err(Error::param(
                "kernel",
                format!("{} kernels for {} filters", kernels.len(), self.filters),
            ));
        }
        let m: Vec<RbpfMove> = kernels.iter().map(RbpfMove::from_kernel).collect();
        ctx.write(&self.moves, 0, &m)?;
        self.step.set_step(ctx, step)
    }

    /// Records the move.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.step.record(ctx, k, rec)
    }
}

/// The result of a one-shot [`GpuOps::rbpf_update`]: the state, the
/// packed covariances, the log-weights and the dry run's NIS.
#[derive(Debug, Clone, PartialEq)]
pub struct RbpfUpdateResult {
    /// State (16 rows).
    pub state: Vec<f32>,
    /// Covariances (45 rows).
    pub cov: Vec<f32>,
    /// Log-weights.
    pub logw: Vec<f32>,
    /// The dry run's NIS (of the state before the update).
    pub nis: Vec<f32>,
}

fn check_lengths(state: &[f32], cov: &[f32], total: usize) -> Result<()> {
    if state.len() != total * RBPF_COMPONENTS as usize || cov.len() != total * NSYM {
        return Err(Error::param(
            "state",
            format!(
                "{} state and {} covariance values for {total} particles; need {} and {}",
                state.len(),
                cov.len(),
                total * RBPF_COMPONENTS as usize,
                total * NSYM
            ),
        ));
    }
    Ok(())
}

impl GpuOps<'_> {
    /// `state` and `cov` (rows of `total = state.len() / 16` particles,
    /// segments of `n`) through `steps` (one batch for all filters, or one
    /// per filter when `per_filter`), filters keyed `(seed, filter_base +
    /// b)`, gravity `g`: shader `rbpf_propagate`.
    #[allow(clippy::too_many_arguments)]
    pub fn rbpf_propagate(
        &self,
        state: &[f32],
        cov: &[f32],
        n: u32,
        steps: &[ImuStep],
        per_filter: bool,
        seed: u64,
        filter_base: u32,
        g: f32,
    ) -> Result<(Vec<f32>, Vec<f32>)> {
        let total = state.len() / RBPF_COMPONENTS as usize;
        check_lengths(state, cov, total)?;
        if n == 0 || !total.is_multiple_of(n as usize) {
            return Err(Error::param("particles", "not whole segments"));
        }
        let filters = (total / n as usize) as u32;
        let per = if per_filter {
            steps.len() / filters as usize
        } else {
            steps.len()
        };
        let sb = self.ctx.storage_from("state", state)?;
        let cb = self.ctx.storage_from("cov", cov)?;
        let plan = RbpfPropagate::new(
            self.ctx,
            self.k,
            &sb,
            &cb,
            n,
            filters,
            SegmentKeys::filters(seed, filter_base),
            per as u32,
        )?;
        plan.set_batch(self.ctx, steps, per_filter, g)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        let s = self.ctx.read(&sb, 0, state.len() as u64)?;
        let c = self.ctx.read(&cb, 0, cov.len() as u64)?;
        Ok((s, c))
    }

    /// The dry run, then the update of `state`, `cov` and `logw` (segments
    /// of `n`) by `obs[b]` for filter `b`: shader `rbpf_update` (rows) or
    /// `rbpf_update_pseudoranges` (epochs; all of one kind).
    pub fn rbpf_update(
        &self,
        state: &[f32],
        cov: &[f32],
        logw: &[f32],
        n: u32,
        obs: &[RbpfObs],
    ) -> Result<RbpfUpdateResult> {
        let total = logw.len();
        check_lengths(state, cov, total)?;
        if n == 0 || total != n as usize * obs.len() {
            return Err(Error::param(
                "measurement",
                format!(
                    "{} measurements for {total} particles in segments of {n}",
                    obs.len()
                ),
            ));
        }
        let rows = obs
            .iter()
            .map(|o| {
                RbpfMeasurement::from_obs(o)?.ok_or_else(|| {
                    Error::param(
                        "measurement",
                        format!("a pseudo-range epoch of more than {MAX_SATS} satellites"),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let sb = self.ctx.storage_from("state", state)?;
        let cb = self.ctx.storage_from("cov", cov)?;
        let lb = self.ctx.storage_from("log-weights", logw)?;
        let mut plan = RbpfUpdate::new(self.ctx, self.k, &sb, &cb, &lb, n, obs.len() as u32)?;
        plan.set(self.ctx, &rows)?;
        let mut rec = self.ctx.recorder();
        plan.record_dry(self.ctx, self.k, &mut rec)?;
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        Ok(RbpfUpdateResult {
            state: self.ctx.read(&sb, 0, state.len() as u64)?,
            cov: self.ctx.read(&cb, 0, cov.len() as u64)?,
            logw: self.ctx.read(&lb, 0, total as u64)?,
            nis: self.ctx.read(plan.nis(), 0, total as u64)?,
        })
    }
}

impl GpuOps<'_> {
    /// `state` (rows of `state.len() / 16` particles, segments of `n`)
    /// moved by `kernels[b]` in filter `b`, filters keyed `(seed,
    /// filter_base + b)`, step value `step`: shader `rbpf_kernel`.
    pub fn rbpf_kernel(
        &self,
        state: &[f32],
        n: u32,
        kernels: &[RbpfKernel],
        seed: u64,
        filter_base: u32,
        step: u32,
    ) -> Result<Vec<f32>> {
        let total = state.len() / RBPF_COMPONENTS as usize;
        if n == 0 || total != n as usize * kernels.len() {
            return Err(Error::param(
                "kernel",
                format!(
                    "{} kernels for {total} particles in segments of {n}",
                    kernels.len()
                ),
            ));
        }
        let sb = self.ctx.storage_from("state", state)?;
        let mut plan = RbpfKernelMove::new(
            self.ctx,
            self.k,
            &sb,
            n,
            kernels.len() as u32,
            SegmentKeys::filters(seed, filter_base),
        )?;
        plan.set(self.ctx, kernels, step)?;
        let mut rec = self.ctx.recorder();
        plan.record(self.ctx, self.k, &mut rec)?;
        self.ctx.submit(rec)?;
        self.ctx.read(&sb, 0, state.len() as u64)
    }
}
