//! The plain C structs and the status codes of the ABI: options, the
//! initial state, one row struct per sensor stream (the columns of its CSV,
//! in order), the estimate and the counters.

use std::os::raw::c_char;

/// What a call did. Zero is success; positive values say that a pushed
/// sample was not used as pushed (the handle is fine); negative values are
/// errors, explained by `auvnav_last_error()`.
#[repr(i32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuvnavStatus {
    /// Done.
    Ok = 0,
    /// A measurement older than the filter's time (at most `max_latency_s`,
    /// 0.5 s, late) was applied at the current time.
    LateApplied = 1,
    /// A sample older than the filter's time was dropped (an IMU sample, or
    /// a measurement more than 0.5 s late); counted.
    LateDropped = 2,
    /// The sample holds a NaN or an infinity: not used, counted.
    NonFinite = 3,
    /// A required pointer argument was NULL.
    ErrNull = -1,
    /// An argument was refused: an unknown filter, stream or option, text
    /// that is not UTF-8, a malformed mission.toml or snapshot, a value out
    /// of range. The message names it and says what would be accepted.
    ErrArgument = -2,
    /// A file could not be read (the message names it).
    ErrIo = -3,
    /// The filter reported an error (e.g. a GPU failure).
    ErrFilter = -4,
    /// The caller's buffer is too small; the size needed was stored.
    ErrBufferTooSmall = -5,
    /// A Rust panic was caught at the boundary (a bug: please report it);
    /// the handle it happened in is poisoned.
    ErrPanic = -6,
    /// The handle was poisoned by an earlier panic; free it.
    ErrPoisoned = -7,
}

/// Options of a navigator: `auvnav run`'s options, with its defaults from
/// `auvnav_options_default()`. A NULL string means the default.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavOptions {
    /// Particles of a particle filter; 0: the config's `[particle] particles` (1000).
    pub particles: u64,
    /// systematic, stratified, multinomial, residual or metropolis; NULL: the config's (systematic).
    pub resampling: *const c_char,
    /// auto, cpu or gpu; NULL: auto.
    pub backend: *const c_char,
    /// fix or pseudorange; NULL: the config's (fix).
    pub gps: *const c_char,
    /// sensors or truth (handles from a log folder); NULL: sensors.
    pub init: *const c_char,
    /// Seed of the filter's own random numbers (default 1).
    pub seed: u64,
    /// Path of a filter config TOML file; NULL: the defaults.
    pub config: *const c_char,
}

/// A starting point when there is no log: the state at time `t` and,
/// when `has_cov`, the covariance of its error `[dv_body (m/s), dp_ned (m),
/// dtheta (rad, body)]`, row-major 9x9; else the config's `[initial]` sigmas.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavInitialState {
    /// Time (s since mission start).
    pub t: f64,
    /// NED position x (north, m).
    pub x: f64,
    /// NED position y (east, m).
    pub y: f64,
    /// NED position z (down, m).
    pub z: f64,
    /// Attitude quaternion body -> NED, scalar.
    pub qw: f64,
    /// Attitude quaternion, x.
    pub qx: f64,
    /// Attitude quaternion, y.
    pub qy: f64,
    /// Attitude quaternion, z.
    pub qz: f64,
    /// Body velocity, surge (m/s).
    pub u: f64,
    /// Body velocity, sway (m/s).
    pub v: f64,
    /// Body velocity, heave (m/s).
    pub w: f64,
    /// Error covariance `[dv, dp, dtheta]`, row-major 9x9 (used when `has_cov`).
    pub cov: [f64; 81],
    /// Whether `cov` is given.
    pub has_cov: bool,
}

/// One row of `imu.csv`: specific force (m/s^2) and body rates (rad/s), body frame.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavImu {
    /// Time (s).
    pub t: f64,
    /// Specific force x (m/s^2).
    pub ax: f64,
    /// Specific force y (m/s^2).
    pub ay: f64,
    /// Specific force z (m/s^2).
    pub az: f64,
    /// Body rate x (rad/s).
    pub gx: f64,
    /// Body rate y (rad/s).
    pub gy: f64,
    /// Body rate z (rad/s).
    pub gz: f64,
}

/// One row of `compass.csv`: tilt (rad) and the unit field in the body frame.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavCompass {
    /// Time (s).
    pub t: f64,
    /// Roll (rad).
    pub roll: f64,
    /// Pitch (rad).
    pub pitch: f64,
    /// Field, body x.
    pub bx: f64,
    /// Field, body y.
    pub by: f64,
    /// Field, body z.
    pub bz: f64,
}

/// One row of `dvl.csv`: the four beam velocities (m/s), eq. (30).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavDvl {
    /// Time (s).
    pub t: f64,
    /// Beam 1 (azimuth 45 deg) velocity (m/s).
    pub b1: f64,
    /// Beam 2 (135 deg) velocity (m/s).
    pub b2: f64,
    /// Beam 3 (225 deg) velocity (m/s).
    pub b3: f64,
    /// Beam 4 (315 deg) velocity (m/s).
    pub b4: f64,
}

/// One row of `gps.csv`: one satellite's pseudo-range (m), eq. (27); rows
/// with equal `t` form one epoch.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavGps {
    /// Time (s).
    pub t: f64,
    /// Satellite id.
    pub sat: u32,
    /// Satellite position, NED x (m).
    pub sx: f64,
    /// Satellite position, NED y (m).
    pub sy: f64,
    /// Satellite position, NED z (m).
    pub sz: f64,
    /// Pseudo-range (m).
    pub pr: f64,
}

/// One row of `gps_fix.csv`: a receiver position fix in NED (m) with its sigmas (m).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavGpsFix {
    /// Time (s).
    pub t: f64,
    /// NED x (m).
    pub x: f64,
    /// NED y (m).
    pub y: f64,
    /// NED z (m).
    pub z: f64,
    /// Horizontal 1-sigma (m).
    pub sigma_h: f64,
    /// Vertical 1-sigma (m).
    pub sigma_v: f64,
}

/// One row of `depth.csv`: pressure depth (m, down), eq. (31).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavDepth {
    /// Time (s).
    pub t: f64,
    /// Depth (m).
    pub z: f64,
}

/// The estimate at the filter's time: the columns of `estimate.csv` and the
/// covariances.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct AuvnavEstimate {
    /// Time (s).
    pub t: f64,
    /// NED position x (m).
    pub x: f64,
    /// NED position y (m).
    pub y: f64,
    /// NED position z (m).
    pub z: f64,
    /// Attitude quaternion body -> NED, scalar.
    pub qw: f64,
    /// Attitude quaternion, x.
    pub qx: f64,
    /// Attitude quaternion, y.
    pub qy: f64,
    /// Attitude quaternion, z.
    pub qz: f64,
    /// Body velocity, surge (m/s).
    pub u: f64,
    /// Body velocity, sway (m/s).
    pub v: f64,
    /// Body velocity, heave (m/s).
    pub w: f64,
    /// 1-sigma of x (m).
    pub sx: f64,
    /// 1-sigma of y (m).
    pub sy: f64,
    /// 1-sigma of z (m).
    pub sz: f64,
    /// 1-sigma of u (m/s).
    pub su: f64,
    /// 1-sigma of v (m/s).
    pub sv: f64,
    /// 1-sigma of w (m/s).
    pub sw: f64,
    /// Effective sample size, eq. (70) (particle filters, when `has_ess`).
    pub ess: f64,
    /// Whether `ess` is given (particle filters).
    pub has_ess: bool,
    /// Position covariance, NED (m^2), row-major 3x3.
    pub cov_pos: [f64; 9],
    /// Body-velocity covariance (m^2/s^2), row-major 3x3.
    pub cov_vel: [f64; 9],
    /// Covariance of `[dv_body, dp_ned, dtheta]`, row-major 9x9 (when `has_cov_nav`).
    pub cov_nav: [f64; 81],
    /// Whether `cov_nav` is given.
    pub has_cov_nav: bool,
}

/// The navigator's counters.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct AuvnavStats {
    /// Samples pushed (bad ones included).
    pub pushed: u64,
    /// IMU samples used.
    pub imu_samples: u64,
    /// Measurements handed to the filter (a pseudo-range epoch counts once).
    pub measurements: u64,
    /// Late measurements applied at the current time.
    pub late_applied: u64,
    /// Late samples dropped.
    pub late_dropped: u64,
    /// Samples with a non-finite number, not used.
    pub nonfinite: u64,
    /// Samples more than `max_ahead_s` (60 s) past the filter's time, refused
    /// (the push returned `ErrArgument`).
    pub too_far_ahead: u64,
}
