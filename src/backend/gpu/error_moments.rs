//! The weighted moments of a population in its error space on the device
//! (`shaders/error_moments.wgsl` with `reduce.wgsl`'s moments passes; twin:
//! [`crate::backend::cpu::error_moments`], the chain of its module docs):
//! the mean state and the error covariance come back (`nx + pairs` words a
//! population) instead of the population (`nx N`).

use super::context::{GpuBuffer, GpuContext, Recorder};
use super::kernels::{KernelId, Kernels, Step};
use super::layout::{Dims, KernelParams};
use super::reduce::{Covariance, WeightedMeans};
use crate::Result;

/// The planned chain for `segments` populations of `n` particles with `nx`
/// components (10 or 16): aligned rows, their means, error rows, their
/// covariance about zero. The host writes each segment's reference
/// particle into [`Self::reference`] before recording.
#[derive(Debug)]
pub struct ErrorMoments {
    align: Step,
    means: WeightedMeans,
    errors: Step,
    cov: Covariance,
    reference: GpuBuffer,
    _rows: GpuBuffer,
    _zeros: GpuBuffer,
    nx: u32,
}

impl ErrorMoments {
    /// Plans the chain over `state` (`nx` rows of `segments * n`) under
    /// `weights` with segment sums `wsum`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        weights: &GpuBuffer,
        wsum: &GpuBuffer,
        state: &GpuBuffer,
        n: u32,
        segments: u32,
        nx: u32,
    ) -> Result<ErrorMoments> {
        let total = u64::from(n) * u64::from(segments);
        let rows = ctx.storage("error-moment rows", total * u64::from(nx))?;
        let reference = ctx.storage("error-moment reference", u64::from(segments))?;
        let n_err = nx.saturating_sub(1);
        let zeros = ctx.storage("zero means", u64::from(n_err * segments))?;
        let params = KernelParams {
            components: nx,
            stride: n * segments,
            ..KernelParams::with_dims(Dims::elementwise(n, segments)?)
        };
        let align = Step::new(
            ctx,
            k,
            KernelId::AlignQuaternions,
            params,
            &[state, &reference, &rows],
        )?;
        let means = WeightedMeans::new(ctx, k, weights, wsum, &rows, n, segments, nx)?;
        let errors = Step::new(
            ctx,
            k,
            KernelId::ErrorRows,
            params,
            &[state, &reference, means.means(), &rows],
        )?;
        let cov = Covariance::new(ctx, k, weights, wsum, &rows, &zeros, n, segments, n_err)?;
        Ok(ErrorMoments {
            align,
            means,
            errors,
            cov,
            reference,
            _rows: rows,
            _zeros: zeros,
            nx,
        })
    }

    /// Each segment's reference particle (u32, its index in the segment),
    /// host-written.
    pub fn reference(&self) -> &GpuBuffer {
        &self.reference
    }

    /// The aligned rows' means, `nx * segments` (`c * segments + b`).
    pub fn means(&self) -> &GpuBuffer {
        self.means.means()
    }

    /// The error covariance's upper triangles, `pairs * segments`.
    pub fn cov(&self) -> &GpuBuffer {
        self.cov.cov()
    }

    /// Words of the means and of the covariance pairs of one segment.
    pub fn words(&self) -> (u32, u32) {
        let n_err = self.nx.saturating_sub(1);
        (self.nx, n_err * (n_err + 1) / 2)
    }

    /// Records the chain.
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        self.align.record(ctx, k, rec)?;
        self.means.record(ctx, k, rec)?;
        self.errors.record(ctx, k, rec)?;
        self.cov.record(ctx, k, rec)
    }
}
