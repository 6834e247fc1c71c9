//! [`StageClock`]: an optional wall clock of the particle filter's own
//! stages, for `auvnav bench --filter <kind>` (it times the filter `auvnav
//! run` uses, not a copy of its pipeline). Off (`None` in
//! [`super::core::ParticleCore::clock`]) it costs one `Option` test per
//! stage; on, one `Instant::now()` pair per stage call.
//!
//! The stages nest: `update` (the whole [`crate::filter::Filter::update`]
//! call) holds `weight`, `normalise` and `after` (the kind's step after
//! weighting), one after the other, and wherever they run inside it,
//! `resample` (resample, gather, weight reset) and `jitter` (roughening,
//! the regularisation kernel, re-spreads): in `after` for most kinds, in
//! `weight` for the auxiliary filter's first stage, in the gates' resets.
//! `propagate` is [`crate::filter::Filter::predict_batch`]'s kernel call
//! with its host-side IMU preparation.

use std::time::{Duration, Instant};

/// One clocked stage (see the module docs for how they nest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FilterStage {
    /// One IMU batch: host preparation and the propagation kernel (71).
    Propagate,
    /// The measurement's log-likelihood added to every log-weight (72);
    /// for the auxiliary filter its whole two-stage weighting (76)-(77).
    Weight,
    /// Normalise the log-weights and N_eff (70).
    Normalise,
    /// The kind's step after weighting (resampling, kernels, injection).
    After,
    /// Inside an update: resampling (73), gather, weight reset.
    Resample,
    /// Inside an update: roughening, regularisation (74), re-spreads.
    Jitter,
    /// A whole measurement update (gates and host input included).
    Update,
}

impl FilterStage {
    /// Every stage, in report order.
    pub const ALL: [FilterStage; 7] = [
        FilterStage::Propagate,
        FilterStage::Weight,
        FilterStage::Normalise,
        FilterStage::After,
        FilterStage::Resample,
        FilterStage::Jitter,
        FilterStage::Update,
    ];

    /// The stage's name in the bench JSON.
    pub fn name(self) -> &'static str {
        match self {
            FilterStage::Propagate => "propagate",
            FilterStage::Weight => "weight",
            FilterStage::Normalise => "normalise",
            FilterStage::After => "after",
            FilterStage::Resample => "resample",
            FilterStage::Jitter => "jitter",
            FilterStage::Update => "update",
        }
    }
}

/// Accumulated wall time and call count per stage (see the module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageClock {
    total: [Duration; 7],
    calls: [u64; 7],
}

impl StageClock {
    /// Adds one call of `stage` that took `d`.
    pub fn add(&mut self, stage: FilterStage, d: Duration) {
        let i = stage as usize;
        self.total[i] += d;
        self.calls[i] += 1;
    }

    /// Total time of `stage` and its call count.
    pub fn get(&self, stage: FilterStage) -> (Duration, u64) {
        let i = stage as usize;
        (self.total[i], self.calls[i])
    }
}

/// The start of a clocked stage: `Some(now)` only when the clock is on.
#[inline]
pub fn start(clock: &Option<StageClock>) -> Option<Instant> {
    clock.as_ref().map(|_| Instant::now())
}

/// The end of a clocked stage begun at `t0` (nothing when the clock is off).
#[inline]
pub fn stop(clock: &mut Option<StageClock>, stage: FilterStage, t0: Option<Instant>) {
    if let (Some(c), Some(t0)) = (clock.as_mut(), t0) {
        c.add(stage, t0.elapsed());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_clock_records_nothing_and_on_clock_accumulates() {
        let mut off: Option<StageClock> = None;
        let t0 = start(&off);
        assert!(t0.is_none());
        stop(&mut off, FilterStage::Weight, t0);
        assert!(off.is_none());
        let mut on = Some(StageClock::default());
        for _ in 0..3 {
            let t0 = start(&on);
            stop(&mut on, FilterStage::Weight, t0);
        }
        on.as_mut()
            .expect("on")
            .add(FilterStage::Resample, Duration::from_micros(5));
        let c = on.expect("on");
        assert_eq!(c.get(FilterStage::Weight).1, 3);
        assert_eq!(c.get(FilterStage::Resample), (Duration::from_micros(5), 1));
        assert_eq!(c.get(FilterStage::Update), (Duration::ZERO, 0));
    }
}
