//! The unscented Kalman filter, (54)-(66), on the chapter's 10-state model
//! `[v_body, p_ned, q]` (12), with van der Merwe's scaled sigma points
//! (`[ukf] alpha, beta, kappa`) and additive noise ([`super::ut`]). Each
//! sigma point is propagated by the same RK4 step as the EKF (its quaternion
//! normalised (14)); the mean quaternion is renormalised and the covariance
//! mapped through the normalisation after every step ([`super::ten_state`]).
//! Sigma points are redrawn from the current mean and covariance for each
//! update, so measurements may arrive between IMU steps.

use super::common::{imu_input, note_gap, update, Applied, Book, KalmanCore, NavSetup, StateReset};
use super::linalg::{ensure_positive_definite, Gated};
use super::meas::NavObs;
use super::nav_model::{process_noise, step, NavVec, IP, NX};
use super::ten_state::{variance_floor, TenState};
use super::ut::{ukf_predict, ukf_update, SigmaWeights};
use crate::filter::api::{Estimate, Filter, FilterStats, Measurement, Snapshot, UpdateOutcome};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::log::{ImuRow, MissionMeta};
use crate::{Error, Result};

const SNAPSHOT_VERSION: u32 = 1;

/// The UKF. Build it with [`Ukf::new`]; drive it through [`Filter`].
#[derive(Debug, Clone)]
pub struct Ukf {
    setup: NavSetup,
    weights: SigmaWeights,
    s: TenState,
}

impl Ukf {
    /// A UKF starting at `init`, with the sensor figures of `meta` (never its
    /// truth) and the parameters of `cfg` (`[ukf]` for the sigma points).
    pub fn new(init: &InitialState, meta: &MissionMeta, cfg: &FilterConfig) -> Result<Self> {
        let setup = NavSetup::new(meta, cfg)?;
        let u = cfg.ukf;
        let weights = SigmaWeights::merwe(NX, u.alpha, u.beta, u.kappa)?;
        let s = TenState::new(init, &setup)?;
        Ok(Ukf { setup, weights, s })
    }

    /// The 10-state mean `[v_body, p_ned, q]`.
    pub fn state(&self) -> &NavVec {
        &self.s.x
    }

    /// The 10x10 covariance.
    pub fn covariance(&self) -> &nalgebra::SMatrix<f64, 10, 10> {
        &self.s.p
    }

    /// Make the covariance factorisable before drawing sigma points
    /// (counted as a recovery when it was not).
    fn guard(&mut self, what: &str) {
        let g = self.setup.cfg.guards;
        if ensure_positive_definite(&mut self.s.p, &variance_floor(), g.recovery_inflation) {
            let t = self.s.book.t;
            self.s.book.stats.covariance_recoveries += 1;
            self.s
                .book
                .stats
                .note(format!("UKF {what} at t = {t}: covariance not positive definite; reset to its inflated diagonal"));
        }
    }
}

impl KalmanCore for Ukf {
    fn setup(&self) -> &NavSetup {
        &self.setup
    }
    fn book(&mut self) -> &mut Book {
        &mut self.s.book
    }
    fn position_covariance(&self) -> nalgebra::Matrix3<f64> {
        self.s.p.fixed_view::<3, 3>(IP, IP).into_owned()
    }
    fn nav_state(&self) -> NavVec {
        self.s.x
    }
    fn apply_obs<const M: usize, O: NavObs<M>>(&mut self, o: &O, threshold: f64) -> Applied {
        self.guard("update");
        let x = self.s.x;
        let h = |xi: &NavVec| o.h(xi);
        let res = |a: &nalgebra::SVector<f64, M>, b: &nalgebra::SVector<f64, M>| o.residual(a, b);
        match ukf_update(
            &x,
            &self.s.p,
            &o.z(),
            &o.r(),
            &self.weights,
            &h,
            &res,
            threshold,
        ) {
            Gated::Apply { dx, p, nis } => {
                self.s.commit(x + dx, p, &self.setup, "UKF update");
                Applied::Accepted(nis)
            }
            Gated::Reject { nis } => Applied::Rejected(nis),
            Gated::Singular => Applied::Singular,
        }
    }
    fn reset(&mut self, r: &StateReset) {
        self.s.reset(r, self.setup.cfg.guards.quat_radial_sigma);
    }
}

impl Filter for Ukf {
    fn name(&self) -> &str {
        "ukf"
    }

    fn time(&self) -> f64 {
        self.s.book.t
    }

    fn predict(&mut self, imu: &ImuRow, dt: f64) -> Result<()> {
        let u = imu_input(imu, dt, &mut self.s.book.stats)?;
        if dt > 0.0 {
            self.guard("prediction");
            let st = &self.setup;
            let x = self.s.x;
            let pr = &st.cfg.process;
            let q = process_noise(
                &x,
                st.psd_accel,
                st.psd_gyro,
                pr.vel_random_walk,
                pr.pos_random_walk,
                dt,
            );
            let g = st.g;
            let f = |xi: &NavVec| step(xi, &u, g, dt);
            let (xm, pm) = ukf_predict(&x, &self.s.p, &q, &self.weights, &f).ok_or_else(|| {
                Error::Other("UKF prediction: covariance not factorisable after the guard".into())
            })?;
            self.s.commit(xm, pm, &self.setup, "UKF prediction");
        }
        self.s.book.t += dt;
        self.s.book.stats.predictions += 1;
        Ok(())
    }

    fn predict_across(&mut self, imu: &[(ImuRow, f64)], from: f64, to: f64) -> Result<()> {
        let (saved, gap) = self.setup.sensors.begin_gap(from, to)?;
        if gap {
            note_gap(&mut self.s.book, from, to);
        }
        let r = self.predict_batch(imu);
        self.setup.sensors.end_gap(saved);
        r
    }

    fn update(&mut self, m: &Measurement<'_>) -> Result<UpdateOutcome> {
        update(self, m)
    }

    fn estimate(&self) -> Estimate {
        self.s.estimate()
    }

    fn stats(&self) -> &FilterStats {
        &self.s.book.stats
    }

    fn snapshot(&self) -> Result<Snapshot> {
        Snapshot::new("ukf", SNAPSHOT_VERSION, &self.s)
    }

    fn restore(&mut self, s: &Snapshot) -> Result<()> {
        self.s = s.payload("ukf", SNAPSHOT_VERSION)?;
        Ok(())
    }

    fn fork(&self) -> Result<Box<dyn Filter>> {
        Ok(Box::new(self.clone()))
    }
}
