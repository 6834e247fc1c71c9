//! The Kalman filters: EKF (46)-(53) and UKF (54)-(66) on the chapter's
//! 10-state model, and the 15-state error-state EKF with bias states.
//!
//! | file | content |
//! |---|---|
//! | [`linalg`] | Joseph-form gated update, symmetry, PD guard (generic sizes) |
//! | [`ut`] | unscented transform, Merwe sigma points, UKF predict/update (generic) |
//! | [`chi2`] | chi-square CDF and quantile; gates in sigmas |
//! | [`nav_model`] | the 10-state process model, its Jacobian and noise, the quaternion's covariance |
//! | [`meas`] | per-sensor measurement models and Jacobians (h(x) from [`crate::sensors`]) |
//! | [`common`] | setup from mission.toml, measurement dispatch, rejection resets |
//! | [`glitch`] | the GPS glitch tracker (runs of agreeing fixes, undo), shared with the particle filters |
//! | [`ten_state`] | the state the EKF and UKF share |
//! | [`ekf`], [`ukf`], [`eskf`] | the filters |

pub mod chi2;
pub mod common;
pub mod ekf;
pub mod eskf;
pub mod glitch;
pub mod linalg;
pub mod meas;
pub mod nav_model;
pub mod ten_state;
pub mod ut;

pub use ekf::Ekf;
pub use eskf::Eskf;
pub use ukf::Ukf;
pub mod ukf;

use crate::filter::api::Filter;
use crate::filter::config::FilterConfig;
use crate::filter::init::InitialState;
use crate::log::MissionMeta;
use crate::{Error, Result};

/// The Kalman filter names [`build`] accepts.
pub const NAMES: [&str; 3] = ["ekf", "ukf", "eskf"];

/// Build the Kalman filter `name` (`ekf`, `ukf` or `eskf`).
pub fn build(
    name: &str,
    init: &InitialState,
    meta: &MissionMeta,
    cfg: &FilterConfig,
) -> Result<Box<dyn Filter>> {
    Ok(match name {
        "ekf" => Box::new(Ekf::new(init, meta, cfg)?),
        "ukf" => Box::new(Ukf::new(init, meta, cfg)?),
        "eskf" => Box::new(Eskf::new(init, meta, cfg)?),
        other => {
            return Err(Error::param(
                "filter",
                format!("got `{other}`; expected one of ekf, ukf, eskf"),
            ))
        }
    })
}
