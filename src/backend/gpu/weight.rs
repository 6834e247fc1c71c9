//! Dispatch of `shaders/weight.wgsl` (twin: `backend/cpu/weight.rs`): the
//! log-likelihood of one measurement added to the log-weights of every
//! particle of every filter of a batch, one dispatch. Each filter gets its
//! own [`WeightParams`] (the measurement about its own position reference),
//! uploaded before the submission that weighs (no wait).

use super::context::{GpuBuffer, GpuContext, Recorder};
use super::kernels::{KernelId, Kernels, Step};
use super::layout::{Dims, KernelParams, WeightParams};
use crate::backend::cpu::weight::WeightInput;
use crate::{Error, Result};

/// The kernel entry of a measurement type.
pub fn kernel_of(m: &WeightInput) -> KernelId {
    match m {
        WeightInput::Dvl(_) => KernelId::WeightDvl,
        WeightInput::Compass(_) => KernelId::WeightCompass,
        WeightInput::Fix(_) => KernelId::WeightFix,
        WeightInput::Depth(_) => KernelId::WeightDepth,
        WeightInput::Pseudorange(_) => KernelId::WeightPseudorange,
    }
}

const KINDS: [KernelId; 5] = [
    KernelId::WeightDvl,
    KernelId::WeightCompass,
    KernelId::WeightFix,
    KernelId::WeightDepth,
    KernelId::WeightPseudorange,
];

/// A planned weighting of `state` (`components` rows of `filters * n`) into
/// `log_weights`, every measurement type bound once.
#[derive(Debug)]
pub struct Weight {
    steps: Vec<(KernelId, Step)>,
    meas: GpuBuffer,
    filters: u32,
    pending: Option<KernelId>,
}

impl Weight {
    /// Plans the five weight kernels over `state` and `log_weights`.
    pub fn new(
        ctx: &GpuContext,
        k: &Kernels,
        state: &GpuBuffer,
        log_weights: &GpuBuffer,
        n: u32,
        filters: u32,
    ) -> Result<Weight> {
        let meas = ctx.storage(
            "weight params",
            u64::from(filters) * (std::mem::size_of::<WeightParams>() as u64 / 4),
        )?;
        let params = KernelParams {
            stride: n * filters,
            ..KernelParams::with_dims(Dims::elementwise(n, filters)?)
        };
        let steps = KINDS
            .iter()
            .map(|&id| {
                Ok((
                    id,
                    Step::new(ctx, k, id, params, &[&meas, state, log_weights])?,
                ))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Weight {
            steps,
            meas,
            filters,
            pending: None,
        })
    }

    /// Uploads one measurement per filter (`inputs[b]` for filter `b`, all
    /// of the same type; no wait) for the next [`Weight::record`].
    pub fn set(&mut self, ctx: &GpuContext, inputs: &[WeightInput]) -> Result<()> {
        if inputs.len() != self.filters as usize {
            return Err(Error::param(
                "measurement",
                format!("{} inputs for {} filters", inputs.len(), self.filters),
            ));
        }
        let id = inputs.first().map(kernel_of);
        if inputs.iter().any(|m| Some(kernel_of(m)) != id) {
            return Err(Error::param(
                "measurement",
                "the filters of a batch weigh one measurement type at a time",
            ));
        }
        let p = inputs
            .iter()
            .map(WeightParams::from_input)
            .collect::<Result<Vec<_>>>()?;
        ctx.write(&self.meas, 0, &p)?;
        self.pending = id;
        Ok(())
    }

    /// Records the dispatch of the measurement type last [`Weight::set`].
    pub fn record(&self, ctx: &GpuContext, k: &Kernels, rec: &mut Recorder) -> Result<()> {
        let id = self
            .pending
            .ok_or_else(|| Error::Other("GPU weight: no measurement set".into()))?;
        match self.steps.iter().find(|(i, _)| *i == id) {
            Some((_, step)) => step.record(ctx, k, rec),
            None => Err(Error::Other(format!("GPU weight: no kernel {id:?}"))),
        }
    }
}
