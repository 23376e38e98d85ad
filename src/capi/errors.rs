//! Status codes, the per-handle and per-thread error messages, and the guard that
//! turns every failure (an error or a panic) into a status.

use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{c_char, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;
use std::thread::ThreadId;

use crate::error::{code, Error, Result};

/// What a call did: success, or the class of its failure. The values are the
/// command line's exit codes (README, "Exit codes").
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TomomeshStatus {
    Ok = 0,
    /// Parameters that cannot work together, a missing value, or a NULL argument.
    Parameter = 2,
    /// An input file or volume that is unreadable, malformed or inconsistent.
    Input = 3,
    /// A stage could not produce a meaningful result from its input.
    Stage = 4,
    /// TetGen or CGAL failed (also when it crashed: it runs in a child process).
    Backend = 5,
    /// An output file could not be written.
    Output = 6,
    /// The progress callback cancelled the job.
    Cancelled = 7,
    /// A bug in tomomesh (a broken invariant or a panic), never the input.
    Internal = 70,
}

impl TomomeshStatus {
    fn of(error: &Error) -> TomomeshStatus {
        match error.code() {
            code::PARAMETER => TomomeshStatus::Parameter,
            code::INPUT => TomomeshStatus::Input,
            code::STAGE => TomomeshStatus::Stage,
            code::BACKEND => TomomeshStatus::Backend,
            code::OUTPUT => TomomeshStatus::Output,
            code::CANCELLED => TomomeshStatus::Cancelled,
            _ => TomomeshStatus::Internal,
        }
    }
}

/// The name of a status (`"ok"`, `"parameter"`, ... `"internal"`); a static string.
#[no_mangle]
pub extern "C" fn tomomesh_status_name(status: TomomeshStatus) -> *const c_char {
    let name: &'static str = match status {
        TomomeshStatus::Ok => "ok\0",
        TomomeshStatus::Parameter => "parameter\0",
        TomomeshStatus::Input => "input\0",
        TomomeshStatus::Stage => "stage\0",
        TomomeshStatus::Backend => "backend\0",
        TomomeshStatus::Output => "output\0",
        TomomeshStatus::Cancelled => "cancelled\0",
        TomomeshStatus::Internal => "internal\0",
    };
    name.as_ptr().cast()
}

thread_local! {
    static LAST_ERROR: RefCell<Option<CString>> = const { RefCell::new(None) };
}

/// The message of the calling thread's last failed call on any handle or none, or
/// NULL when its last call succeeded. Valid until the thread's next tomomesh call.
#[no_mangle]
pub extern "C" fn tomomesh_last_error() -> *const c_char {
    LAST_ERROR.with(|slot| {
        slot.borrow()
            .as_ref()
            .map_or(std::ptr::null(), |m| m.as_ptr())
    })
}

/// The last failure of each thread on one handle.
#[derive(Default)]
pub(crate) struct ErrorSlot {
    by_thread: Mutex<HashMap<ThreadId, CString>>,
}

impl ErrorSlot {
    fn record(&self, message: Option<CString>) {
        let mut map = self.by_thread.lock().unwrap_or_else(|p| p.into_inner());
        let id = std::thread::current().id();
        match message {
            Some(m) => {
                map.insert(id, m);
            }
            None => {
                map.remove(&id);
            }
        }
    }

    /// The calling thread's last failure on this handle, or NULL. The string lives
    /// in the map until this thread's next call on the handle replaces or clears it.
    pub(crate) fn get(&self) -> *const c_char {
        let map = self.by_thread.lock().unwrap_or_else(|p| p.into_inner());
        map.get(&std::thread::current().id())
            .map_or(std::ptr::null(), |m| m.as_ptr())
    }
}

fn c_message(error: &Error) -> CString {
    // A message with a NUL in it (from a path, say) is cut there rather than lost.
    let text = error.to_string();
    let end = text.find('\0').unwrap_or(text.len());
    CString::new(&text[..end]).unwrap_or_default()
}

fn panic_error(payload: Box<dyn std::any::Any + Send>) -> Error {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into());
    Error::internal(format!("panic inside the library: {what}"))
}

/// Runs `f`, catching panics; records the outcome in `slot` (when there is one) and
/// in the thread's last error, and returns the status.
pub(crate) fn guarded(slot: Option<&ErrorSlot>, f: impl FnOnce() -> Result<()>) -> TomomeshStatus {
    let outcome = catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| Err(panic_error(p)));
    let (status, message) = match &outcome {
        Ok(()) => (TomomeshStatus::Ok, None),
        Err(e) => (TomomeshStatus::of(e), Some(c_message(e))),
    };
    if let Some(slot) = slot {
        slot.record(message.clone());
    }
    LAST_ERROR.with(|last| *last.borrow_mut() = message);
    status
}

/// A NULL handle: a parameter error, recorded for the thread. `made_by` names the
/// function that makes such handles.
pub(crate) fn null_handle(what: &str, made_by: &str) -> TomomeshStatus {
    guarded(None, || {
        Err(Error::parameter(
            format!("the {what} handle is NULL"),
            format!("pass a handle made by {made_by} and not yet freed"),
        ))
    })
}

/// A value or pointer computed by `f` with panics caught; `fallback` on a panic.
pub(crate) fn no_panic<T>(fallback: T, f: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or(fallback)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_are_the_exit_codes_and_failures_are_kept_per_thread() {
        let slot = ErrorSlot::default();
        let status = guarded(Some(&slot), || Err(Error::stage("surface", "empty", "fix")));
        assert_eq!(status, TomomeshStatus::Stage);
        assert_eq!(status as i32, code::STAGE);
        assert!(!slot.get().is_null());
        std::thread::scope(|s| {
            s.spawn(|| assert!(slot.get().is_null(), "another thread sees no failure"));
        });
        assert_eq!(guarded(Some(&slot), || Ok(())), TomomeshStatus::Ok);
        assert!(slot.get().is_null());
        assert!(tomomesh_last_error().is_null());
    }

    #[test]
    fn a_panic_is_an_internal_status_with_its_message() {
        let status = guarded(None, || panic!("broken invariant"));
        assert_eq!(status, TomomeshStatus::Internal);
        let text = unsafe { std::ffi::CStr::from_ptr(tomomesh_last_error()) };
        assert!(text.to_str().unwrap().contains("broken invariant"));
    }
}
