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
use crate::backend::cpu::kf::{LP, LV, NSYM};
use crate::backend::cpu::rbpf_kernel::{RbpfKernel, KMAX};
use crate::backend::cpu::rbpf_update::RbpfObs;
use crate::{Error, Result};

/// State components of the Rao-Blackwellised filter's particles (the
/// 16-state store).
pub const RBPF_COMPONENTS: u32 = 16;
/// Most scalar rows in one measurement the kernel takes (the DVL's four).
pub const MAX_ROWS: usize = 4;

/// One filter's measurement of the linear part as `rbpf_update.wgsl`
/// reads it (`RbpfRows`, 112 bytes): `n_rows` scalar rows, row `r` over the
/// 3-block at `off[r]` ([`LV`] or [`LP`]), `rows[r] = [h (3), z]`, noise
/// variance `r[r]` (units of `z` squared).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RbpfRows {
    /// Rows used.
    pub n_rows: u32,
    /// Padding.
    pub pad: [u32; 3],
    /// Block offset of each row.
    pub off: [u32; 4],
    /// `[h_x, h_y, h_z, z]` of each row.
    pub rows: [[f32; 4]; 4],
    /// Noise variance of each row.
    pub r: [f32; 4],
}

impl RbpfRows {
    /// The rows of `obs`; an error for pseudo-ranges (linearised per
    /// particle, not on the GPU yet) or more than [`MAX_ROWS`] rows.
    pub fn from_obs(obs: &RbpfObs) -> Result<RbpfRows> {
        let rows =
            match obs {
                RbpfObs::Rows(r) => r,
                RbpfObs::Pseudoranges(_) => return Err(Error::param(
                    "gps_mode",
                    "the Rao-Blackwellised filter's pseudo-range update is not on the GPU yet; \
                     use gps_mode = \"fix\" or --backend cpu",
                )),
            };
        if rows.len() > MAX_ROWS {
            return Err(Error::param(
                "measurement",
                format!(
                    "{} rows; the GPU kernel takes at most {MAX_ROWS}",
                    rows.len()
                ),
            ));
        }
        let mut out = RbpfRows::zeroed();
        out.n_rows = rows.len() as u32;
        for (k, o) in rows.iter().enumerate() {
            if o.off != LV && o.off != LP {
                return Err(Error::param(
                    "measurement",
                    format!("row over block {}; need {LV} or {LP}", o.off),
                ));
            }
            out.off[k] = o.off as u32;
            out.rows[k] = [o.h[0], o.h[1], o.h[2], o.z];
            out.r[k] = o.r;
        }
        Ok(out)
    }
}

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
/// docs), and its dry run into `nis`.
#[derive(Debug)]
pub struct RbpfUpdate {
    apply: Step,
    dry: Step,
    obs: GpuBuffer,
    nis: GpuBuffer,
    filters: u32,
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
        Ok(RbpfUpdate {
            apply: Step::new(ctx, k, KernelId::RbpfUpdate, params(0)?, &bind)?,
            dry: Step::new(ctx, k, KernelId::RbpfUpdate, params(1)?, &bind)?,
            obs,
            nis,
            filters,
        })
    }

    /// Uploads the measurement of each filter (one per filter).
    pub fn set(&self, ctx: &GpuContext, obs: &[RbpfRows]) -> Result<()> {
        if obs.len() != self.filters as usize {
            return Err(Error::param(
                "measurement",
                format!("{} measurements for {} filters", obs.len(), self.filters),
            ));
        }
        ctx.write(&self.obs, 0, obs)
    }

    /// Records the update (the Kalman updates and the log-weights).
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.apply.record(ctx, k, rec)
    }

    /// Records the dry run: each particle's NIS into [`Self::nis`], nothing
    /// else written.
    pub fn record_dry(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.dry.record(ctx, k, rec)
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
    /// of `n`) by `obs[b]` for filter `b`: shader `rbpf_update`.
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
        let rows: Vec<RbpfRows> = obs.iter().map(RbpfRows::from_obs).collect::<Result<_>>()?;
        let sb = self.ctx.storage_from("state", state)?;
        let cb = self.ctx.storage_from("cov", cov)?;
        let lb = self.ctx.storage_from("log-weights", logw)?;
        let plan = RbpfUpdate::new(self.ctx, self.k, &sb, &cb, &lb, n, obs.len() as u32)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::cpu::kf::ScalarObs;

    #[test]
    fn the_rows_struct_has_the_wgsl_size_and_refuses_what_it_cannot_hold() {
        assert_eq!(std::mem::size_of::<RbpfRows>(), 112);
        let row = ScalarObs {
            off: LP,
            h: [0.0, 0.0, 1.0],
            z: 2.5,
            r: 0.04,
        };
        let r = RbpfRows::from_obs(&RbpfObs::Rows(vec![row])).expect("one row");
        assert_eq!(
            (r.n_rows, r.off[0], r.rows[0], r.r[0]),
            (1, 3, [0.0, 0.0, 1.0, 2.5], 0.04)
        );
        assert!(RbpfRows::from_obs(&RbpfObs::Rows(vec![row; 5])).is_err());
    }
}
