//! The extended Kalman filter, (46)-(53), on the chapter's 10-state model
//! `[v_body, p_ned, q]` (12) with the IMU as the process input
//! ([`super::nav_model`]). The mean is propagated by RK4 with the IMU sample
//! held, the covariance by `F = I + A dt + (A dt)^2/2` with the analytic
//! Jacobian `A`; updates are Joseph-form and gated
//! ([`super::linalg::kalman_update`]); the quaternion is normalised (14)
//! after each step with its covariance mapped ([`super::ten_state`]).

use super::common::{imu_input, note_gap, update, Applied, Book, KalmanCore, NavSetup, StateReset};
use super::linalg::{kalman_update, predict_covariance, Gated};
use super::meas::NavObs;
use super::nav_model::{discretize, jacobian, process_noise, step, NavVec, IP};
use super::ten_state::TenState;
use crate::filter::api::{Estimate, Filter, FilterStats, Measurement, Snapshot, UpdateOutcome};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::log::{ImuRow, MissionMeta};
use crate::Result;

const SNAPSHOT_VERSION: u32 = 1;

/// The EKF. Build it with [`Ekf::new`]; drive it through [`Filter`].
#[derive(Debug, Clone)]
pub struct Ekf {
    setup: NavSetup,
    s: TenState,
}

impl Ekf {
    /// An EKF starting at `init`, with the sensor figures of `meta` (never its
    /// truth) and the parameters of `cfg`.
    pub fn new(init: &InitialState, meta: &MissionMeta, cfg: &FilterConfig) -> Result<Self> {
        let setup = NavSetup::new(meta, cfg)?;
        let s = TenState::new(init, &setup)?;
        Ok(Ekf { setup, s })
    }

    /// The 10-state mean `[v_body, p_ned, q]`.
    pub fn state(&self) -> &NavVec {
        &self.s.x
    }

    /// The 10x10 covariance.
    pub fn covariance(&self) -> &nalgebra::SMatrix<f64, 10, 10> {
        &self.s.p
    }
}

impl KalmanCore for Ekf {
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
        let x = self.s.x;
        let h = o.jacobian(&x);
        let nu = o.residual(&o.z(), &o.h(&x));
        match kalman_update(&self.s.p, &h, &o.r(), &nu, threshold) {
            Gated::Apply { dx, p, nis } => {
                self.s.commit(x + dx, p, &self.setup, "EKF update");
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

impl Filter for Ekf {
    fn name(&self) -> &str {
        "ekf"
    }

    fn time(&self) -> f64 {
        self.s.book.t
    }

    fn predict(&mut self, imu: &ImuRow, dt: f64) -> Result<()> {
        let u = imu_input(imu, dt, &mut self.s.book.stats)?;
        if dt > 0.0 {
            let st = &self.setup;
            let x = self.s.x;
            let f = discretize(&jacobian(&x, &u, st.g), dt);
            let pr = &st.cfg.process;
            let q = process_noise(
                &x,
                st.psd_accel,
                st.psd_gyro,
                pr.vel_random_walk,
                pr.pos_random_walk,
                dt,
            );
            let x_new = step(&x, &u, st.g, dt);
            let p_new = predict_covariance(&self.s.p, &f, &q);
            self.s.commit(x_new, p_new, &self.setup, "EKF prediction");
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
        Snapshot::new("ekf", SNAPSHOT_VERSION, &self.s)
    }

    fn restore(&mut self, s: &Snapshot) -> Result<()> {
        self.s = s.payload("ekf", SNAPSHOT_VERSION)?;
        Ok(())
    }

    fn fork(&self) -> Result<Box<dyn Filter>> {
        Ok(Box::new(self.clone()))
    }
}
