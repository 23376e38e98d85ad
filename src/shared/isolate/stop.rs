//! Stopping cleanly on SIGINT, SIGTERM and SIGHUP, for the command line: the
//! children waited for are killed and the run's files removed before the process
//! dies of the signal.
#![allow(unsafe_code)]

use std::os::unix::ffi::OsStrExt;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicPtr, Ordering};

/// Stopping cleanly on SIGINT, SIGTERM and SIGHUP, for the command line (a library's
/// host owns its signals, so nothing here is installed unless asked): the handler
/// kills the children this process is waiting for, removes every file the run is
/// writing or has written, and then dies of the signal as it would have. Only
/// async-signal-safe calls (atomic loads, `kill`, `unlink`, `signal`, `raise`).
pub(super) static STOP_HANDLER: AtomicBool = AtomicBool::new(false);

const CHILD_SLOTS: usize = 16;
const PATH_SLOTS: usize = 4096;
static CHILDREN: [AtomicI32; CHILD_SLOTS] = [const { AtomicI32::new(0) }; CHILD_SLOTS];
/// NUL-terminated paths, leaked: the handler may read one at any moment, so none
/// is ever freed (only the command line registers, and it exits soon after).
static PATHS: [AtomicPtr<libc::c_char>; PATH_SLOTS] =
    [const { AtomicPtr::new(std::ptr::null_mut()) }; PATH_SLOTS];

pub(super) const STOP_SIGNALS: [libc::c_int; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

/// Set by the handler: no new output may start (other threads run on while it
/// works).
static STOPPING: AtomicBool = AtomicBool::new(false);

/// Whether the process is being stopped: writers start no new file.
pub fn stopping() -> bool {
    STOPPING.load(Ordering::SeqCst)
}

/// Rounds of removal, a short pause apart: a writer on another thread that was past
/// its [`stopping`] check may still create the file it had registered.
const REMOVAL_ROUNDS: usize = 3;

extern "C" fn stop(signal: libc::c_int) {
    STOPPING.store(true, Ordering::SeqCst);
    for slot in &CHILDREN {
        let pid = slot.load(Ordering::SeqCst);
        if pid > 0 {
            // SAFETY: kill is async-signal-safe; the pid is a child still waited for.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
    }
    // Files first, then the folders they were in (rmdir of a file, or of a folder
    // still holding something, fails and changes nothing).
    let pause = libc::timespec {
        tv_sec: 0,
        tv_nsec: 20_000_000,
    };
    for _ in 0..REMOVAL_ROUNDS {
        for remove in [libc::unlink, libc::rmdir] {
            for slot in &PATHS {
                let path = slot.load(Ordering::SeqCst);
                if !path.is_null() {
                    // SAFETY: unlink and rmdir are async-signal-safe; the path is a
                    // leaked C string.
                    unsafe { remove(path) };
                }
            }
        }
        // SAFETY: nanosleep is async-signal-safe; `pause` is a valid timespec.
        unsafe { libc::nanosleep(&pause, std::ptr::null_mut()) };
    }
    // SAFETY: back to the default action, then the signal again: the process ends
    // as the sender expects (status 128 + signal for a shell).
    unsafe {
        libc::signal(signal, libc::SIG_DFL);
        libc::raise(signal);
    }
}

/// Installs the handler (see [`STOP_HANDLER`]); once per process.
pub fn stop_cleanly_on_signals() {
    if STOP_HANDLER.swap(true, Ordering::SeqCst) {
        return;
    }
    for signal in STOP_SIGNALS {
        // SAFETY: a zeroed sigaction with a handler of the right signature and an
        // empty mask is a valid argument.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = stop as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// A child or a file registered with the handler; dropping it unregisters it.
pub struct Watched(Slot);

enum Slot {
    /// Nothing registered: no handler, or every slot taken.
    Nothing,
    Child(usize),
    Path(usize),
}

impl Drop for Watched {
    fn drop(&mut self) {
        match self.0 {
            Slot::Child(i) => CHILDREN[i].store(0, Ordering::SeqCst),
            Slot::Path(i) => PATHS[i].store(std::ptr::null_mut(), Ordering::SeqCst),
            Slot::Nothing => {}
        }
    }
}

/// Has the handler kill `pid` if the process is stopped while it runs.
pub fn watch_child(pid: i32) -> Watched {
    if !STOP_HANDLER.load(Ordering::SeqCst) {
        return Watched(Slot::Nothing);
    }
    let free = CHILDREN.iter().position(|c| {
        c.compare_exchange(0, pid, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
    });
    Watched(free.map_or(Slot::Nothing, Slot::Child))
}

/// Has the handler remove `path` if the process is stopped before the guard drops
/// (a temporary file); [`std::mem::forget`] the guard to keep it registered until
/// the process ends (an output of the run).
pub fn remove_on_stop(path: &Path) -> Watched {
    if !STOP_HANDLER.load(Ordering::SeqCst) {
        return Watched(Slot::Nothing);
    }
    let Ok(c_path) = std::ffi::CString::new(path.as_os_str().as_bytes()) else {
        return Watched(Slot::Nothing);
    };
    let raw = c_path.into_raw();
    let free = PATHS.iter().position(|p| {
        p.compare_exchange(
            std::ptr::null_mut(),
            raw,
            Ordering::SeqCst,
            Ordering::SeqCst,
        )
        .is_ok()
    });
    Watched(free.map_or(Slot::Nothing, Slot::Path))
}

/// Blocks the stop signals in this thread; returns the mask to restore.
pub(super) fn block_stop_signals() -> libc::sigset_t {
    // SAFETY: sigset_t values filled by sigemptyset/sigaddset; pthread_sigmask
    // writes the old mask into `old`.
    unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        let mut old: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        for signal in STOP_SIGNALS {
            libc::sigaddset(&mut set, signal);
        }
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, &mut old);
        old
    }
}

pub(super) fn restore_signal_mask(old: &libc::sigset_t) {
    // SAFETY: `old` is a mask pthread_sigmask returned.
    unsafe { libc::pthread_sigmask(libc::SIG_SETMASK, old, std::ptr::null_mut()) };
}
