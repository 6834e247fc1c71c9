//! Scenarios: the chapter's seed mission, the short `quick` mission for
//! tests, and user scenarios read from a TOML file. A scenario is the planned
//! path (waypoints with depth and speed), the sensor figures written into
//! `mission.toml`, the case-2 IMU biases and the noise seed.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::log::MissionMeta;
use crate::vehicle::{validate_plan, RasterSpec, Waypoint};
use crate::{Error, Result};

/// Which IMU the simulated vehicle carries (SPEC, "The seed scenario").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Case {
    /// Case 1: ideal IMU, Gaussian noise only.
    Ideal,
    /// Case 2: gyro and accelerometer biases (default 0.01 rad/s, 0.01 m/s^2).
    Biased,
}

impl Case {
    /// The case from its number (1 or 2).
    pub fn from_number(n: u32) -> Result<Case> {
        match n {
            1 => Ok(Case::Ideal),
            2 => Ok(Case::Biased),
            _ => Err(Error::param("case", format!("expected 1 or 2, got {n}"))),
        }
    }

    /// The case's number (1 or 2).
    pub fn number(self) -> u32 {
        match self {
            Case::Ideal => 1,
            Case::Biased => 2,
        }
    }
}

/// A mission to simulate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Scenario name, written to `[scenario] name`.
    pub name: String,
    /// The planned path: the vehicle starts at the first waypoint and flies
    /// the legs between consecutive waypoints; each leg's depth and speed are
    /// those of the waypoint it flies towards.
    pub waypoints: Vec<Waypoint>,
    /// Index of the leg on which the vehicle leaves the surface (the leg that
    /// starts at the submerge point), for reports.
    pub dive_leg: usize,
    /// Indices of the survey legs (straight legs at the survey depth), the
    /// legs on which cross-track and depth are checked.
    pub survey_legs: Vec<usize>,
    /// Survey depth (m).
    pub survey_depth: f64,
    /// Sensor figures and frame constants; written as `mission.toml`.
    pub meta: MissionMeta,
    /// Accelerometer bias used in case 2 (m/s^2, body frame).
    pub case2_bias_accel: [f64; 3],
    /// Gyro bias used in case 2 (rad/s, body frame).
    pub case2_bias_gyro: [f64; 3],
    /// Default noise seed.
    pub seed: u64,
    /// Number of simulated GPS satellites (at least 8).
    pub satellites: usize,
    /// Initial receiver clock bias (m).
    pub clock_bias_m: f64,
    /// Receiver clock random walk (m / sqrt(s)).
    pub clock_walk_m_per_sqrt_s: f64,
    /// Integration step of the vehicle dynamics and the IMU period (s).
    pub dt: f64,
    /// The simulation stops with an error if the plan is not flown by then (s).
    pub t_max: f64,
}

/// A scenario flying the raster mission `spec` with the seed's sensors.
pub(crate) fn raster_mission(name: &str, spec: &RasterSpec) -> Result<Scenario> {
    let plan = spec.build()?;
    Ok(Scenario {
        name: name.into(),
        waypoints: plan.waypoints,
        dive_leg: plan.dive_leg,
        survey_legs: plan.raster_legs,
        survey_depth: spec.depth,
        meta: MissionMeta::default(),
        case2_bias_accel: [0.01; 3],
        case2_bias_gyro: [0.01; 3],
        seed: 7,
        satellites: 10,
        clock_bias_m: 150.0,
        clock_walk_m_per_sqrt_s: 0.1,
        dt: 0.01,
        t_max: 20_000.0,
    })
}

impl Scenario {
    /// The chapter's mission (section 6, Fig. 1): a surface manoeuvre with
    /// GPS, a dive to 50 m, a 500 m x 500 m raster with legs 100 m apart at
    /// 1.5 m/s, the return to the submerge point at depth and the climb to
    /// the surface, where GPS comes back ([`RasterSpec::seed`]).
    pub fn seed() -> Scenario {
        raster_mission("seed", &RasterSpec::seed()).expect("the seed plan is valid")
    }

    /// The seed's shape scaled to about six minutes: a dive to 10 m and a
    /// raster of three 80 m legs 40 m apart ([`RasterSpec::quick`]).
    pub fn quick() -> Scenario {
        let mut s = raster_mission("quick", &RasterSpec::quick()).expect("the quick plan is valid");
        s.t_max = 2_000.0;
        s
    }

    /// `seed`, `quick`, or a path to a scenario TOML file.
    pub fn from_name_or_file(name: &str) -> Result<Scenario> {
        match name {
            "seed" => Ok(Scenario::seed()),
            "quick" => Ok(Scenario::quick()),
            path => super::scenario_toml::read_scenario(Path::new(path)),
        }
    }

    /// Check the scenario's numbers; errors name the field at fault.
    pub fn validate(&self) -> Result<()> {
        validate_plan(&self.waypoints, 1.0)?;
        if !(self.dt > 0.0 && self.dt <= 0.1) {
            return Err(Error::param(
                "dt",
                format!("expected 0 < dt <= 0.1 s, got {}", self.dt),
            ));
        }
        if self.satellites < 4 || self.satellites > 32 {
            return Err(Error::param(
                "satellites",
                format!("expected 4..=32, got {}", self.satellites),
            ));
        }
        let span = crate::log::MAX_MISSION_SPAN_S;
        if !(self.t_max > 0.0 && self.t_max <= span) {
            return Err(Error::param(
                "t_max",
                format!(
                    "expected a positive number of seconds, at most {span} (30 days: the longest mission a log may hold), got {}",
                    self.t_max
                ),
            ));
        }
        self.validate_sensors()?;
        for (name, v) in [
            ("case2_bias_accel", self.case2_bias_accel),
            ("case2_bias_gyro", self.case2_bias_gyro),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(Error::param(name, "biases must be finite"));
            }
        }
        Ok(())
    }

    /// Sensor rates must be positive and at most the IMU rate; sigmas finite
    /// and non-negative.
    fn validate_sensors(&self) -> Result<()> {
        let m = &self.meta;
        let max_rate = 1.0 / self.dt;
        let mut rates: Vec<(&str, f64)> = Vec::new();
        let mut sigmas: Vec<(&str, f64)> = Vec::new();
        if let Some(x) = &m.imu {
            rates.push(("imu.rate_hz", x.rate_hz));
            sigmas.extend([
                ("imu.sigma_accel", x.sigma_accel),
                ("imu.sigma_gyro", x.sigma_gyro),
            ]);
        }
        if let Some(x) = &m.compass {
            rates.push(("compass.rate_hz", x.rate_hz));
            sigmas.extend([
                ("compass.sigma_tilt", x.sigma_tilt),
                ("compass.sigma_field", x.sigma_field),
            ]);
        }
        if let Some(x) = &m.dvl {
            rates.push(("dvl.rate_hz", x.rate_hz));
            sigmas.push(("dvl.sigma", x.sigma));
        }
        if let Some(x) = &m.gps {
            rates.push(("gps.rate_hz", x.rate_hz));
            sigmas.push(("gps.sigma_pr", x.sigma_pr));
        }
        if let Some(x) = &m.gps_fix {
            rates.push(("gps_fix.rate_hz", x.rate_hz));
            sigmas.extend([
                ("gps_fix.sigma_h", x.sigma_h),
                ("gps_fix.sigma_v", x.sigma_v),
            ]);
        }
        if let Some(x) = &m.depth {
            rates.push(("depth.rate_hz", x.rate_hz));
            sigmas.push(("depth.sigma", x.sigma));
        }
        for (name, r) in rates {
            if !(r > 0.0 && r <= max_rate + 1e-9) {
                return Err(Error::param(
                    name,
                    format!("expected 0 < rate <= {max_rate} Hz (1/dt), got {r}"),
                ));
            }
        }
        for (name, s) in sigmas {
            if !(s >= 0.0 && s.is_finite()) {
                return Err(Error::param(
                    name,
                    format!("expected a finite sigma >= 0, got {s}"),
                ));
            }
        }
        if m.imu
            .map(|x| (x.rate_hz * self.dt - 1.0).abs() > 1e-9)
            .unwrap_or(false)
        {
            return Err(Error::param(
                "imu.rate_hz",
                format!("must equal 1/dt = {max_rate} Hz: the IMU samples every integration step"),
            ));
        }
        Ok(())
    }
}
