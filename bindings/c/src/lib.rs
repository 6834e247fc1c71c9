//! The C ABI of auvnav (header `include/auvnav.h`, generated from this
//! crate by cbindgen): an opaque navigator handle created from a mission log
//! folder or from `mission.toml` text and an initial state, one push
//! function per sensor stream, the estimate into the caller's struct, a
//! snapshot into the caller's buffer and a restore from it. Every function
//! returns an [`AuvnavStatus`] and no panic crosses the boundary. This file
//! holds the handle, its creation, the estimate and counters; `push.rs` the
//! push functions, `snapshot.rs` the snapshot and restore.

pub mod guard;
pub mod push;
pub mod snapshot;
pub mod types;

use std::os::raw::c_char;
use std::path::Path;

use auvnav::study::cli::{RunArgs, DEFAULT_SEED};
use auvnav::study::host::{HostInitial, HostNavigator};

use guard::{guarded, last_error_ptr, opt_str, req_str, Failure};
pub use types::{
    AuvnavCompass, AuvnavDepth, AuvnavDvl, AuvnavEstimate, AuvnavGps, AuvnavGpsFix, AuvnavImu,
    AuvnavInitialState, AuvnavOptions, AuvnavStats, AuvnavStatus,
};

/// A navigator handle (opaque to C): create it with
/// `auvnav_navigator_from_log`, `auvnav_navigator_new` or `auvnav_restore`,
/// free it with `auvnav_navigator_free`. One thread at a time may use a handle.
pub struct AuvnavNavigator {
    host: HostNavigator,
    poisoned: bool,
}

/// Run `body` on the handle `nav` (NULL and poisoned handles refused; a
/// panic poisons it).
pub(crate) unsafe fn with_nav(
    nav: *mut AuvnavNavigator,
    body: impl FnOnce(&mut HostNavigator) -> Result<AuvnavStatus, Failure>,
) -> AuvnavStatus {
    guarded(
        || {
            let h = nav.as_mut().ok_or_else(|| Failure::null("nav"))?;
            if h.poisoned {
                return Err(Failure::new(
                    AuvnavStatus::ErrPoisoned,
                    "this handle was poisoned by an earlier internal error; free it",
                ));
            }
            body(&mut h.host)
        },
        || {
            if let Some(h) = nav.as_mut() {
                h.poisoned = true;
            }
        },
    )
}

/// Build a handle with `build` and store it in `*out` (left untouched on
/// failure); failures and panics become status codes.
pub(crate) unsafe fn create(
    out: *mut *mut AuvnavNavigator,
    build: impl FnOnce() -> Result<HostNavigator, Failure>,
) -> AuvnavStatus {
    guarded(
        || {
            if out.is_null() {
                return Err(Failure::null("out"));
            }
            let host = build()?;
            *out = Box::into_raw(Box::new(AuvnavNavigator {
                host,
                poisoned: false,
            }));
            Ok(AuvnavStatus::Ok)
        },
        || {},
    )
}

/// `auvnav run`'s options for `filter` from `o` (NULL: the defaults).
unsafe fn run_args(filter: &str, o: *const AuvnavOptions) -> Result<RunArgs, Failure> {
    let mut a = RunArgs::new(filter);
    let Some(o) = o.as_ref() else {
        return Ok(a);
    };
    if o.particles > 0 {
        a.particles = Some(usize::try_from(o.particles).map_err(|_| {
            Failure::new(
                AuvnavStatus::ErrArgument,
                format!("`particles` = {} does not fit this machine", o.particles),
            )
        })?);
    }
    let f = &mut a.options;
    f.resampling = opt_str(o.resampling, "resampling")?.map(str::to_string);
    if let Some(b) = opt_str(o.backend, "backend")? {
        f.backend = b.to_string();
    }
    f.gps = opt_str(o.gps, "gps")?.map(str::to_string);
    if let Some(i) = opt_str(o.init, "init")? {
        f.init = i.to_string();
    }
    f.config = opt_str(o.config, "config")?.map(Into::into);
    a.seed = o.seed;
    Ok(a)
}

/// The options `auvnav run` uses when given none: particles and resampling
/// from the config, backend auto, GPS from the config, init sensors, seed 1,
/// no config file.
#[no_mangle]
pub extern "C" fn auvnav_options_default() -> AuvnavOptions {
    AuvnavOptions {
        particles: 0,
        resampling: std::ptr::null(),
        backend: std::ptr::null(),
        gps: std::ptr::null(),
        init: std::ptr::null(),
        seed: DEFAULT_SEED,
        config: std::ptr::null(),
    }
}

/// Create the navigator `auvnav run --log LOG_DIR --filter FILTER` replays
/// the log through (its initial state from `options->init`, the log's
/// mission.toml for the sensor noise), before its first sample; samples
/// older than its time (`auvnav_time`) are late. `options` may be NULL (the
/// defaults). On success `*out` holds the handle.
///
/// # Safety
/// `log_dir` and `filter` are NUL-terminated strings, `options` is NULL or
/// valid, `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_navigator_from_log(
    log_dir: *const c_char,
    filter: *const c_char,
    options: *const AuvnavOptions,
    out: *mut *mut AuvnavNavigator,
) -> AuvnavStatus {
    create(out, || {
        let dir = req_str(log_dir, "log_dir")?;
        let args = run_args(req_str(filter, "filter")?, options)?;
        Ok(HostNavigator::from_log(Path::new(dir), &args)?)
    })
}

/// Create a navigator from the text of a mission.toml (sensor noise
/// figures, gravity, field) and an initial state; `options->init` is not
/// used. `options` may be NULL. On success `*out` holds the handle.
///
/// # Safety
/// `filter` and `mission_toml` are NUL-terminated strings, `initial` is
/// valid, `options` is NULL or valid, `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_navigator_new(
    filter: *const c_char,
    mission_toml: *const c_char,
    initial: *const AuvnavInitialState,
    options: *const AuvnavOptions,
    out: *mut *mut AuvnavNavigator,
) -> AuvnavStatus {
    create(out, || {
        let s = initial.as_ref().ok_or_else(|| Failure::null("initial"))?;
        let init = HostInitial {
            t: s.t,
            pos: [s.x, s.y, s.z],
            q: [s.qw, s.qx, s.qy, s.qz],
            vel: [s.u, s.v, s.w],
            cov: s.has_cov.then_some(s.cov),
        };
        let args = run_args(req_str(filter, "filter")?, options)?;
        let toml = req_str(mission_toml, "mission_toml")?;
        Ok(HostNavigator::from_mission(toml, &init, &args)?)
    })
}

/// Free a handle (NULL is allowed).
///
/// # Safety
/// `nav` is NULL or a handle not yet freed.
#[no_mangle]
pub unsafe extern "C" fn auvnav_navigator_free(nav: *mut AuvnavNavigator) {
    if !nav.is_null() {
        // Dropping the filter cannot panic in practice; never unwind into C.
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            drop(Box::from_raw(nav));
        }));
    }
}

/// Process everything buffered (end of stream): measurements after the last
/// IMU sample are applied, predicting with that sample held.
///
/// # Safety
/// `nav` is a live handle.
#[no_mangle]
pub unsafe extern "C" fn auvnav_flush(nav: *mut AuvnavNavigator) -> AuvnavStatus {
    with_nav(nav, |host| {
        host.navigator_mut().flush()?;
        Ok(AuvnavStatus::Ok)
    })
}

/// The filter's time (s) into `*t`.
///
/// # Safety
/// `nav` is a live handle, `t` is writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_time(nav: *mut AuvnavNavigator, t: *mut f64) -> AuvnavStatus {
    with_nav(nav, |host| {
        let t = t.as_mut().ok_or_else(|| Failure::null("t"))?;
        *t = host.navigator().time();
        Ok(AuvnavStatus::Ok)
    })
}

/// The estimate at the filter's time into `*out`. (A particle filter moves
/// its f32 position reference to the mean here, as `auvnav run` does at each
/// output instant, so read it at the instants you want it.)
///
/// # Safety
/// `nav` is a live handle, `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_estimate(
    nav: *mut AuvnavNavigator,
    out: *mut AuvnavEstimate,
) -> AuvnavStatus {
    with_nav(nav, |host| {
        let out = out.as_mut().ok_or_else(|| Failure::null("out"))?;
        let e = host.navigator().estimate();
        let r = e.to_row();
        let mut est = AuvnavEstimate {
            t: r.t,
            x: r.pos[0],
            y: r.pos[1],
            z: r.pos[2],
            qw: r.q[0],
            qx: r.q[1],
            qy: r.q[2],
            qz: r.q[3],
            u: r.vel[0],
            v: r.vel[1],
            w: r.vel[2],
            sx: r.sigma_pos[0],
            sy: r.sigma_pos[1],
            sz: r.sigma_pos[2],
            su: r.sigma_vel[0],
            sv: r.sigma_vel[1],
            sw: r.sigma_vel[2],
            ess: r.ess.unwrap_or(f64::NAN),
            has_ess: r.ess.is_some(),
            cov_pos: [0.0; 9],
            cov_vel: [0.0; 9],
            cov_nav: [f64::NAN; 81],
            has_cov_nav: e.cov_nav.is_some(),
        };
        // nalgebra stores columns first: the transpose's storage is row-major.
        est.cov_pos
            .copy_from_slice(e.cov_pos.transpose().as_slice());
        est.cov_vel
            .copy_from_slice(e.cov_vel.transpose().as_slice());
        if let Some(c) = &e.cov_nav {
            est.cov_nav.copy_from_slice(c.transpose().as_slice());
        }
        *out = est;
        Ok(AuvnavStatus::Ok)
    })
}

/// The navigator's counters into `*out`.
///
/// # Safety
/// `nav` is a live handle, `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_stats(
    nav: *mut AuvnavNavigator,
    out: *mut AuvnavStats,
) -> AuvnavStatus {
    with_nav(nav, |host| {
        let out = out.as_mut().ok_or_else(|| Failure::null("out"))?;
        let s = host.navigator().stats();
        *out = AuvnavStats {
            pushed: s.pushed,
            imu_samples: s.imu_samples,
            measurements: s.measurements,
            late_applied: s.late_applied,
            late_dropped: s.late_dropped,
            nonfinite: s.nonfinite,
            too_far_ahead: s.too_far_ahead,
        };
        Ok(AuvnavStatus::Ok)
    })
}

/// The message of this thread's last non-zero status (an empty string
/// before any); valid until the next call that fails on this thread.
#[no_mangle]
pub extern "C" fn auvnav_last_error() -> *const c_char {
    last_error_ptr()
}

/// The name of a status code (`"AUVNAV_STATUS_OK"`, ...), a static string;
/// `"AUVNAV_STATUS_UNKNOWN"` for a value that is not a status.
#[no_mangle]
pub extern "C" fn auvnav_status_name(status: i32) -> *const c_char {
    use AuvnavStatus::*;
    let known = [
        Ok,
        LateApplied,
        LateDropped,
        NonFinite,
        ErrNull,
        ErrArgument,
        ErrIo,
        ErrFilter,
        ErrBufferTooSmall,
        ErrPanic,
        ErrPoisoned,
    ];
    let name = match known.into_iter().find(|s| *s as i32 == status) {
        Some(Ok) => c"AUVNAV_STATUS_OK",
        Some(LateApplied) => c"AUVNAV_STATUS_LATE_APPLIED",
        Some(LateDropped) => c"AUVNAV_STATUS_LATE_DROPPED",
        Some(NonFinite) => c"AUVNAV_STATUS_NON_FINITE",
        Some(ErrNull) => c"AUVNAV_STATUS_ERR_NULL",
        Some(ErrArgument) => c"AUVNAV_STATUS_ERR_ARGUMENT",
        Some(ErrIo) => c"AUVNAV_STATUS_ERR_IO",
        Some(ErrFilter) => c"AUVNAV_STATUS_ERR_FILTER",
        Some(ErrBufferTooSmall) => c"AUVNAV_STATUS_ERR_BUFFER_TOO_SMALL",
        Some(ErrPanic) => c"AUVNAV_STATUS_ERR_PANIC",
        Some(ErrPoisoned) => c"AUVNAV_STATUS_ERR_POISONED",
        None => c"AUVNAV_STATUS_UNKNOWN",
    };
    name.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last_error() -> String {
        // SAFETY: auvnav_last_error returns a NUL-terminated string owned by
        // this thread, valid until the next failing call.
        unsafe { CStr::from_ptr(auvnav_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn a_panic_becomes_a_status_and_poisons_the_handle() {
        let opts = auvnav::sim::SimOptions {
            case: auvnav::sim::Case::Ideal,
            seed: 1,
            noise: true,
            progress: false,
        };
        let log = auvnav::sim::simulate(&auvnav::sim::Scenario::quick(), &opts).unwrap();
        let toml = auvnav::log::meta_to_toml(&log.meta).unwrap();
        let init = HostInitial {
            t: 0.0,
            pos: [0.0; 3],
            q: [1.0, 0.0, 0.0, 0.0],
            vel: [1.0, 0.0, 0.0],
            cov: None,
        };
        let host = HostNavigator::from_mission(&toml, &init, &RunArgs::new("ekf")).unwrap();
        let mut nav = AuvnavNavigator {
            host,
            poisoned: false,
        };
        let p: *mut AuvnavNavigator = &mut nav;
        // SAFETY: `p` points to a live handle for the whole test.
        let status = unsafe { with_nav(p, |_| panic!("a bug inside the library")) };
        assert_eq!(status, AuvnavStatus::ErrPanic);
        assert!(
            last_error().contains("a bug inside the library"),
            "{}",
            last_error()
        );
        let mut t = f64::NAN;
        // SAFETY: as above; `t` is writable.
        assert_eq!(unsafe { auvnav_time(p, &mut t) }, AuvnavStatus::ErrPoisoned);
        assert!(t.is_nan());
        assert!(last_error().contains("poisoned"));
        // A panic outside any handle is caught too.
        let s = guarded(|| panic!("no handle"), || {});
        assert_eq!(s, AuvnavStatus::ErrPanic);
    }

    #[test]
    fn options_default_are_the_cli_defaults() {
        // SAFETY: the options hold NULL strings only.
        let a = unsafe { run_args("mapr", &auvnav_options_default()) }
            .ok()
            .unwrap();
        assert_eq!(a, RunArgs::new("mapr"));
        // SAFETY: NULL options mean the defaults.
        let b = unsafe { run_args("mapr", std::ptr::null()) }.ok().unwrap();
        assert_eq!(b, a);
    }
}
