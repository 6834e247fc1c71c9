//! One push function per sensor stream: the C row struct to the values of
//! its CSV row, through the library's sample builder, into the navigator;
//! the outcome as a status code.

use auvnav::study::host::{sample_from_values, PushOutcome};

use crate::guard::{set_last_error, Failure};
use crate::types::{
    AuvnavCompass, AuvnavDepth, AuvnavDvl, AuvnavGps, AuvnavGpsFix, AuvnavImu, AuvnavStatus,
};
use crate::{with_nav, AuvnavNavigator};

/// Push `values` (one CSV row of `stream`) read from the C row at `row`.
unsafe fn push_row<R>(
    nav: *mut AuvnavNavigator,
    row: *const R,
    stream: &str,
    values: impl FnOnce(&R) -> Vec<f64>,
) -> AuvnavStatus {
    with_nav(nav, |host| {
        let r = row.as_ref().ok_or_else(|| Failure::null("row"))?;
        let sample = sample_from_values(stream, &values(r))?;
        let now = host.navigator().time();
        let (status, what) = match host.push(sample)? {
            PushOutcome::Accepted => return Ok(AuvnavStatus::Ok),
            PushOutcome::LateApplied => (
                AuvnavStatus::LateApplied,
                "older than the filter's time: applied at the current time",
            ),
            PushOutcome::LateDropped => (
                AuvnavStatus::LateDropped,
                "older than the filter's time: dropped",
            ),
            PushOutcome::NonFinite => (
                AuvnavStatus::NonFinite,
                "holds a NaN or an infinity: not used",
            ),
        };
        set_last_error(&format!(
            "{stream} sample at t = {} s (filter time {now} s) {what}",
            sample.t()
        ));
        Ok(status)
    })
}

/// Push one IMU sample (`imu.csv`'s row). Samples may come in any
/// interleaving of streams; the IMU is the navigator's clock.
///
/// # Safety
/// `nav` is a live handle, `row` is valid.
#[no_mangle]
pub unsafe extern "C" fn auvnav_push_imu(
    nav: *mut AuvnavNavigator,
    row: *const AuvnavImu,
) -> AuvnavStatus {
    push_row(nav, row, "imu", |r| {
        vec![r.t, r.ax, r.ay, r.az, r.gx, r.gy, r.gz]
    })
}

/// Push one compass sample (`compass.csv`'s row).
///
/// # Safety
/// `nav` is a live handle, `row` is valid.
#[no_mangle]
pub unsafe extern "C" fn auvnav_push_compass(
    nav: *mut AuvnavNavigator,
    row: *const AuvnavCompass,
) -> AuvnavStatus {
    push_row(nav, row, "compass", |r| {
        vec![r.t, r.roll, r.pitch, r.bx, r.by, r.bz]
    })
}

/// Push one DVL sample (`dvl.csv`'s row).
///
/// # Safety
/// `nav` is a live handle, `row` is valid.
#[no_mangle]
pub unsafe extern "C" fn auvnav_push_dvl(
    nav: *mut AuvnavNavigator,
    row: *const AuvnavDvl,
) -> AuvnavStatus {
    push_row(nav, row, "dvl", |r| vec![r.t, r.b1, r.b2, r.b3, r.b4])
}

/// Push one satellite's pseudo-range (`gps.csv`'s row); rows with equal `t`
/// form one epoch.
///
/// # Safety
/// `nav` is a live handle, `row` is valid.
#[no_mangle]
pub unsafe extern "C" fn auvnav_push_gps(
    nav: *mut AuvnavNavigator,
    row: *const AuvnavGps,
) -> AuvnavStatus {
    push_row(nav, row, "gps", |r| {
        vec![r.t, f64::from(r.sat), r.sx, r.sy, r.sz, r.pr]
    })
}

/// Push one GPS position fix (`gps_fix.csv`'s row).
///
/// # Safety
/// `nav` is a live handle, `row` is valid.
#[no_mangle]
pub unsafe extern "C" fn auvnav_push_gps_fix(
    nav: *mut AuvnavNavigator,
    row: *const AuvnavGpsFix,
) -> AuvnavStatus {
    push_row(nav, row, "gps_fix", |r| {
        vec![r.t, r.x, r.y, r.z, r.sigma_h, r.sigma_v]
    })
}

/// Push one depth sample (`depth.csv`'s row).
///
/// # Safety
/// `nav` is a live handle, `row` is valid.
#[no_mangle]
pub unsafe extern "C" fn auvnav_push_depth(
    nav: *mut AuvnavNavigator,
    row: *const AuvnavDepth,
) -> AuvnavStatus {
    push_row(nav, row, "depth", |r| vec![r.t, r.z])
}
