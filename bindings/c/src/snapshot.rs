//! The handle's snapshot into the caller's buffer, and a new handle
//! restored from one.

use std::os::raw::c_char;

use auvnav::study::host::HostNavigator;

use crate::guard::{req_str, Failure};
use crate::types::AuvnavStatus;
use crate::{create, with_nav, AuvnavNavigator};

/// The handle's whole state as NUL-terminated JSON text into `buf`
/// (`capacity` bytes): the filter, its options and initial state, and the
/// navigator's buffer, every number bit-exact. `*len` (when `len` is not
/// NULL) receives the text's length without the NUL; when
/// `capacity <= length` nothing is written and the status is
/// `AUVNAV_STATUS_ERR_BUFFER_TOO_SMALL` (call with `buf = NULL`,
/// `capacity = 0` to learn the size).
///
/// # Safety
/// `nav` is a live handle, `buf` has `capacity` writable bytes (or is NULL
/// with `capacity` 0), `len` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_snapshot(
    nav: *mut AuvnavNavigator,
    buf: *mut c_char,
    capacity: usize,
    len: *mut usize,
) -> AuvnavStatus {
    with_nav(nav, |host| {
        let text = host.snapshot()?;
        if let Some(l) = len.as_mut() {
            *l = text.len();
        }
        if buf.is_null() || capacity <= text.len() {
            return Err(Failure::new(
                AuvnavStatus::ErrBufferTooSmall,
                format!(
                    "the snapshot needs {} bytes (its text and a NUL); the buffer has {capacity}",
                    text.len() + 1
                ),
            ));
        }
        std::ptr::copy_nonoverlapping(text.as_ptr(), buf.cast::<u8>(), text.len());
        *buf.add(text.len()) = 0;
        Ok(AuvnavStatus::Ok)
    })
}

/// A new handle from a snapshot's text (`auvnav_snapshot`): the filter
/// rebuilt with its options, its state restored; it continues with the
/// estimates the snapshotted handle would give.
///
/// # Safety
/// `snapshot` is a NUL-terminated string, `out` is writable.
#[no_mangle]
pub unsafe extern "C" fn auvnav_restore(
    snapshot: *const c_char,
    out: *mut *mut AuvnavNavigator,
) -> AuvnavStatus {
    create(out, || {
        let text = req_str(snapshot, "snapshot")?;
        Ok(HostNavigator::restore(text)?)
    })
}
