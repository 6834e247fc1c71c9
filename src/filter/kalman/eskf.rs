//! The error-state EKF with gyro and accelerometer bias states (Sola 2017,
//! "Quaternion kinematics for the error-state Kalman filter", sections 5-7;
//! the structure of PX4's EKF2), on the chapter's body-velocity model.
//!
//! Nominal state: `v_body, p_ned, q, b_g, b_a`, propagated by the same RK4
//! step as the EKF with the bias-corrected IMU (`f - b_a`, `omega - b_g`).
//! Error state (15): `dx = [dv, dp, dtheta, db_g, db_a]`, with the true state
//! `v + dv`, `p + dp`, `q (x) exp(dtheta)` (local, body-frame attitude error),
//! `b + db`. Linearising the model (true IMU `f_m - b_a - n_a`,
//! `omega_m - b_g - n_g`):
//!
//! ```text
//! dv_dot     = -[w]x dv + [R^T g]x dtheta - [v]x db_g - db_a - n_a - [v]x n_g
//! dp_dot     = R dv - R [v]x dtheta
//! dtheta_dot = -[w]x dtheta - db_g - n_g
//! db_g_dot   = n_bg,   db_a_dot = n_ba        (random walks)
//! ```
//!
//! Updates use `H = (dh/dx) X` with `X = d x_true / d dx` (`dq/dtheta =
//! T_q(q)`, Sola 6.1.1), Joseph form and gates; the error is then injected
//! (`q <- q (x) exp(dtheta)`, Sola 6.2) and the covariance reset,
//! `P <- G P G^T` with `G = diag(I, I, I - [dtheta/2]x, I, I)` (Sola 6.3).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::common::{imu_input, note_gap, update, Applied, Book, KalmanCore, NavSetup, StateReset};
use super::linalg::{
    ensure_positive_definite, kalman_update, predict_covariance, reset_block, Gated,
};
use super::meas::NavObs;
use super::nav_model::{discretize, join, split, step, ImuInput, NavVec, IP, IQ, NX};
use crate::attitude::{quat_from_rotvec, quat_mul, quat_normalize, rot_quat, skew, t_quat};
use crate::filter::api::{Estimate, Filter, FilterStats, Measurement, Snapshot, UpdateOutcome};
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::log::{ImuRow, MissionMeta};
use crate::Result;

/// Number of error states.
pub const NE: usize = 15;
/// An error-state vector.
pub type ErrVec = SVector<f64, NE>;
/// A 15x15 matrix.
pub type ErrMat = SMatrix<f64, NE, NE>;
const EV: usize = 0;
const EP: usize = 3;
const ETH: usize = 6;
const EBG: usize = 9;
const EBA: usize = 12;
const SNAPSHOT_VERSION: u32 = 1;

/// The filter's state (its snapshot payload).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct EskfState {
    book: Book,
    /// Nominal `[v_body, p_ned, q]`.
    x: NavVec,
    /// Gyro bias (rad/s).
    bg: Vector3<f64>,
    /// Accelerometer bias (m/s^2).
    ba: Vector3<f64>,
    /// Error-state covariance.
    p: ErrMat,
}

/// The error-state EKF. Build it with [`Eskf::new`]; drive it through
/// [`Filter`].
#[derive(Debug, Clone)]
pub struct Eskf {
    setup: NavSetup,
    s: EskfState,
}

fn floor() -> ErrVec {
    let mut f = ErrVec::zeros();
    for i in 0..3 {
        f[EV + i] = 1e-6;
        f[EP + i] = 1e-2;
        f[ETH + i] = 1e-8;
        f[EBG + i] = 1e-10;
        f[EBA + i] = 1e-8;
    }
    f
}

/// The error-state Jacobian `A` (see the module docs) at the nominal state
/// with the bias-corrected input `u`.
pub fn error_jacobian(x: &NavVec, u: &ImuInput, g: f64) -> ErrMat {
    let (v, _, q) = split(x);
    let r = rot_quat(&q);
    let i3 = Matrix3::identity();
    let mut a = ErrMat::zeros();
    a.fixed_view_mut::<3, 3>(EV, EV).copy_from(&(-skew(&u.w)));
    a.fixed_view_mut::<3, 3>(EV, ETH)
        .copy_from(&skew(&(r.transpose() * Vector3::new(0.0, 0.0, g))));
    a.fixed_view_mut::<3, 3>(EV, EBG).copy_from(&(-skew(&v)));
    a.fixed_view_mut::<3, 3>(EV, EBA).copy_from(&(-i3));
    a.fixed_view_mut::<3, 3>(EP, EV).copy_from(&r);
    a.fixed_view_mut::<3, 3>(EP, ETH)
        .copy_from(&(-r * skew(&v)));
    a.fixed_view_mut::<3, 3>(ETH, ETH).copy_from(&(-skew(&u.w)));
    a.fixed_view_mut::<3, 3>(ETH, EBG).copy_from(&(-i3));
    a
}

/// `X = d x_true / d dx` (10x15): identity on velocity and position,
/// `T_q(q)` from `dtheta` to the quaternion.
pub fn error_to_state(q: &crate::attitude::Quat<f64>) -> SMatrix<f64, NX, NE> {
    let mut m = SMatrix::<f64, NX, NE>::zeros();
    m.fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&SMatrix::<f64, 6, 6>::identity());
    m.fixed_view_mut::<4, 3>(IQ, ETH).copy_from(&t_quat(q));
    m
}

impl Eskf {
    /// An error-state EKF starting at `init` (biases zero with `[initial]`'s
    /// bias sigmas), with the sensor figures of `meta` (never its truth) and
    /// the parameters of `cfg`.
    pub fn new(init: &InitialState, meta: &MissionMeta, cfg: &FilterConfig) -> Result<Self> {
        let setup = NavSetup::new(meta, cfg)?;
        init.validate()?;
        let mut p = ErrMat::zeros();
        p.fixed_view_mut::<9, 9>(0, 0).copy_from(&init.cov);
        for i in 0..3 {
            p[(EBG + i, EBG + i)] = cfg.initial.sigma_gyro_bias.powi(2);
            p[(EBA + i, EBA + i)] = cfg.initial.sigma_accel_bias.powi(2);
        }
        let s = EskfState {
            book: Book {
                t: init.t,
                ..Book::default()
            },
            x: join(&init.vel, &init.pos, &quat_normalize(&init.q)),
            bg: Vector3::zeros(),
            ba: Vector3::zeros(),
            p,
        };
        Ok(Eskf { setup, s })
    }

    /// The nominal `[v_body, p_ned, q]`.
    pub fn state(&self) -> &NavVec {
        &self.s.x
    }

    /// The error-state covariance (15x15).
    pub fn covariance(&self) -> &ErrMat {
        &self.s.p
    }

    fn guard(&mut self, what: &str) {
        let g = self.setup.cfg.guards;
        if ensure_positive_definite(&mut self.s.p, &floor(), g.recovery_inflation) {
            let t = self.s.book.t;
            self.s.book.stats.covariance_recoveries += 1;
            self.s.book.stats.note(format!(
                "ESKF {what} at t = {t}: covariance not positive definite; reset to its inflated diagonal"
            ));
        }
    }

    /// `Q = G Qc G^T dt` for the noise inputs `[n_a, n_g, n_bg, n_ba]`, with
    /// `G` rows `dv: [-I, -[v]x, 0, 0]`, `dtheta: [0, -I, 0, 0]`,
    /// `db_g: [0, 0, I, 0]`, `db_a: [0, 0, 0, I]`, written out by blocks:
    /// `Q_vv = psd_a I - psd_g [v]x^2`, `Q_vtheta = psd_g [v]x`,
    /// `Q_thetatheta = psd_g I`, bias random walks on the diagonal.
    fn process_noise(&self, dt: f64) -> ErrMat {
        let st = &self.setup;
        let pr = &st.cfg.process;
        let (v, _, _) = split(&self.s.x);
        let i3 = Matrix3::identity();
        let sv = skew(&v);
        let mut q = ErrMat::zeros();
        let vv = i3 * (st.psd_accel + pr.vel_random_walk.powi(2)) - sv * sv * st.psd_gyro;
        q.fixed_view_mut::<3, 3>(EV, EV).copy_from(&vv);
        q.fixed_view_mut::<3, 3>(EV, ETH)
            .copy_from(&(sv * st.psd_gyro));
        q.fixed_view_mut::<3, 3>(ETH, EV)
            .copy_from(&(sv.transpose() * st.psd_gyro));
        q.fixed_view_mut::<3, 3>(ETH, ETH)
            .copy_from(&(i3 * st.psd_gyro));
        q.fixed_view_mut::<3, 3>(EP, EP)
            .copy_from(&(i3 * pr.pos_random_walk.powi(2)));
        q.fixed_view_mut::<3, 3>(EBG, EBG)
            .copy_from(&(i3 * pr.gyro_bias_random_walk.powi(2)));
        q.fixed_view_mut::<3, 3>(EBA, EBA)
            .copy_from(&(i3 * pr.accel_bias_random_walk.powi(2)));
        q * dt
    }

    /// Inject an error-state correction into the nominal state and reset the
    /// covariance (Sola 6.2, 6.3).
    fn inject(&mut self, dx: &ErrVec, p: ErrMat) {
        let (v, pos, q) = split(&self.s.x);
        let dth = dx.fixed_rows::<3>(ETH).into_owned();
        let v = v + dx.fixed_rows::<3>(EV);
        let pos = pos + dx.fixed_rows::<3>(EP);
        let q = quat_normalize(&quat_mul(&q, &quat_from_rotvec(&dth)));
        let x = join(&v, &pos, &q);
        let bg = self.s.bg + dx.fixed_rows::<3>(EBG);
        let ba = self.s.ba + dx.fixed_rows::<3>(EBA);
        if !(x
            .iter()
            .chain(bg.iter())
            .chain(ba.iter())
            .all(|c| c.is_finite()))
        {
            self.s.book.stats.covariance_recoveries += 1;
            let t = self.s.book.t;
            self.s.book.stats.note(format!(
                "ESKF update at t = {t} gave a non-finite state: update dropped"
            ));
            return;
        }
        // P <- G P G^T with G = I but for the attitude block (rows, then columns)
        let gt = Matrix3::identity() - skew(&(dth * 0.5));
        let mut p = p;
        let rows = gt * p.fixed_rows::<3>(ETH);
        p.fixed_rows_mut::<3>(ETH).copy_from(&rows);
        let cols = p.fixed_columns::<3>(ETH) * gt.transpose();
        p.fixed_columns_mut::<3>(ETH).copy_from(&cols);
        super::linalg::symmetrize(&mut p);
        self.s.x = x;
        self.s.bg = bg;
        self.s.ba = ba;
        self.s.p = p;
        self.guard("update");
    }
}

impl KalmanCore for Eskf {
    fn setup(&self) -> &NavSetup {
        &self.setup
    }
    fn book(&mut self) -> &mut Book {
        &mut self.s.book
    }
    fn position_covariance(&self) -> nalgebra::Matrix3<f64> {
        self.s.p.fixed_view::<3, 3>(EP, EP).into_owned()
    }
    fn nav_state(&self) -> NavVec {
        self.s.x
    }
    fn apply_obs<const M: usize, O: NavObs<M>>(&mut self, o: &O, threshold: f64) -> Applied {
        let x = self.s.x;
        let (_, _, q) = split(&x);
        let h: SMatrix<f64, M, NE> = o.jacobian(&x) * error_to_state(&q);
        let nu = o.residual(&o.z(), &o.h(&x));
        match kalman_update(&self.s.p, &h, &o.r(), &nu, threshold) {
            Gated::Apply { dx, p, nis } => {
                self.inject(&dx, p);
                Applied::Accepted(nis)
            }
            Gated::Reject { nis } => Applied::Rejected(nis),
            Gated::Singular => Applied::Singular,
        }
    }
    fn reset(&mut self, r: &StateReset) {
        match *r {
            StateReset::Position(pos, cov) => {
                self.s.x.fixed_rows_mut::<3>(IP).copy_from(&pos);
                reset_block(&mut self.s.p, EP, &cov);
            }
            StateReset::Velocity(v, cov) => {
                self.s.x.fixed_rows_mut::<3>(0).copy_from(&v);
                reset_block(&mut self.s.p, EV, &cov);
            }
            StateReset::Depth(z, var) => {
                self.s.x[IP + 2] = z;
                reset_block(&mut self.s.p, EP + 2, &nalgebra::Matrix1::new(var));
            }
            StateReset::Attitude(q, cov) => {
                self.s
                    .x
                    .fixed_rows_mut::<4>(IQ)
                    .copy_from(&quat_normalize(&q));
                reset_block(&mut self.s.p, ETH, &cov);
            }
        }
    }
}

impl Filter for Eskf {
    fn name(&self) -> &str {
        "eskf"
    }

    fn time(&self) -> f64 {
        self.s.book.t
    }

    fn predict(&mut self, imu: &ImuRow, dt: f64) -> Result<()> {
        let raw = imu_input(imu, dt, &mut self.s.book.stats)?;
        if dt > 0.0 {
            let u = ImuInput {
                f: raw.f - self.s.ba,
                w: raw.w - self.s.bg,
            };
            let g = self.setup.g;
            let f = discretize(&error_jacobian(&self.s.x, &u, g), dt);
            let q = self.process_noise(dt);
            let x_new = step(&self.s.x, &u, g, dt);
            if x_new.iter().all(|c| c.is_finite()) {
                self.s.x = x_new;
                self.s.p = predict_covariance(&self.s.p, &f, &q);
            } else {
                self.s.book.stats.covariance_recoveries += 1;
                let t = self.s.book.t;
                self.s.book.stats.note(format!(
                    "ESKF prediction at t = {t} gave a non-finite state: step dropped"
                ));
            }
            self.guard("prediction");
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
        let (v, p, q) = split(&self.s.x);
        Estimate {
            t: self.s.book.t,
            pos: p,
            q,
            vel: v,
            cov_pos: self.s.p.fixed_view::<3, 3>(EP, EP).into_owned(),
            cov_vel: self.s.p.fixed_view::<3, 3>(EV, EV).into_owned(),
            cov_nav: Some(self.s.p.fixed_view::<9, 9>(0, 0).into_owned()),
            ess: None,
            gyro_bias: Some(self.s.bg),
            accel_bias: Some(self.s.ba),
        }
    }

    fn stats(&self) -> &FilterStats {
        &self.s.book.stats
    }

    fn snapshot(&self) -> Result<Snapshot> {
        Snapshot::new("eskf", SNAPSHOT_VERSION, &self.s)
    }

    fn restore(&mut self, s: &Snapshot) -> Result<()> {
        self.s = s.payload("eskf", SNAPSHOT_VERSION)?;
        Ok(())
    }

    fn fork(&self) -> Result<Box<dyn Filter>> {
        Ok(Box::new(self.clone()))
    }
}
