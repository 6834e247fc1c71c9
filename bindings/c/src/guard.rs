//! The boundary: every exported function runs its body through [`guarded`],
//! which catches panics, maps library errors to status codes and keeps the
//! message for `auvnav_last_error()` (one per thread).

use std::cell::RefCell;
use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

use auvnav::Error;

use crate::types::AuvnavStatus;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// A failed call: its status and message.
pub struct Failure {
    /// The status returned to C.
    pub status: AuvnavStatus,
    /// What `auvnav_last_error()` will say.
    pub message: String,
}

impl Failure {
    /// A failure with `status` and `message`.
    pub fn new(status: AuvnavStatus, message: impl Into<String>) -> Self {
        Failure {
            status,
            message: message.into(),
        }
    }

    /// A NULL pointer where `name` was required.
    pub fn null(name: &str) -> Self {
        Failure::new(AuvnavStatus::ErrNull, format!("`{name}` is NULL"))
    }
}

impl From<Error> for Failure {
    fn from(e: Error) -> Self {
        let status = match &e {
            Error::Io { .. } => AuvnavStatus::ErrIo,
            Error::Parse { .. } | Error::Param { .. } => AuvnavStatus::ErrArgument,
            Error::Other(_) => AuvnavStatus::ErrFilter,
        };
        Failure::new(status, e.to_string())
    }
}

/// Keep `message` as this thread's last error (NUL bytes replaced).
pub fn set_last_error(message: &str) {
    let c = CString::new(message.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|m| *m.borrow_mut() = c);
}

/// The last error's text; valid until the next failing call on this thread.
pub fn last_error_ptr() -> *const c_char {
    LAST_ERROR.with(|m| m.borrow().as_ptr())
}

fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// Run `body`; a failure or a panic becomes its status with the message
/// kept. `on_panic` runs after a caught panic (to poison a handle).
pub fn guarded(
    body: impl FnOnce() -> Result<AuvnavStatus, Failure>,
    on_panic: impl FnOnce(),
) -> AuvnavStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(status)) => status,
        Ok(Err(f)) => {
            set_last_error(&f.message);
            f.status
        }
        Err(p) => {
            on_panic();
            set_last_error(&format!(
                "internal error (a Rust panic, caught at the C boundary): {}",
                panic_text(p.as_ref())
            ));
            AuvnavStatus::ErrPanic
        }
    }
}

/// The UTF-8 text at `p` (`name` in errors); `None` for NULL.
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string.
pub unsafe fn opt_str<'a>(p: *const c_char, name: &str) -> Result<Option<&'a str>, Failure> {
    if p.is_null() {
        return Ok(None);
    }
    CStr::from_ptr(p).to_str().map(Some).map_err(|e| {
        Failure::new(
            AuvnavStatus::ErrArgument,
            format!("`{name}` is not UTF-8 text: {e}"),
        )
    })
}

/// The UTF-8 text at `p`, required.
///
/// # Safety
/// As [`opt_str`].
pub unsafe fn req_str<'a>(p: *const c_char, name: &str) -> Result<&'a str, Failure> {
    opt_str(p, name)?.ok_or_else(|| Failure::null(name))
}
