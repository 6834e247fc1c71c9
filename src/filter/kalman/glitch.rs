//! The GPS glitch logic shared by the Kalman and the particle filters: when
//! a run of GPS fixes the gate rejects may reset the position onto the GPS,
//! and when the fixes that follow undo such a reset.
//!
//! Anchors. PX4 EKF2 resets the position to the GPS when its fusion has
//! failed the innovation check for a timeout, and starts using a receiver
//! only after its fixes have passed quality checks (drift between
//! consecutive fixes among them) for 10 s. ArduPilot EKF3
//! (`AP_NavEKF3_PosVelFusion.cpp`, `FuseVelPosNED`) rejects a fix outside
//! its innovation gate, and resets the position to the GPS when the fixes
//! have been rejected for `gpsRetryTime` (7-10 s) or the position variance
//! exceeds the glitch radius (`EK3_GLITCH_RAD`), and then only once the GPS
//! passes its quality checks (`gpsGoodToAlign`). Both reset onto a GPS that
//! agrees with itself. Here:
//! - a rejected fix joins the current run when its innovation `d` (fix
//!   minus the filter's position) agrees with the run's mean innovation
//!   within `[gps_glitch] cluster` sigmas of the fix noise (chi-square on
//!   3 degrees of freedom, the covariance `R (1 + 1/n)` of the difference
//!   from a mean of `n`); otherwise the run starts again at this fix, so a
//!   jumping receiver never resets the filter;
//! - the position is reset only when one run has lasted
//!   `[gates] gps_reset_after_s` and holds at least `min_fixes` fixes;
//! - for `revert_s` after a reset the filter keeps the reset's shift
//!   `delta`; a rejected fix that passes the gate against the track before
//!   the reset (innovation `d + delta`, the same innovation covariance)
//!   counts towards an undo, and `min_fixes` of them in a row reset the
//!   position onto the fixes at once (our addition: a jump that the
//!   following fixes contradict, such as a glitch that outlasted the reset
//!   window, is undone within `min_fixes` fix periods of its end).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::chi2::gate_threshold;
use crate::filter::config::GpsGlitch;

/// A run of rejected fixes that agree with each other.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsRun {
    /// Time of its first fix (s).
    pub since: f64,
    /// Fixes in it.
    pub count: u32,
    /// Mean innovation (fix minus filter position, m NED).
    pub mean: [f64; 3],
}

/// The latest GPS reset, while fixes may still undo it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LastReset {
    /// Time of the reset (s).
    pub t: f64,
    /// The shift it applied to the position (new minus old, m NED).
    pub shift: [f64; 3],
    /// Rejected fixes in a row that agree with the track before it.
    pub agree: u32,
}

/// The glitch tracker's state (part of every snapshot).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GlitchState {
    /// The current run of rejected fixes.
    pub run: Option<GpsRun>,
    /// The latest reset, within `revert_s`.
    pub last_reset: Option<LastReset>,
}

/// One GPS fix as the tracker sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixTest {
    /// Innovation: the fix minus the filter's position (m NED).
    pub d: Vector3<f64>,
    /// The fix's covariance (m^2).
    pub r: Matrix3<f64>,
    /// The innovation covariance, filter position plus fix (m^2).
    pub s: Matrix3<f64>,
}

/// What the tracker says to do with a rejected fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Leave it rejected.
    Reject,
    /// Reset the position onto it (a run of agreeing fixes over the
    /// window), with the run's mean innovation (m NED).
    Reset([f64; 3]),
    /// Undo the latest reset (the fixes agree with the track before it),
    /// with the shift that reset applied (m NED).
    Undo([f64; 3]),
}

/// `x^T a^-1 x`, or infinity when `a` is singular.
pub fn mahalanobis2(x: &Vector3<f64>, a: &Matrix3<f64>) -> f64 {
    a.try_inverse()
        .map_or(f64::INFINITY, |inv| x.dot(&(inv * x)))
}

impl GlitchState {
    /// A fix passed the gate: the run of rejections ends (the fixes agree
    /// with the filter), as does a count towards an undo.
    pub fn accepted(&mut self) {
        self.run = None;
        if let Some(l) = self.last_reset.as_mut() {
            l.agree = 0;
        }
    }

    /// A fix the gate rejected at time `t` (s): update the run and the undo
    /// count, and say what to do. `reset_after` is `[gates]
    /// gps_reset_after_s` (0: never reset), `gate` the gate's chi-square
    /// threshold for a 3-D fix.
    pub fn rejected(
        &mut self,
        t: f64,
        fix: &FixTest,
        cfg: &GpsGlitch,
        reset_after: f64,
        gate: f64,
    ) -> Verdict {
        if let Some(l) = self.last_reset.as_mut() {
            if t - l.t > cfg.revert_s {
                self.last_reset = None;
            } else {
                let before = fix.d + Vector3::from(l.shift);
                if mahalanobis2(&before, &fix.s) <= gate {
                    l.agree += 1;
                    if l.agree >= cfg.min_fixes {
                        let shift = l.shift;
                        self.last_reset = None;
                        self.run = None;
                        return Verdict::Undo(shift);
                    }
                } else {
                    l.agree = 0;
                }
            }
        }
        let thr = gate_threshold(cfg.cluster, 3);
        let run = match self.run {
            Some(mut run) => {
                let mean = Vector3::from(run.mean);
                let n = f64::from(run.count);
                let e = fix.d - mean;
                if mahalanobis2(&e, &(fix.r * (1.0 + 1.0 / n))) <= thr {
                    let m = mean + e / (n + 1.0);
                    run.mean = m.into();
                    run.count += 1;
                    run
                } else {
                    GpsRun {
                        since: t,
                        count: 1,
                        mean: fix.d.into(),
                    }
                }
            }
            None => GpsRun {
                since: t,
                count: 1,
                mean: fix.d.into(),
            },
        };
        self.run = Some(run);
        if reset_after > 0.0 && t - run.since >= reset_after && run.count >= cfg.min_fixes {
            self.run = None;
            return Verdict::Reset(run.mean);
        }
        Verdict::Reject
    }

    /// Record a reset made at `t` that shifted the position by `shift` (new
    /// minus old, m NED), so that the fixes that follow may undo it
    /// (nothing is kept when `revert_s` is 0).
    pub fn record_reset(&mut self, t: f64, shift: Vector3<f64>, cfg: &GpsGlitch) {
        self.last_reset = (cfg.revert_s > 0.0).then_some(LastReset {
            t,
            shift: shift.into(),
            agree: 0,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fix(d: [f64; 3]) -> FixTest {
        let r = Matrix3::from_diagonal(&Vector3::new(6.25, 6.25, 25.0));
        FixTest {
            d: Vector3::from(d),
            r,
            s: r + Matrix3::identity(),
        }
    }

    const GATE: f64 = 37.0;

    #[test]
    fn a_consistent_run_resets_after_the_window_and_a_jumping_one_never() {
        let cfg = GpsGlitch::default();
        let mut g = GlitchState::default();
        let mut out = Vec::new();
        for k in 0..=100 {
            out.push(g.rejected(k as f64 * 0.1, &fix([200.0, 0.0, 0.0]), &cfg, 10.0, GATE));
        }
        assert!(out[..100].iter().all(|v| *v == Verdict::Reject));
        assert_eq!(out[100], Verdict::Reset([200.0, 0.0, 0.0]));
        // alternating 200 m and 100 m jumps: each fix restarts the run
        let mut g = GlitchState::default();
        for k in 0..300 {
            let d = if k % 2 == 0 { 200.0 } else { 100.0 };
            let v = g.rejected(k as f64 * 0.1, &fix([d, 0.0, 0.0]), &cfg, 10.0, GATE);
            assert_eq!(v, Verdict::Reject, "fix {k}");
        }
    }

    #[test]
    fn fixes_back_on_the_old_track_undo_a_reset() {
        let cfg = GpsGlitch::default();
        let mut g = GlitchState::default();
        g.record_reset(10.0, Vector3::new(200.0, 0.0, 0.0), &cfg);
        // after the reset the good fixes are 200 m behind: -200 m innovation
        let mut v = Vec::new();
        for k in 0..cfg.min_fixes {
            v.push(g.rejected(
                20.0 + k as f64 * 0.1,
                &fix([-199.0, 1.0, 0.0]),
                &cfg,
                10.0,
                GATE,
            ));
        }
        assert!(v[..v.len() - 1].iter().all(|x| *x == Verdict::Reject));
        assert_eq!(*v.last().unwrap(), Verdict::Undo([200.0, 0.0, 0.0]));
        assert_eq!(g, GlitchState::default());
        // fixes elsewhere do not undo it, and nothing does after revert_s
        let mut g = GlitchState::default();
        g.record_reset(10.0, Vector3::new(200.0, 0.0, 0.0), &cfg);
        for k in 0..20 {
            let v = g.rejected(
                20.0 + k as f64 * 0.1,
                &fix([-100.0, 0.0, 0.0]),
                &cfg,
                10.0,
                GATE,
            );
            assert_eq!(v, Verdict::Reject);
        }
        let v = g.rejected(71.0, &fix([-200.0, 0.0, 0.0]), &cfg, 10.0, GATE);
        assert_eq!(v, Verdict::Reject);
        assert!(g.last_reset.is_none());
    }
}
