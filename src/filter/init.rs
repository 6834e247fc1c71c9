//! The initial state of a filter (mission-log-format.md, "Initial state"):
//! from the first truth row with the configured uncertainty (`--init truth`,
//! as the chapter's study does), or from the sensors (`--init sensors`): the
//! first GPS fix (or a least-squares fix from the first pseudo-range epoch),
//! compass roll and pitch with the heading from the field, and the DVL
//! velocity by inverting the beams.

use nalgebra::{Matrix3, SMatrix, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::config::InitialSigmas;
use crate::attitude::{
    quat_from_euler, quat_from_rotvec, quat_mul, quat_normalize, rot_euler, wrap_angle, Quat,
};
use crate::log::{CompassRow, DvlRow, GpsFixRow, GpsRow, MissionMeta, TruthRow};
use crate::sensors::dvl::{dvl_invert, DvlGeometry};
use crate::sensors::gps::solve_pseudorange_fix;
use crate::{Error, Result};

/// A filter's starting point: the state and the covariance of its error
/// `[dv_body (m/s), dp_ned (m), dtheta (rad, body frame)]` (the same error as
/// [`crate::filter::api::Estimate::cov_nav`]). Bias states, where a filter
/// has them, start at zero with `[initial]`'s bias sigmas.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InitialState {
    /// Time (s).
    pub t: f64,
    /// NED position (m).
    pub pos: Vector3<f64>,
    /// Attitude, unit quaternion body -> NED.
    pub q: Quat<f64>,
    /// Body velocity (m/s).
    pub vel: Vector3<f64>,
    /// Error covariance, `[dv, dp, dtheta]` (see the type docs).
    pub cov: SMatrix<f64, 9, 9>,
}

fn diag9(sv: Vector3<f64>, sp: Vector3<f64>, sa: Vector3<f64>) -> SMatrix<f64, 9, 9> {
    let mut d = nalgebra::SVector::<f64, 9>::zeros();
    for i in 0..3 {
        d[i] = sv[i] * sv[i];
        d[3 + i] = sp[i] * sp[i];
        d[6 + i] = sa[i] * sa[i];
    }
    SMatrix::from_diagonal(&d)
}

impl InitialState {
    /// The state as an [`Estimate`](super::api::Estimate) (what a filter reports before its
    /// first step), with effective sample size `ess` (particle filters).
    pub fn estimate(&self, ess: Option<f64>) -> super::api::Estimate {
        super::api::Estimate {
            t: self.t,
            pos: self.pos,
            q: self.q,
            vel: self.vel,
            cov_pos: Matrix3::from_fn(|a, b| self.cov[(3 + a, 3 + b)]),
            cov_vel: Matrix3::from_fn(|a, b| self.cov[(a, b)]),
            cov_nav: Some(self.cov),
            ess,
            gyro_bias: None,
            accel_bias: None,
        }
    }

    /// From a truth row with `[initial]`'s sigmas (the state equals truth).
    pub fn from_truth(row: &TruthRow, sig: &InitialSigmas) -> Self {
        InitialState {
            t: row.t,
            pos: Vector3::from(row.pos),
            q: quat_normalize(&nalgebra::Vector4::from(row.q)),
            vel: Vector3::from(row.vel),
            cov: diag9(
                Vector3::repeat(sig.sigma_vel),
                Vector3::repeat(sig.sigma_pos),
                Vector3::repeat(sig.sigma_att),
            ),
        }
    }

    /// From a truth row with an error drawn from the configured covariance
    /// (so that the initial error is consistent with it, for NEES studies):
    /// `v + sigma_vel n`, `p + sigma_pos n`, `q (x) exp(sigma_att n)`.
    pub fn from_truth_perturbed<R: Rng + ?Sized>(
        row: &TruthRow,
        sig: &InitialSigmas,
        rng: &mut R,
    ) -> Self {
        let mut s = Self::from_truth(row, sig);
        let mut n3 = || {
            Vector3::new(
                StandardNormal.sample(rng),
                StandardNormal.sample(rng),
                StandardNormal.sample(rng),
            )
        };
        s.vel += n3() * sig.sigma_vel;
        s.pos += n3() * sig.sigma_pos;
        s.q = quat_normalize(&quat_mul(&s.q, &quat_from_rotvec(&(n3() * sig.sigma_att))));
        s
    }

    /// From the sensors: the first of each stream given (empty slices are
    /// allowed where another stream can stand in). Position: the first fix
    /// (its sigmas), else a least-squares fix from the first pseudo-range
    /// epoch (>= 4 satellites; sigma from the geometry); attitude: the first
    /// compass row's roll and pitch, heading from its field (see
    /// [`heading_from_field`]); velocity: the first DVL row inverted (zero
    /// with `[initial] sigma_vel` when there is none). The time is the latest
    /// of the samples used, so none of them lies in the filter's future.
    pub fn from_sensors(
        fixes: &[GpsFixRow],
        gps: &[GpsRow],
        compass: &[CompassRow],
        dvl: &[DvlRow],
        meta: &MissionMeta,
        sig: &InitialSigmas,
    ) -> Result<Self> {
        // position
        let (t_pos, pos, sp) = if let Some(f) =
            fixes.iter().find(|f| finite(&f.pos) && f.t.is_finite())
        {
            let fm = meta.gps_fix;
            let sh = if f.sigma_h > 0.0 {
                f.sigma_h
            } else {
                fm.map_or(sig.sigma_pos, |m| m.sigma_h)
            };
            let sv = if f.sigma_v > 0.0 {
                f.sigma_v
            } else {
                fm.map_or(sig.sigma_pos, |m| m.sigma_v)
            };
            (f.t, Vector3::from(f.pos), Vector3::new(sh, sh, sv))
        } else if let Some(t0) = gps.first().map(|r| r.t) {
            let rows: Vec<&GpsRow> = gps.iter().take_while(|r| r.t == t0).collect();
            let sats: Vec<Vector3<f64>> = rows.iter().map(|r| Vector3::from(r.sat_pos)).collect();
            let prs: Vec<f64> = rows.iter().map(|r| r.pr).collect();
            let (p, _clock) = solve_pseudorange_fix(&sats, &prs, &Vector3::zeros())?;
            let s = meta.gps.map_or(sig.sigma_pos, |g| g.sigma_pr);
            (t0, p, Vector3::repeat(s * 2.0))
        } else {
            return Err(Error::param(
                "init",
                "--init sensors needs a GPS fix or a pseudo-range epoch; the log has neither",
            ));
        };
        // attitude
        let c = compass
            .iter()
            .find(|c| {
                c.roll.is_finite() && c.pitch.is_finite() && finite(&c.field) && c.t.is_finite()
            })
            .ok_or_else(|| {
                Error::param(
                    "init",
                    "--init sensors needs a compass row; the log has none",
                )
            })?;
        let b_ned = Vector3::from(meta.field.b_ned);
        let psi = heading_from_field(c.roll, c.pitch, &Vector3::from(c.field), &b_ned)?;
        let q = quat_from_euler(c.roll, c.pitch, psi);
        let cm = meta.compass;
        let s_tilt = cm.map_or(sig.sigma_att, |m| m.sigma_tilt);
        let b_h = (b_ned[0] * b_ned[0] + b_ned[1] * b_ned[1]).sqrt();
        let s_head = cm.map_or(sig.sigma_att, |m| {
            (m.sigma_field / b_h.max(1e-3)).hypot(m.sigma_tilt)
        });
        // velocity
        let (t_vel, vel, svel) = match (
            dvl.iter().find(|d| finite(&d.beams) && d.t.is_finite()),
            meta.dvl,
        ) {
            (Some(d), Some(dm)) => {
                let geom = DvlGeometry::try_from(&dm)?;
                let v = dvl_invert(&geom, &nalgebra::Vector4::from(d.beams));
                let cv = geom.velocity_covariance(dm.sigma);
                let sv = cv.diagonal().map(|x| x.sqrt());
                (d.t, v, sv)
            }
            _ => (
                f64::NEG_INFINITY,
                Vector3::zeros(),
                Vector3::repeat(sig.sigma_vel),
            ),
        };
        let t = t_pos.max(c.t).max(t_vel);
        Ok(InitialState {
            t,
            pos,
            q,
            vel,
            cov: diag9(svel, sp, Vector3::new(s_tilt, s_tilt, s_head)),
        })
    }

    /// The position covariance block (m^2).
    pub fn cov_pos(&self) -> Matrix3<f64> {
        self.cov.fixed_view::<3, 3>(3, 3).into_owned()
    }

    /// Check that every number is finite and the covariance is positive
    /// definite.
    pub fn validate(&self) -> Result<()> {
        let all = self
            .pos
            .iter()
            .chain(self.q.iter())
            .chain(self.vel.iter())
            .chain(self.cov.iter())
            .chain(std::iter::once(&self.t));
        if !all.into_iter().all(|x| x.is_finite()) {
            return Err(Error::param("init", "initial state has non-finite values"));
        }
        if self.cov.cholesky().is_none() {
            return Err(Error::param(
                "init",
                "initial covariance is not positive definite",
            ));
        }
        Ok(())
    }
}

fn finite(a: &[f64]) -> bool {
    a.iter().all(|x| x.is_finite())
}

/// The heading (yaw, rad, in (-pi, pi]) that rotates the field measured in
/// the body frame `b_body` onto the NED field `b_ned`, given roll and pitch
/// (rad): de-rotate the tilt, `m = Ry(theta) Rx(phi) b_body` (the field in the
/// heading-only frame), then `psi = atan2(B_e, B_n) - atan2(m_y, m_x)`, since
/// `B_ned = Rz(psi) m`. Errors when either horizontal field is zero.
pub fn heading_from_field(
    roll: f64,
    pitch: f64,
    b_body: &Vector3<f64>,
    b_ned: &Vector3<f64>,
) -> Result<f64> {
    let m = rot_euler(roll, pitch, 0.0) * b_body;
    let hm = m[0].hypot(m[1]);
    let hb = b_ned[0].hypot(b_ned[1]);
    if !(hm > 1e-9 && hb > 1e-9) {
        return Err(Error::param(
            "compass",
            "horizontal field is zero: heading cannot be found from the field",
        ));
    }
    Ok(wrap_angle(b_ned[1].atan2(b_ned[0]) - m[1].atan2(m[0])))
}
