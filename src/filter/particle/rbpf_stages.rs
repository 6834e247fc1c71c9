//! Where the Rao-Blackwellised filter's per-particle stages run
//! ([`RbpfStages`]): the stages whose cost grows with the particles'
//! Kalman parts (the gate's dry run, the Kalman updates, the compass
//! likelihood, the resampling of particles and covariances, the Liu-West
//! kernel move) behind one trait, so that [`super::rbpf`]'s update logic
//! (the gate's decision, the progressive correction's exponents, the
//! normalisation, the resampling decision, the Liu-West kernel's
//! constants) is written once and runs over either
//! engine: [`HostStages`], the CPU twins on the host's stores, or the
//! device's kernels ([`super::gpu::rbpf_stages::DeviceStages`]), which
//! keep the 45 covariance words of every particle on the device.
//!
//! Every method leaves `core`'s log-weights, weights and ancestors on the
//! host (N words each); what an engine keeps elsewhere it brings back
//! through [`RbpfStages::state_to_host`] and [`RbpfStages::edit_on_host`]
//! before the host reads or writes it.

use super::core::ParticleCore;
use crate::backend::cpu::estimate::Moments;
use crate::backend::cpu::rbpf_kernel::{rbpf_kernel, RbpfKernel};
use crate::backend::cpu::rbpf_update::{rbpf_min_nis, rbpf_update, RbpfObs};
use crate::backend::cpu::weight::{weight, WeightInput};
use crate::{Error, Result};

/// The Rao-Blackwellised filter's per-particle stages (see the module
/// docs). Each is the operation of its CPU twin named in [`HostStages`].
pub trait RbpfStages {
    /// The least NIS of `obs` over the population, nothing changed (the
    /// gate's dry run, [`rbpf_min_nis`]).
    fn min_nis(&mut self, core: &mut ParticleCore, obs: &RbpfObs) -> Result<f32>;

    /// Every particle's Kalman filter updated by `obs`, its innovation
    /// log-likelihood added to `core.logw` ([`rbpf_update`]).
    fn kalman_update(&mut self, core: &mut ParticleCore, obs: &RbpfObs) -> Result<()>;

    /// Each particle's log-likelihood of the measurement `inp` (the
    /// compass's, of the attitude; [`weight`] into zeros).
    fn loglik(&mut self, core: &mut ParticleCore, inp: &WeightInput) -> Result<Vec<f32>>;

    /// Makes `core.p` (attitudes, gyro biases, Kalman means) current on
    /// the host before the host reads it; the host may then write it (the
    /// engine takes the writes back before its next stage).
    fn state_to_host(&mut self, core: &mut ParticleCore) -> Result<()>;

    /// Makes `core.p` and the Kalman covariances current on the host
    /// before the host edits both (a reset from a measurement, the
    /// pseudo-range update); the engine takes them back before its next
    /// stage.
    fn edit_on_host(&mut self, core: &mut ParticleCore) -> Result<()>;

    /// Resamples particles and covariances together by `core`'s scheme
    /// (the ancestors drawn on the host from `core.w`,
    /// [`ParticleCore::resample_all`]) and sets the weights uniform; the
    /// host's `core.p` is current afterwards.
    fn resample(&mut self, core: &mut ParticleCore) -> Result<()>;

    /// Moves the particles' attitudes (and gyro biases) by the Liu-West
    /// kernel `k` with the step value `step` ([`rbpf_kernel`]).
    fn kernel_move(&mut self, core: &mut ParticleCore, k: &RbpfKernel, step: u32) -> Result<()>;

    /// The population's weighted moments under `core.w` in the error
    /// space, reduced where the population lives
    /// ([`ParticleCore::error_moments`]); `core.p` need not be current.
    fn moments(&mut self, core: &mut ParticleCore) -> Result<Moments>;
}

/// The CPU engine: every stage on the host's stores, by the twins in
/// `backend/cpu/`.
#[derive(Debug, Default, Clone, Copy)]
pub struct HostStages;

/// The error of a stage run on a population without Kalman parts.
pub fn no_covariances(stage: &str) -> Error {
    Error::Other(format!(
        "rbpf {stage}: the filter has no Kalman covariances"
    ))
}

impl RbpfStages for HostStages {
    fn min_nis(&mut self, core: &mut ParticleCore, obs: &RbpfObs) -> Result<f32> {
        let (kf, _) = core.kf.as_ref().ok_or_else(|| no_covariances("gate"))?;
        Ok(rbpf_min_nis(&core.p, kf, obs))
    }

    fn kalman_update(&mut self, core: &mut ParticleCore, obs: &RbpfObs) -> Result<()> {
        let (kf, _) = core.kf.as_mut().ok_or_else(|| no_covariances("update"))?;
        rbpf_update(&mut core.p, kf, &mut core.logw, obs);
        Ok(())
    }

    fn loglik(&mut self, core: &mut ParticleCore, inp: &WeightInput) -> Result<Vec<f32>> {
        let mut ll = vec![0.0f32; core.n()];
        weight(&core.p, &mut ll, inp);
        Ok(ll)
    }

    fn state_to_host(&mut self, _core: &mut ParticleCore) -> Result<()> {
        Ok(())
    }

    fn edit_on_host(&mut self, _core: &mut ParticleCore) -> Result<()> {
        Ok(())
    }

    fn resample(&mut self, core: &mut ParticleCore) -> Result<()> {
        core.resample_all()
    }

    fn kernel_move(&mut self, core: &mut ParticleCore, k: &RbpfKernel, step: u32) -> Result<()> {
        rbpf_kernel(&mut core.p, k, &core.key, step);
        Ok(())
    }

    fn moments(&mut self, core: &mut ParticleCore) -> Result<Moments> {
        Ok(core.error_moments())
    }
}
