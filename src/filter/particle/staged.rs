//! The CPU engine of an [`UpdatePlan`]: the stages after the weighting, run
//! in the plan's order with the plan's step values by their twins in
//! `backend/cpu/` (the GPU engine records the same stages' kernels,
//! [`super::gpu::GpuParticleBatch`]). The filters' modules
//! ([`super::bootstrap`], [`super::regularized`], [`super::mcl`],
//! [`super::mapr`]) hold what a stage of theirs computes; this file only
//! strings the stages together.
//!
//! Fusion: a resampling followed by a move under the same condition (the
//! roughening, the regularisation kernel's draw) runs as one pass,
//! gathering and moving each chunk while it is in cache
//! ([`crate::backend::cpu::jitter::gather_jitter`]); the bits are those of
//! the staged order, which the GPU keeps and
//! [`super::core::ParticleCore::fused`] `= false` restores
//! (`tests/particle_stages.rs` compares the two).
//!
//! The Rao-Blackwellised filter keeps its own step after the weighting
//! ([`super::rbpf::after_weight`]): its compass update's progressive
//! correction draws inside the weighting and the resampling follows with
//! the next values, which are the plan's when no progressive stage ran.

use super::core::ParticleCore;
use super::plan::{Stage, UpdatePlan};
use super::rbpf_stages::RbpfStages;
use super::{bootstrap, mapr, mcl, rbpf};
use crate::backend::cpu::inject::Pinned;
use crate::backend::cpu::jitter::Kernel;
use crate::backend::cpu::regularize::population_kernel;
use crate::{Error, Result};

/// Runs `plan`'s stages on `core` after the weighting of the update based
/// at `base`: `ess`, `degenerate` and `all_zero` are the normalisation's
/// (degenerate: every weight zero or N_eff below `collapse_ess`), `pin` the
/// measurement's pinned sub-state (MCL, MAPR); the Rao-Blackwellised
/// filter's step runs on `stages` (its engine, [`super::rbpf_stages`]).
pub fn after_weight(
    core: &mut ParticleCore,
    plan: &UpdatePlan,
    base: u32,
    (ess, degenerate, all_zero): (f32, bool, bool),
    pin: Option<&Pinned>,
    stages: &mut dyn RbpfStages,
) -> Result<()> {
    if plan.kind == super::config::ParticleKind::Rbpf {
        return rbpf::after_weight(core, ess, degenerate, stages);
    }
    let n = core.n();
    let (decided, _) = plan.decide(ess, all_zero, n);
    let resampled = decided || degenerate;
    let mut kernel: Option<Kernel> = None;
    let mut fused_next = false;
    for (i, st) in plan.stages.iter().enumerate() {
        if std::mem::take(&mut fused_next) || !UpdatePlan::runs(st.when, resampled, degenerate) {
            continue;
        }
        let step = base.wrapping_add(st.offset);
        if st.stage == Stage::Resample && core.fused {
            if let Some(next) = plan.stages.get(i + 1).filter(|n| n.when == st.when) {
                let mv = match next.stage {
                    Stage::Roughen => Some(core.roughening_kernel()),
                    Stage::KernelMove => kernel.take(),
                    _ => None,
                };
                if let Some(k) = mv {
                    core.resample_then(step, Some((&k, base.wrapping_add(next.offset))))?;
                    fused_next = true;
                    continue;
                }
            }
        }
        match st.stage {
            Stage::PopulationKernel => {
                let sc = core.kernel_scales();
                kernel = Some(population_kernel(&core.p, &core.w, &sc, sc.shrink));
            }
            Stage::Resample => core.resample_at(step)?,
            Stage::KernelMove => {
                let k = kernel
                    .take()
                    .ok_or_else(|| missing(plan, "PopulationKernel"))?;
                core.jitter_at(&k, None, step);
            }
            Stage::Roughen => core.roughen_at(step),
            Stage::Respread => bootstrap::respread_floor(core, step),
            Stage::Inject => {
                if let Some(pin) = pin {
                    mcl::inject(core, pin, step);
                }
            }
            Stage::PartialResample => {
                let e = if resampled {
                    n as f32
                } else if all_zero {
                    1.0
                } else {
                    ess
                };
                mapr::partial(core, plan, base, e, resampled, pin)?;
            }
            // run by the stage before them (the partial step; the
            // auxiliary filter's first stage, in its weighting)
            Stage::PartialMove
            | Stage::RoughenAll
            | Stage::LookAheadResample
            | Stage::ProposalRoughen => {}
            Stage::AttitudeKernelMove => return Err(missing(plan, "the RBPF engine")),
        }
    }
    Ok(())
}

fn missing(plan: &UpdatePlan, what: &str) -> Error {
    Error::Other(format!(
        "{} update plan: stage out of order (needs {what} first)",
        plan.kind
    ))
}
