//! Plausibility bounds of a log read for navigation (SPEC, "Bad input and
//! faults"; issue 17): the longest mission, the longest IMU gap, and each
//! stream's values against its instrument's range. The format
//! (mission-log-format.md) gives rates and noise sigmas but no instrument
//! ranges, so the ranges are physical defaults stated here (and in README),
//! widened by [`NOISE_SIGMAS`] of the instrument's noise from `mission.toml`.
//!
//! Every bound keeps what a filter or the replay allocates, loops over or
//! integrates proportional to the data, never to a number in it.

use super::meta::MissionMeta;
use super::number::f64_to_string;

/// Longest accepted mission (s): every time `t` of a log read for
/// navigation lies in `[0, MAX_MISSION_SPAN_S]` (30 days).
pub const MAX_MISSION_SPAN_S: f64 = 30.0 * 86_400.0;

/// Longest accepted interval (s) between consecutive IMU samples, and the
/// farthest any other stream's sample may lie outside the IMU's time span:
/// the filters predict across such an interval in 0.02 s steps (3000 here).
pub const MAX_IMU_GAP_S: f64 = 60.0;

/// Highest accepted estimate output rate (Hz), `--rate`: estimates are read
/// at IMU samples, so a rate above the IMU's gives no more of them.
pub const MAX_OUTPUT_RATE_HZ: f64 = 1000.0;

/// Accelerometer range (multiples of `[gravity] g`): 16 g, a common MEMS
/// navigation IMU's full scale.
pub const ACCEL_RANGE_G: f64 = 16.0;

/// Gyro range (rad/s): 2000 deg/s, a common MEMS full scale.
pub const GYRO_RANGE_RAD_S: f64 = 2000.0 * std::f64::consts::PI / 180.0;

/// Largest DVL beam velocity magnitude (m/s): 10 m/s, a typical DVL's
/// maximum velocity.
pub const DVL_MAX_BEAM_MPS: f64 = 10.0;

/// Accepted pressure depth (m): 10 m above the surface (waves, sensor
/// offset) to 11 000 m (the deepest ocean).
pub const DEPTH_RANGE_M: (f64, f64) = (-10.0, 11_000.0);

/// Accepted compass field magnitude as a multiple of `|[field] b_ned|`
/// (local magnetic disturbances within a factor of two).
pub const FIELD_RATIO: (f64, f64) = (0.5, 1.5);

/// Largest GPS fix 1-sigma (m) a row may carry (`sigma_h`, `sigma_v`);
/// negative sigmas are refused.
pub const GPS_SIGMA_MAX_M: f64 = 10_000.0;

/// Largest horizontal NED coordinate (m) of a fix or a truth position:
/// 10 000 km from the mission's origin.
pub const NED_HORIZONTAL_MAX_M: f64 = 1.0e7;

/// Accepted down coordinate (m) of a fix or truth position.
pub const NED_DOWN_RANGE_M: (f64, f64) = (-1.0e5, 11_000.0);

/// Largest satellite coordinate or pseudo-range magnitude (m): beyond the
/// GNSS orbits (about 2.7e7 m from the Earth's centre) with clock bias.
pub const SAT_RANGE_MAX_M: f64 = 1.0e8;

/// Largest truth speed (m/s) and body rate (rad/s) component.
pub const TRUTH_RATE_MAX: f64 = 1000.0;

/// Each range is widened by this many noise sigmas of its instrument.
pub const NOISE_SIGMAS: f64 = 10.0;

/// Accepted range of one column, with what it stands for.
#[derive(Debug, Clone)]
pub struct ColumnRange {
    /// Index into the stream's columns (`Record::COLUMNS`).
    pub col: usize,
    /// Lowest accepted value.
    pub lo: f64,
    /// Highest accepted value.
    pub hi: f64,
    /// Unit, for the message (`m/s^2`).
    pub unit: &'static str,
    /// Where the range comes from, for the message.
    pub why: String,
}

/// Accepted magnitude of a vector of three consecutive columns.
#[derive(Debug, Clone)]
pub struct NormRange {
    /// Index of the first of the three columns.
    pub col: usize,
    /// Lowest accepted magnitude.
    pub lo: f64,
    /// Highest accepted magnitude.
    pub hi: f64,
    /// Where the range comes from, for the message.
    pub why: String,
}

/// What a stream's rows must satisfy beyond the format, for navigation.
#[derive(Debug, Clone)]
pub struct StreamLimits {
    /// Accepted times `t` (s), column 0.
    pub t: (f64, f64),
    /// Why the time window is what it is.
    pub t_why: String,
    /// Per-column ranges.
    pub ranges: Vec<ColumnRange>,
    /// Vector magnitude range (the compass field).
    pub norm: Option<NormRange>,
    /// Longest accepted step of `t` between accepted rows (the IMU).
    pub max_gap: Option<f64>,
}

fn range(col: usize, lo: f64, hi: f64, unit: &'static str, why: impl Into<String>) -> ColumnRange {
    ColumnRange {
        col,
        lo,
        hi,
        unit,
        why: why.into(),
    }
}

fn sym(col: usize, hi: f64, unit: &'static str, why: &str) -> ColumnRange {
    range(col, -hi, hi, unit, why)
}

impl StreamLimits {
    /// Only the mission span: `t` in `[0, MAX_MISSION_SPAN_S]`.
    pub fn span_only() -> Self {
        StreamLimits {
            t: (0.0, MAX_MISSION_SPAN_S),
            t_why: format!(
                "times are seconds since mission start and a mission lasts at most {} s (30 days)",
                f64_to_string(MAX_MISSION_SPAN_S)
            ),
            ranges: Vec::new(),
            norm: None,
            max_gap: None,
        }
    }

    /// The limits of the stream in file `file` (`imu.csv`, ...) under
    /// `meta`, its times within `window` (s) with the reason `window_why`.
    pub fn for_file(file: &str, meta: &MissionMeta, window: Option<(f64, f64, String)>) -> Self {
        let mut l = StreamLimits::span_only();
        if let Some((lo, hi, why)) = window {
            l.t = (lo.max(0.0), hi.min(MAX_MISSION_SPAN_S));
            l.t_why = why;
        }
        let k = NOISE_SIGMAS;
        match file {
            "imu.csv" => {
                let (sa, sg) = meta
                    .imu
                    .map_or((0.0, 0.0), |m| (m.sigma_accel, m.sigma_gyro));
                let a = ACCEL_RANGE_G * meta.gravity.g.abs() + k * sa;
                let g = GYRO_RANGE_RAD_S + k * sg;
                let wa =
                    "the IMU's accelerometer range (16 g by default: mission.toml gives no range)";
                let wg =
                    "the IMU's gyro range (2000 deg/s by default: mission.toml gives no range)";
                l.ranges = (1..4).map(|c| sym(c, a, "m/s^2", wa)).collect();
                l.ranges.extend((4..7).map(|c| sym(c, g, "rad/s", wg)));
                l.max_gap = Some(MAX_IMU_GAP_S);
            }
            "compass.csv" => {
                let (st, sf) = meta
                    .compass
                    .map_or((0.0, 0.0), |m| (m.sigma_tilt, m.sigma_field));
                let pi = std::f64::consts::PI;
                l.ranges = vec![
                    sym(1, pi + k * st, "rad", "a roll angle"),
                    sym(2, pi / 2.0 + k * st, "rad", "a pitch angle"),
                ];
                let b = meta.field.b_ned.iter().map(|x| x * x).sum::<f64>().sqrt();
                let w = k * sf * 3f64.sqrt();
                l.norm = Some(NormRange {
                    col: 3,
                    lo: (FIELD_RATIO.0 * b - w).max(0.0),
                    hi: FIELD_RATIO.1 * b + w,
                    why: format!(
                        "0.5 to 1.5 times |[field] b_ned| = {} of mission.toml",
                        f64_to_string(b)
                    ),
                });
            }
            "dvl.csv" => {
                let s = meta.dvl.map_or(0.0, |m| m.sigma);
                let v = DVL_MAX_BEAM_MPS + k * s;
                let w = "the DVL's maximum velocity (10 m/s by default: mission.toml gives none)";
                l.ranges = (1..5).map(|c| sym(c, v, "m/s", w)).collect();
            }
            "gps.csv" => {
                let w = "beyond the GNSS orbits";
                l.ranges = (2..6).map(|c| sym(c, SAT_RANGE_MAX_M, "m", w)).collect();
            }
            "gps_fix.csv" => {
                let h = "10 000 km from the mission's origin";
                l.ranges = vec![
                    sym(1, NED_HORIZONTAL_MAX_M, "m", h),
                    sym(2, NED_HORIZONTAL_MAX_M, "m", h),
                    range(
                        3,
                        NED_DOWN_RANGE_M.0,
                        NED_DOWN_RANGE_M.1,
                        "m",
                        "a fix's altitude",
                    ),
                    range(4, 0.0, GPS_SIGMA_MAX_M, "m", "a fix's 1-sigma"),
                    range(5, 0.0, GPS_SIGMA_MAX_M, "m", "a fix's 1-sigma"),
                ];
            }
            "depth.csv" => {
                let s = meta.depth.map_or(0.0, |m| m.sigma);
                l.ranges = vec![range(
                    1,
                    DEPTH_RANGE_M.0 - k * s,
                    DEPTH_RANGE_M.1 + k * s,
                    "m",
                    "the ocean's depths",
                )];
            }
            "truth.csv" => {
                let h = "10 000 km from the mission's origin";
                l.ranges = vec![
                    sym(1, NED_HORIZONTAL_MAX_M, "m", h),
                    sym(2, NED_HORIZONTAL_MAX_M, "m", h),
                    range(
                        3,
                        NED_DOWN_RANGE_M.0,
                        NED_DOWN_RANGE_M.1,
                        "m",
                        "the ocean's depths",
                    ),
                ];
                l.ranges
                    .extend((4..8).map(|c| sym(c, 1.0 + 1e-6, "", "a unit quaternion")));
                l.ranges
                    .extend((8..14).map(|c| sym(c, TRUTH_RATE_MAX, "", "a vehicle's speed")));
            }
            _ => {}
        }
        l
    }

    /// Checks one row's values (`values[i]` for column `i` of the stream,
    /// `names[i]` its name); `Err((column index, message))` on the first
    /// value out of range.
    pub fn check(&self, values: &[f64], names: &[&str]) -> Result<(), (usize, String)> {
        let t = values[0];
        if !(t >= self.t.0 && t <= self.t.1) {
            return Err((
                0,
                format!(
                    "`t` = {} s is outside the accepted [{}, {}] s: {}",
                    f64_to_string(t),
                    f64_to_string(self.t.0),
                    f64_to_string(self.t.1),
                    self.t_why
                ),
            ));
        }
        for r in &self.ranges {
            let x = values[r.col];
            if !(x >= r.lo && x <= r.hi) {
                return Err((
                    r.col,
                    format!(
                        "`{}` = {} {} is outside the accepted [{}, {}] {}: {}",
                        names[r.col],
                        f64_to_string(x),
                        r.unit,
                        f64_to_string(r.lo),
                        f64_to_string(r.hi),
                        r.unit,
                        r.why
                    ),
                ));
            }
        }
        if let Some(n) = &self.norm {
            let v = &values[n.col..n.col + 3];
            let m = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !(m >= n.lo && m <= n.hi) {
                return Err((
                    n.col,
                    format!(
                        "the field magnitude |({},{},{})| = {} is outside the accepted [{}, {}]: {}",
                        names[n.col],
                        names[n.col + 1],
                        names[n.col + 2],
                        f64_to_string(m),
                        f64_to_string(n.lo),
                        f64_to_string(n.hi),
                        n.why
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The estimate output rate `rate_hz` checked: `0 < rate <= MAX_OUTPUT_RATE_HZ`;
/// the error names the parameter `name` and what is accepted.
pub fn check_output_rate(name: &str, rate_hz: f64) -> crate::Result<f64> {
    if rate_hz > 0.0 && rate_hz <= MAX_OUTPUT_RATE_HZ {
        Ok(rate_hz)
    } else {
        Err(crate::Error::param(
            name,
            format!(
                "got {rate_hz} Hz; expected 0 < rate <= {} Hz (estimates are read at IMU samples)",
                f64_to_string(MAX_OUTPUT_RATE_HZ)
            ),
        ))
    }
}
