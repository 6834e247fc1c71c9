//! `FilterConfig`: the filter parameters a user tunes (process noise, initial
//! uncertainty, innovation gates, sensors used, GPS mode, UKF sigma-point
//! scaling), read from a TOML file (`auvnav run --config FILE.toml`).
//!
//! Sensor noise figures are not here: they come from the log's mission.toml
//! ([`crate::log::MissionMeta`]). Every key has a documented default; a file
//! needs only the keys it changes. Unknown keys are errors, reported with the
//! file, line and column.
//!
//! ```toml
//! [process]
//! accel_scale = 1.0        # x [imu] sigma_accel
//! gyro_scale = 1.0         # x [imu] sigma_gyro
//! vel_random_walk = 0.0    # m/s/sqrt(s), extra velocity process noise
//! pos_random_walk = 0.0    # m/sqrt(s)
//! gyro_bias_random_walk = 1e-5   # rad/s/sqrt(s) (error-state filters)
//! accel_bias_random_walk = 1e-4  # m/s^2/sqrt(s)
//! [initial]
//! sigma_pos = 2.0          # m, per NED axis
//! sigma_vel = 0.1          # m/s, per body axis
//! sigma_att = 0.02         # rad, per axis
//! sigma_gyro_bias = 0.02   # rad/s
//! sigma_accel_bias = 0.02  # m/s^2
//! [gates]                  # in sigmas; 0 = no gate
//! compass = 5.0
//! dvl = 5.0
//! gps_fix = 5.0
//! pseudorange = 5.0
//! depth = 5.0
//! gps_reset_after_s = 10.0 # reset position from GPS after this long rejected
//! reset_after_s = 1.0      # same for compass (attitude), DVL (velocity), depth
//! particle_depth = false   # gate and reset the depth in the bootstrap-type particle filters (CPU)
//! [gps_glitch]            # when a run of rejected GPS fixes resets the position
//! cluster = 5.0            # sigmas: a rejected fix joins the run if it agrees with its mean
//! min_fixes = 5            # fixes a run (or an undo) needs
//! revert_s = 60.0          # s after a GPS reset during which fixes that agree with
//!                          # the track before it undo it
//! [imu_gap]                # IMU samples further apart than min_periods / [imu] rate_hz
//! max_s = 10.0             # s: a longer gap is refused with an error
//! min_periods = 2.0        # nominal IMU periods that make a gap
//! accel_sigma = 0.05       # m/s^2: specific force unknown across a gap
//! gyro_sigma = 0.005       # rad/s: rate unknown across a gap
//! [sensors]
//! compass = true
//! dvl = true
//! gps = true
//! depth = true
//! gps_mode = "fix"         # or "pseudorange"
//! [ukf]
//! alpha = 0.5
//! beta = 2.0
//! kappa = 0.0
//! [guards]
//! quat_radial_sigma = 1e-5
//! recovery_inflation = 10.0
//! [particle]               # particle filters: ParticleConfig's keys
//! model = "nav10"          # or "bias16" (gyro and accelerometer bias states)
//! [particle.mapr]
//! beta = 0.1
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::api::{GpsMode, SensorKind};
use super::particle::ParticleConfig;
use crate::{Error, Result};

/// `[process]`: process noise. The IMU white noise is the log's figure
/// (`[imu] sigma_accel`, `sigma_gyro`, per sample at `rate_hz`) times the
/// scale factors, applied as a continuous noise of spectral density
/// `sigma^2 / rate_hz`; the random walks are extra terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProcessNoise {
    /// Multiplies `[imu] sigma_accel` (dimensionless). Default 1.
    pub accel_scale: f64,
    /// Multiplies `[imu] sigma_gyro` (dimensionless). Default 1.
    pub gyro_scale: f64,
    /// Extra body-velocity random walk (m/s/sqrt(s)). Default 0.
    pub vel_random_walk: f64,
    /// Extra position random walk (m/sqrt(s)). Default 0.
    pub pos_random_walk: f64,
    /// Gyro-bias random walk (rad/s/sqrt(s)), bias-state filters. Default 1e-5.
    pub gyro_bias_random_walk: f64,
    /// Accelerometer-bias random walk (m/s^2/sqrt(s)). Default 1e-4.
    pub accel_bias_random_walk: f64,
}

impl Default for ProcessNoise {
    fn default() -> Self {
        ProcessNoise {
            accel_scale: 1.0,
            gyro_scale: 1.0,
            vel_random_walk: 0.0,
            pos_random_walk: 0.0,
            gyro_bias_random_walk: 1e-5,
            accel_bias_random_walk: 1e-4,
        }
    }
}

/// `[initial]`: initial 1-sigma uncertainty used with `--init truth` (and for
/// the bias states always; `--init sensors` takes position, velocity and
/// attitude sigmas from the sensors' figures).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialSigmas {
    /// Position, per NED axis (m). Default 2.
    pub sigma_pos: f64,
    /// Body velocity, per axis (m/s). Default 0.1.
    pub sigma_vel: f64,
    /// Attitude, per axis (rad). Default 0.02.
    pub sigma_att: f64,
    /// Gyro bias, per axis (rad/s). Default 0.02.
    pub sigma_gyro_bias: f64,
    /// Accelerometer bias, per axis (m/s^2). Default 0.02.
    pub sigma_accel_bias: f64,
}

impl Default for InitialSigmas {
    fn default() -> Self {
        InitialSigmas {
            sigma_pos: 2.0,
            sigma_vel: 0.1,
            sigma_att: 0.02,
            sigma_gyro_bias: 0.02,
            sigma_accel_bias: 0.02,
        }
    }
}

/// `[gates]`: innovation gates in sigmas (see
/// [`crate::filter::kalman::chi2::gate_threshold`]); 0 disables a gate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gates {
    /// Compass (5-D: roll, pitch, field). Default 5.
    pub compass: f64,
    /// DVL beams (4-D). Default 5.
    pub dvl: f64,
    /// GPS fix (3-D). Default 5.
    pub gps_fix: f64,
    /// Pseudo-range single differences ((n-1)-D). Default 5.
    pub pseudorange: f64,
    /// Depth (1-D). Default 5.
    pub depth: f64,
    /// After GPS has been rejected continuously for this long (s), reset the
    /// position from GPS (a glitch reset); 0 disables. Default 10.
    pub gps_reset_after_s: f64,
    /// After the compass, DVL or depth has been rejected continuously for this
    /// long (s), reset attitude, velocity or depth from it; 0 disables.
    /// Default 1.
    pub reset_after_s: f64,
    /// Gate the depth in the bootstrap-type particle filters too (CPU
    /// only; [`crate::filter::particle::depth_gate`]): a depth sample no
    /// particle explains is rejected, and after `reset_after_s` of them
    /// every particle's depth is drawn from it. Default false (the GPU
    /// filters have no twin of it, and their results equal the CPU's).
    #[serde(default, skip_serializing_if = "is_false")]
    pub particle_depth: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl Default for Gates {
    fn default() -> Self {
        Gates {
            compass: 5.0,
            dvl: 5.0,
            gps_fix: 5.0,
            pseudorange: 5.0,
            depth: 5.0,
            gps_reset_after_s: 10.0,
            reset_after_s: 1.0,
            particle_depth: false,
        }
    }
}

impl Gates {
    /// How long (s) `sensor` may be rejected before its sub-state is reset
    /// (0: never).
    pub fn reset_after(&self, sensor: SensorKind) -> f64 {
        match sensor {
            SensorKind::Imu => 0.0,
            SensorKind::GpsFix | SensorKind::Pseudorange => self.gps_reset_after_s,
            _ => self.reset_after_s,
        }
    }

    /// The gate (sigmas) of one sensor; `0` for the IMU (never gated).
    pub fn sigmas(&self, sensor: SensorKind) -> f64 {
        match sensor {
            SensorKind::Imu => 0.0,
            SensorKind::Compass => self.compass,
            SensorKind::Dvl => self.dvl,
            SensorKind::GpsFix => self.gps_fix,
            SensorKind::Pseudorange => self.pseudorange,
            SensorKind::Depth => self.depth,
        }
    }
}

/// `[gps_glitch]`: the GPS glitch logic (after PX4 EKF2 and ArduPilot
/// EKF3, see [`crate::filter::kalman::glitch`]). A GPS fix the gate rejects
/// joins the current run of rejections when its innovation (fix minus the
/// filter's position) agrees with the run's mean within `cluster` sigmas of
/// the fix noise, otherwise it starts a new run; the position is reset onto
/// the GPS only when one run has lasted `[gates] gps_reset_after_s` with at
/// least `min_fixes` fixes. For `revert_s` after such a reset, a run of
/// `min_fixes` rejected fixes that agree with the track the filter had
/// before it (the gate's test on the position minus the reset's shift)
/// undoes the reset at once: the jump is then contradicted by the fixes
/// that follow it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpsGlitch {
    /// Agreement of a rejected fix with its run (sigmas of the fix noise;
    /// chi-square on 3 degrees of freedom as the gates). Default 5.
    pub cluster: f64,
    /// Fixes a run needs before a reset, and agreeing fixes an undo needs.
    /// Default 5.
    pub min_fixes: u32,
    /// How long (s) after a GPS reset fixes may undo it (0: never). Default 60.
    pub revert_s: f64,
}

impl Default for GpsGlitch {
    fn default() -> Self {
        GpsGlitch {
            cluster: 5.0,
            min_fixes: 5,
            revert_s: 60.0,
        }
    }
}

/// `[imu_gap]`: IMU samples further apart than `min_periods` nominal periods
/// (`1 / [imu] rate_hz`) are a gap: the filters propagate across it with the
/// navigator's interpolated input and extra process noise, as if the
/// specific force and the rate were unknown by `accel_sigma` and
/// `gyro_sigma` over the gap (white noise of density `sigma^2 T` for a gap
/// of `T` s, so the velocity's variance grows by `accel_sigma^2 T^2`); a
/// gap longer than `max_s` is refused with an error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuGap {
    /// Longest gap propagated across (s). Default 10.
    pub max_s: f64,
    /// Nominal IMU periods that make a gap. Default 2.
    pub min_periods: f64,
    /// Specific-force uncertainty across a gap (m/s^2). Default 0.05.
    pub accel_sigma: f64,
    /// Rate uncertainty across a gap (rad/s). Default 0.005.
    pub gyro_sigma: f64,
}

impl Default for ImuGap {
    fn default() -> Self {
        ImuGap {
            max_s: 10.0,
            min_periods: 2.0,
            accel_sigma: 0.05,
            gyro_sigma: 0.005,
        }
    }
}

impl ImuGap {
    /// The extra noise densities `(accel ((m/s^2)^2 s), gyro ((rad/s)^2 s))`
    /// for the interval `[from, to]` (s) between two IMU samples at
    /// `rate_hz`: zero for an ordinary interval, `sigma^2 T` across a gap of
    /// `T = to - from`; an error naming `imu_gap.max_s` for a gap over it.
    pub fn extra_psd(&self, from: f64, to: f64, rate_hz: f64) -> Result<(f64, f64)> {
        let gap = to - from;
        if !(gap.is_finite()) {
            return Err(Error::param(
                "imu_gap",
                format!("IMU samples at t = {from} s and t = {to} s: not a finite interval"),
            ));
        }
        if gap > self.max_s {
            return Err(Error::param(
                "imu_gap.max_s",
                format!(
                    "no IMU sample between t = {from} s and t = {to} s (a gap of {gap:.3} s, \
                     the rows of imu.csv at those times); expected at most {} s \
                     (raise [imu_gap] max_s to propagate across it)",
                    self.max_s
                ),
            ));
        }
        if rate_hz > 0.0 && gap * rate_hz > self.min_periods {
            Ok((
                self.accel_sigma.powi(2) * gap,
                self.gyro_sigma.powi(2) * gap,
            ))
        } else {
            Ok((0.0, 0.0))
        }
    }
}

/// `[sensors]`: which streams the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorUse {
    /// Use the compass. Default true.
    pub compass: bool,
    /// Use the DVL. Default true.
    pub dvl: bool,
    /// Use GPS (fixes or pseudo-ranges per `gps_mode`). Default true.
    pub gps: bool,
    /// Use the depth sensor. Default true.
    pub depth: bool,
    /// `fix` or `pseudorange`. Default `fix`.
    pub gps_mode: GpsMode,
}

impl Default for SensorUse {
    fn default() -> Self {
        SensorUse {
            compass: true,
            dvl: true,
            gps: true,
            depth: true,
            gps_mode: GpsMode::Fix,
        }
    }
}

impl SensorUse {
    /// True when measurements of `sensor` are to be applied.
    pub fn uses(&self, sensor: SensorKind) -> bool {
        match sensor {
            SensorKind::Imu => true,
            SensorKind::Compass => self.compass,
            SensorKind::Dvl => self.dvl,
            SensorKind::GpsFix => self.gps && self.gps_mode == GpsMode::Fix,
            SensorKind::Pseudorange => self.gps && self.gps_mode == GpsMode::Pseudorange,
            SensorKind::Depth => self.depth,
        }
    }
}

/// `[ukf]`: Merwe scaled sigma points (van der Merwe 2004): `lambda =
/// alpha^2 (n + kappa) - n`, `W0m = lambda / (n + lambda)`, `W0c = W0m + 1 -
/// alpha^2 + beta`, `Wi = 1 / (2 (n + lambda))`; the chapter's (54) is the
/// case `alpha = 1, beta = 0`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UkfParams {
    /// Spread of the sigma points, 0 < alpha <= 1. Default 0.5.
    pub alpha: f64,
    /// Prior-knowledge term; 2 is optimal for Gaussians. Default 2.
    pub beta: f64,
    /// Secondary scaling. Default 0.
    pub kappa: f64,
}

impl Default for UkfParams {
    fn default() -> Self {
        UkfParams {
            alpha: 0.5,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

/// `[guards]`: covariance guards.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Guards {
    /// 10-state filters: the 1-sigma (dimensionless) kept along the
    /// quaternion's radial direction, so that the 10x10 covariance stays
    /// positive definite despite the unit-norm constraint. Default 1e-5.
    pub quat_radial_sigma: f64,
    /// On a covariance recovery the diagonal is multiplied by this. Default 10.
    pub recovery_inflation: f64,
}

impl Default for Guards {
    fn default() -> Self {
        Guards {
            quat_radial_sigma: 1e-5,
            recovery_inflation: 10.0,
        }
    }
}

/// All filter parameters (the `--config` TOML file).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// `[process]`.
    pub process: ProcessNoise,
    /// `[initial]`.
    pub initial: InitialSigmas,
    /// `[gates]`.
    pub gates: Gates,
    /// `[sensors]`.
    pub sensors: SensorUse,
    /// `[ukf]`.
    pub ukf: UkfParams,
    /// `[guards]`.
    pub guards: Guards,
    /// `[gps_glitch]`. Left out of the serialised form while it is the
    /// default (configs and study specs written before it read the same).
    #[serde(skip_serializing_if = "is_default")]
    pub gps_glitch: GpsGlitch,
    /// `[imu_gap]` (serialised only when not the default, as `gps_glitch`).
    #[serde(skip_serializing_if = "is_default")]
    pub imu_gap: ImuGap,
    /// `[particle]`: the particle filters' parameters
    /// ([`ParticleConfig`], its module docs list the keys). Left out of the
    /// serialised form while it is the default, so configs and study specs
    /// written before it existed read the same.
    #[serde(skip_serializing_if = "ParticleConfig::is_default")]
    pub particle: ParticleConfig,
}

fn is_default<T: Default + PartialEq>(x: &T) -> bool {
    *x == T::default()
}

fn check(name: &str, x: f64, ok: bool, expected: &str) -> Result<()> {
    if ok && x.is_finite() {
        Ok(())
    } else {
        Err(Error::param(name, format!("got {x}; expected {expected}")))
    }
}

impl FilterConfig {
    /// Parse TOML text; `path` names the file in errors (line and column of
    /// the offending key or value).
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self> {
        let cfg: FilterConfig = toml::from_str(text).map_err(|e| {
            let (line, column) = match e.span() {
                Some(span) => line_col(text, span.start),
                None => (0, 0),
            };
            Error::Parse {
                path: path.to_path_buf(),
                line,
                column,
                message: e.message().to_string(),
            }
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Read and parse a TOML file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text, path)
    }

    /// Check every value's range.
    pub fn validate(&self) -> Result<()> {
        self.particle.validate()?;
        let p = &self.process;
        check(
            "process.accel_scale",
            p.accel_scale,
            p.accel_scale > 0.0,
            "> 0",
        )?;
        check(
            "process.gyro_scale",
            p.gyro_scale,
            p.gyro_scale > 0.0,
            "> 0",
        )?;
        for (n, x) in [
            ("process.vel_random_walk", p.vel_random_walk),
            ("process.pos_random_walk", p.pos_random_walk),
            ("process.gyro_bias_random_walk", p.gyro_bias_random_walk),
            ("process.accel_bias_random_walk", p.accel_bias_random_walk),
        ] {
            check(n, x, x >= 0.0, ">= 0")?;
        }
        let i = &self.initial;
        for (n, x) in [
            ("initial.sigma_pos", i.sigma_pos),
            ("initial.sigma_vel", i.sigma_vel),
            ("initial.sigma_att", i.sigma_att),
            ("initial.sigma_gyro_bias", i.sigma_gyro_bias),
            ("initial.sigma_accel_bias", i.sigma_accel_bias),
        ] {
            check(n, x, x > 0.0, "> 0")?;
        }
        let g = &self.gates;
        for (n, x) in [
            ("gates.compass", g.compass),
            ("gates.dvl", g.dvl),
            ("gates.gps_fix", g.gps_fix),
            ("gates.pseudorange", g.pseudorange),
            ("gates.depth", g.depth),
            ("gates.gps_reset_after_s", g.gps_reset_after_s),
            ("gates.reset_after_s", g.reset_after_s),
        ] {
            check(n, x, x >= 0.0, ">= 0 (0 disables)")?;
        }
        let gl = &self.gps_glitch;
        check(
            "gps_glitch.cluster",
            gl.cluster,
            gl.cluster > 0.0,
            "> 0 (sigmas)",
        )?;
        check(
            "gps_glitch.revert_s",
            gl.revert_s,
            gl.revert_s >= 0.0,
            ">= 0 (0 disables)",
        )?;
        if gl.min_fixes == 0 {
            return Err(Error::param("gps_glitch.min_fixes", "got 0; expected >= 1"));
        }
        let ig = &self.imu_gap;
        check("imu_gap.max_s", ig.max_s, ig.max_s > 0.0, "> 0 (s)")?;
        check(
            "imu_gap.min_periods",
            ig.min_periods,
            ig.min_periods >= 1.0,
            ">= 1",
        )?;
        for (n, x) in [
            ("imu_gap.accel_sigma", ig.accel_sigma),
            ("imu_gap.gyro_sigma", ig.gyro_sigma),
        ] {
            check(n, x, x >= 0.0, ">= 0")?;
        }
        let u = &self.ukf;
        check(
            "ukf.alpha",
            u.alpha,
            u.alpha > 0.0 && u.alpha <= 1.0,
            "0 < alpha <= 1",
        )?;
        check("ukf.beta", u.beta, u.beta >= 0.0, ">= 0")?;
        check("ukf.kappa", u.kappa, true, "a finite number")?;
        let gd = &self.guards;
        check(
            "guards.quat_radial_sigma",
            gd.quat_radial_sigma,
            gd.quat_radial_sigma > 0.0 && gd.quat_radial_sigma < 0.1,
            "0 < sigma < 0.1",
        )?;
        check(
            "guards.recovery_inflation",
            gd.recovery_inflation,
            gd.recovery_inflation >= 1.0,
            ">= 1",
        )?;
        Ok(())
    }

    /// The configuration as TOML text (all keys, for documentation and
    /// `summary.json`).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Other(format!("config to TOML: {e}")))
    }
}

/// 1-based (line, column) of byte offset `pos` in `text` (column in chars).
fn line_col(text: &str, pos: usize) -> (u64, u64) {
    let pos = pos.min(text.len());
    let before = &text[..text.floor_char_boundary_compat(pos)];
    let line = before.matches('\n').count() as u64 + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) as u64 + 1;
    (line, col)
}

trait FloorCharBoundary {
    fn floor_char_boundary_compat(&self, i: usize) -> usize;
}

impl FloorCharBoundary for str {
    fn floor_char_boundary_compat(&self, mut i: usize) -> usize {
        while i > 0 && !self.is_char_boundary(i) {
            i -= 1;
        }
        i
    }
}
