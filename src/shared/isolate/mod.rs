//! Runs C++ work (TetGen, CGAL) in a forked child process and brings its result, or
//! the reason it has none, back through a pipe.
//!
//! Debian's TetGen 1.5.0 frees its memory before throwing and again while unwinding
//! (SIGSEGV), its `assert()`s abort, and CGAL 5.5's remeshing was seen to segfault:
//! none of that may end the caller. The child works on a copy-on-write image of the
//! caller's memory, writes one encoded [`Message`] to the pipe and leaves with
//! `_exit`; what it prints goes to an in-memory file the parent reads (TetGen
//! explains its failures only there). Fork rather than exec of a helper binary, so
//! that this also works when tomomesh is a shared library inside a solver.
//!
//! The child has only the calling thread: work run here must not use rayon.
//! This module holds all of the crate's libc `unsafe`.
#![allow(unsafe_code)]

use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

mod stop;

use stop::{block_stop_signals, restore_signal_mask, STOP_HANDLER, STOP_SIGNALS};
pub use stop::{remove_on_stop, stop_cleanly_on_signals, stopping, watch_child, Watched};

/// A value the child sends back: a flat, length-prefixed little-endian encoding.
pub(crate) trait Message: Sized {
    fn encode(&self, out: &mut Encoder);
    fn decode(input: &mut Decoder<'_>) -> Option<Self>;
}

/// Writes arrays as a u64 length followed by their elements.
#[derive(Default)]
pub(crate) struct Encoder {
    bytes: Vec<u8>,
}

impl Encoder {
    fn array<const N: usize, T: Copy>(&mut self, values: &[T], to: fn(T) -> [u8; N]) {
        self.len(values.len());
        values
            .iter()
            .for_each(|&v| self.bytes.extend_from_slice(&to(v)));
    }

    pub fn f64s(&mut self, values: &[f64]) {
        self.array(values, f64::to_le_bytes);
    }

    pub fn i32s(&mut self, values: &[i32]) {
        self.array(values, i32::to_le_bytes);
    }

    pub fn u32s(&mut self, values: &[u32]) {
        self.array(values, u32::to_le_bytes);
    }

    pub fn i64s(&mut self, values: &[i64]) {
        self.array(values, i64::to_le_bytes);
    }

    pub fn len(&mut self, n: usize) {
        self.bytes.extend_from_slice(&(n as u64).to_le_bytes());
    }
}

/// Reads what [`Encoder`] wrote; `None` when the input is truncated.
pub(crate) struct Decoder<'a> {
    bytes: &'a [u8],
}

impl<'a> Decoder<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if self.bytes.len() < n {
            return None;
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Some(head)
    }

    pub fn len(&mut self) -> Option<usize> {
        usize::try_from(u64::from_le_bytes(self.take(8)?.try_into().ok()?)).ok()
    }

    fn array<const N: usize, T>(&mut self, from: fn([u8; N]) -> T) -> Option<Vec<T>> {
        let n = self.len()?;
        let raw = self.take(n.checked_mul(N)?)?;
        Some(
            raw.chunks_exact(N)
                .map(|c| from(c.try_into().expect("chunks of N bytes")))
                .collect(),
        )
    }

    pub fn f64s(&mut self) -> Option<Vec<f64>> {
        self.array(f64::from_le_bytes)
    }

    pub fn i32s(&mut self) -> Option<Vec<i32>> {
        self.array(i32::from_le_bytes)
    }

    pub fn u32s(&mut self) -> Option<Vec<u32>> {
        self.array(u32::from_le_bytes)
    }

    pub fn i64s(&mut self) -> Option<Vec<i64>> {
        self.array(i64::from_le_bytes)
    }
}

/// Why isolated work produced no result.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Failure {
    /// What the work reported (the C++ exception's message), or how the child died
    /// (the signal, by name, and what it usually means).
    pub reason: String,
    /// What the child printed on stdout and stderr.
    pub log: String,
    /// The caller's check (see [`with_cancel_check`]) stopped the work: the child
    /// was killed.
    pub cancelled: bool,
    /// The child ran out of the memory it was given: an allocation failed (its
    /// message, or the C++ allocation marker in its log), the kernel's
    /// out-of-memory killer took it, or it crashed at a peak near its room.
    pub out_of_memory: bool,
    /// The memory the child was given beyond the parent's (None: no limit known).
    pub room_bytes: Option<u64>,
}

/// What the C++ bridges write to the log when an allocation fails (`guard.h`),
/// before unwinding, which Debian's TetGen may not survive.
const OUT_OF_MEMORY_MARKER: &str = "tomomesh: out of memory";

/// How often a cancellable run asks its check, while its child works.
const CANCEL_POLL_MS: i32 = 200;

thread_local! {
    static CANCEL_CHECK: std::cell::RefCell<Option<std::rc::Rc<dyn Fn() -> bool>>> =
        const { std::cell::RefCell::new(None) };
}

/// Runs `f` with `keep_going` asked about every 0.2 s while isolated work started
/// on this thread runs; when it returns false the child is killed and the work fails
/// with [`Failure::cancelled`] set. Work started on other threads is not asked.
pub fn with_cancel_check<R>(keep_going: impl Fn() -> bool + 'static, f: impl FnOnce() -> R) -> R {
    /// Puts the previous check back, also when `f` unwinds.
    struct Restore(Option<std::rc::Rc<dyn Fn() -> bool>>);
    impl Drop for Restore {
        fn drop(&mut self) {
            let previous = self.0.take();
            CANCEL_CHECK.with(|c| *c.borrow_mut() = previous);
        }
    }
    let _restore = Restore(CANCEL_CHECK.with(|c| c.replace(Some(std::rc::Rc::new(keep_going)))));
    f()
}

/// Set to a backend's name (`TetGen`, `CGAL`), its child process crashes with
/// SIGSEGV before working: lets callers (and our tests) check that a backend
/// crash comes back as an error and the process lives.
pub const CRASH_VARIABLE: &str = "TOMOMESH_CRASH_BACKEND";

const STATUS_OK: u8 = 0;
const STATUS_ERR: u8 = 1;

/// Runs `work` in a forked child of this process and returns its result. `backend`
/// names the library in messages ("TetGen", "CGAL").
pub(crate) fn run<T: Message>(
    backend: &str,
    work: impl FnOnce() -> Result<T, String>,
) -> Result<T, Failure> {
    let os_failure = |what: &str| Failure {
        reason: format!(
            "cannot run {backend} in a child process: {what}: {}",
            std::io::Error::last_os_error()
        ),
        log: String::new(),
        cancelled: false,
        out_of_memory: false,
        room_bytes: None,
    };
    // The child's allocations fail, and it reports that, before the kernel's
    // out-of-memory killer picks a victim (perhaps this process).
    let memory = crate::shared::memory::for_child(backend);
    let mut fds = [0i32; 2];
    // SAFETY: pipe2 writes two descriptors into the array we own.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(os_failure("pipe"));
    }
    // SAFETY: both descriptors were just created and are owned by nobody else.
    let (read_end, write_end) =
        unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    // SAFETY: memfd_create takes a NUL-terminated name and returns a new descriptor.
    let log_fd =
        unsafe { libc::memfd_create(c"tomomesh-isolated-log".as_ptr(), libc::MFD_CLOEXEC) };
    if log_fd < 0 {
        return Err(os_failure("memfd_create"));
    }
    // SAFETY: log_fd is a fresh descriptor owned by this function.
    let log = unsafe { OwnedFd::from_raw_fd(log_fd) };
    // Read before the fork: the child of a threaded process must not take std's
    // environment lock.
    let inject_crash = std::env::var(CRASH_VARIABLE).is_ok_and(|v| v.eq_ignore_ascii_case(backend));
    quiet_panic_hook_in_children();
    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    // The stop signals wait until the child is registered: a stop in between would
    // leave it running.
    let blocked = block_stop_signals();
    // SAFETY: the child only runs `work` on its copy of the memory (malloc and stdio
    // are reset by glibc's fork handlers), writes to descriptors it owns and leaves
    // with _exit.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        restore_signal_mask(&blocked);
        return Err(os_failure("fork"));
    }
    if pid == 0 {
        drop(read_end);
        // Our handler is not the child's: a stopped child just dies. (A host's own
        // handlers stay: they are the host's business.)
        if STOP_HANDLER.load(Ordering::SeqCst) {
            for signal in STOP_SIGNALS {
                // SAFETY: resets a signal to its default action.
                unsafe { libc::signal(signal, libc::SIG_DFL) };
            }
        }
        restore_signal_mask(&blocked);
        if let Some(limit) = memory.address_limit {
            limit_address_space(limit);
        }
        run_child(backend, work, write_end, &log, inject_crash);
    }
    let _watched = watch_child(pid);
    restore_signal_mask(&blocked);
    drop(write_end);
    let mut payload = Vec::new();
    let check = CANCEL_CHECK.with(|c| c.borrow().clone());
    let (read, cancelled) = match check {
        Some(keep_going) => read_while(read_end, &mut payload, pid, &*keep_going),
        None => (
            std::fs::File::from(read_end).read_to_end(&mut payload),
            false,
        ),
    };
    let (waited, status, peak) = reap(pid);
    crate::shared::memory::record_child_peak(peak);
    let signal = libc::WIFSIGNALED(status).then(|| libc::WTERMSIG(status));
    let ending = Ending {
        log: read_log(&log),
        cancelled,
        signal,
        // ru_maxrss counts the pages shared with the parent.
        peak_bytes: peak.saturating_sub(memory.resident),
        room_bytes: memory.room,
    };
    let fail = |reason: String| Err(ending.failure(reason));
    if cancelled {
        return fail(format!("{backend} was stopped by the caller"));
    }
    if waited != pid {
        return fail(format!(
            "lost track of the {backend} process: {}",
            std::io::Error::last_os_error()
        ));
    }
    if let Some(signal) = signal {
        return fail(crash_reason(backend, signal));
    }
    match (read, payload.split_first()) {
        (Ok(_), Some((&STATUS_OK, body))) => {
            let mut decoder = Decoder { bytes: body };
            match T::decode(&mut decoder) {
                Some(value) if decoder.bytes.is_empty() => Ok(value),
                _ => fail(format!("the {backend} process returned a truncated result")),
            }
        }
        (Ok(_), Some((_, reason))) => fail(String::from_utf8_lossy(reason).into_owned()),
        _ => fail(format!(
            "the {backend} process ended (exit status {}) without a result",
            libc::WEXITSTATUS(status)
        )),
    }
}

/// Waits for child `pid`: what `wait4` returned, the status and the child's peak
/// resident memory in bytes.
fn reap(pid: libc::pid_t) -> (libc::pid_t, i32, u64) {
    let mut status = 0i32;
    // SAFETY: rusage is plain data, zero a valid value.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let waited = loop {
        // SAFETY: waits for the child forked by our caller; status and usage are
        // valid out-pointers.
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if r == -1 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
            continue;
        }
        break r;
    };
    // ru_maxrss is in KiB on Linux.
    (waited, status, (usage.ru_maxrss.max(0) as u64) << 10)
}

/// How a child ended, for its [`Failure`].
struct Ending {
    log: String,
    cancelled: bool,
    signal: Option<i32>,
    /// The child's resident peak beyond what it shared with this process at the
    /// fork.
    peak_bytes: u64,
    room_bytes: Option<u64>,
}

impl Ending {
    fn failure(&self, reason: String) -> Failure {
        let out_of_memory = !self.cancelled
            && (reason.contains("out of memory")
                || self.log.contains(OUT_OF_MEMORY_MARKER)
                || self.signal == Some(libc::SIGKILL)
                || crashed_near_room(self.signal, self.peak_bytes, self.room_bytes));
        Failure {
            reason,
            log: self.log.clone(),
            cancelled: self.cancelled,
            out_of_memory,
            room_bytes: self.room_bytes,
        }
    }
}

/// Whether a child that died of `signal` at a resident peak of `peak` most likely
/// ran out of its `room`: a memory fault or an abort (Debian's TetGen frees its
/// memory twice when an allocation fails) at three quarters of it or more.
fn crashed_near_room(signal: Option<i32>, peak: u64, room: Option<u64>) -> bool {
    matches!(signal, Some(libc::SIGSEGV | libc::SIGABRT | libc::SIGBUS))
        && room.is_some_and(|room| peak.saturating_mul(4) >= room.saturating_mul(3))
}

/// Caps this (child) process's address space at `limit` bytes, the soft limit
/// only.
fn limit_address_space(limit: u64) {
    // SAFETY: getrlimit and setrlimit take a valid rlimit pointer; this process's
    // own limit only.
    unsafe {
        let mut current: libc::rlimit = std::mem::zeroed();
        if libc::getrlimit(libc::RLIMIT_AS, &mut current) == 0 {
            current.rlim_cur = current.rlim_cur.min(limit as libc::rlim_t);
            libc::setrlimit(libc::RLIMIT_AS, &current);
        }
    }
}

/// Set in a forked child only (its memory is its own).
static IN_CHILD: AtomicBool = AtomicBool::new(false);

/// Wraps the process's panic hook, once, so that it does nothing in a forked child:
/// the default hook takes std's backtrace lock, which another thread of the parent
/// may have held at the fork (while it printed a panic), and the child would wait
/// for it forever. The child reports its panic through the pipe instead.
fn quiet_panic_hook_in_children() {
    static WRAPPED: Once = Once::new();
    WRAPPED.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !IN_CHILD.load(Ordering::Relaxed) {
                previous(info);
            }
        }));
    });
}

/// Reads the child's result from `read_end` into `payload`, asking `keep_going`
/// whenever nothing came for a while; kills the child when it says stop. Returns the
/// read's outcome and whether the child was stopped.
fn read_while(
    read_end: OwnedFd,
    payload: &mut Vec<u8>,
    pid: libc::pid_t,
    keep_going: &dyn Fn() -> bool,
) -> (std::io::Result<usize>, bool) {
    let mut file = std::fs::File::from(read_end);
    let mut chunk = [0u8; 1 << 16];
    loop {
        let mut poll = libc::pollfd {
            fd: file.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd for a descriptor we own.
        let ready = unsafe { libc::poll(&mut poll, 1, CANCEL_POLL_MS) };
        if ready == 0 {
            if !keep_going() {
                // SAFETY: kills the child forked by our caller, not yet reaped.
                unsafe { libc::kill(pid, libc::SIGKILL) };
                return (Ok(payload.len()), true);
            }
            continue;
        }
        if ready < 0 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
            continue;
        }
        match file.read(&mut chunk) {
            Ok(0) => return (Ok(payload.len()), false),
            Ok(n) => payload.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return (Err(e), false),
        }
    }
}

fn run_child<T: Message>(
    backend: &str,
    work: impl FnOnce() -> Result<T, String>,
    write_end: OwnedFd,
    log: &OwnedFd,
    inject_crash: bool,
) -> ! {
    IN_CHILD.store(true, Ordering::Relaxed);
    // SAFETY: sends this child's stdout and stderr (C++ printf and iostreams) to the log.
    unsafe {
        libc::dup2(log.as_raw_fd(), 1);
        libc::dup2(log.as_raw_fd(), 2);
    }
    if inject_crash {
        // SAFETY: raise only signals this child, which the parent then reports.
        unsafe { libc::raise(libc::SIGSEGV) };
    }
    let mut message = Vec::new();
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)) {
        Ok(Ok(value)) => {
            let mut encoder = Encoder::default();
            value.encode(&mut encoder);
            message.push(STATUS_OK);
            message.extend(encoder.bytes);
        }
        Ok(Err(reason)) => {
            message.push(STATUS_ERR);
            message.extend_from_slice(reason.as_bytes());
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned());
            message.push(STATUS_ERR);
            let text = match what {
                Some(what) => format!("panic in the {backend} process: {what}"),
                None => format!("panic in the {backend} process"),
            };
            message.extend_from_slice(text.as_bytes());
        }
    }
    let written = std::fs::File::from(write_end).write_all(&message).is_ok();
    // SAFETY: flushes C stdio so buffered output reaches the log, then leaves
    // without running the parent's atexit handlers or destructors.
    unsafe {
        libc::fflush(std::ptr::null_mut());
        libc::_exit(if written { 0 } else { 1 })
    }
}

fn read_log(log: &OwnedFd) -> String {
    // SAFETY: rewinds a descriptor we own.
    unsafe { libc::lseek(log.as_raw_fd(), 0, libc::SEEK_SET) };
    let mut text = Vec::new();
    if let Ok(dup) = log.try_clone() {
        let _ = std::fs::File::from(dup).read_to_end(&mut text);
    }
    String::from_utf8_lossy(&text).into_owned()
}

/// How a child killed by `signal` is reported: the signal by name and what it
/// usually means.
fn crash_reason(backend: &str, signal: i32) -> String {
    let (name, meaning) = match signal {
        libc::SIGSEGV => (
            "SIGSEGV",
            "a memory fault, a bug in the library on this input",
        ),
        libc::SIGABRT => ("SIGABRT", "a failed assertion or an uncaught exception"),
        libc::SIGKILL => ("SIGKILL", "probably the out-of-memory killer"),
        libc::SIGBUS => (
            "SIGBUS",
            "a memory fault, or the disk behind a mapping is full",
        ),
        libc::SIGFPE => ("SIGFPE", "an arithmetic fault"),
        libc::SIGILL => ("SIGILL", "an illegal instruction"),
        _ => ("signal", "an unexpected signal"),
    };
    format!("{backend} crashed ({name}, signal {signal}: {meaning})")
}

impl Message for Vec<u8> {
    fn encode(&self, out: &mut Encoder) {
        out.len(self.len());
        out.bytes.extend_from_slice(self);
    }

    fn decode(input: &mut Decoder<'_>) -> Option<Self> {
        let n = input.len()?;
        input.take(n).map(<[u8]>::to_vec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_errors_and_crashes_come_back() {
        assert_eq!(run("test", || Ok(vec![7u8, 8])), Ok(vec![7, 8]));
        let failed = run::<Vec<u8>>("test", || {
            // Straight to the descriptor: the test harness captures print! itself.
            let _ = std::io::stderr().write_all(b"what the child printed\n");
            Err("no".into())
        })
        .unwrap_err();
        assert_eq!(failed.reason, "no");
        assert!(failed.log.contains("what the child printed"), "{failed:?}");
        let crashed = run::<Vec<u8>>("CGAL", || {
            // SAFETY: ends this (child) process with the signal a C++ bug raises
            // (Rust's own handler, for stack overflows, would let raise() return).
            unsafe {
                libc::signal(libc::SIGSEGV, libc::SIG_DFL);
                libc::raise(libc::SIGSEGV);
            }
            Ok(Vec::new())
        })
        .unwrap_err();
        assert_eq!(
            crashed.reason,
            "CGAL crashed (SIGSEGV, signal 11: a memory fault, a bug in the library on this input)"
        );
        let panicked = run::<Vec<u8>>("TetGen", || panic!("boom")).unwrap_err();
        assert_eq!(panicked.reason, "panic in the TetGen process: boom");
    }

    #[test]
    fn a_child_panics_while_another_thread_of_the_parent_panics() {
        // A thread that panics over and over holds std's backtrace lock, now and
        // then, at the moment of a fork: the child must still report its panic.
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let panicker = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let _ = std::panic::catch_unwind(|| panic!("elsewhere"));
                }
            })
        };
        for _ in 0..200 {
            let failed = run::<Vec<u8>>("TetGen", || panic!("boom")).unwrap_err();
            assert_eq!(failed.reason, "panic in the TetGen process: boom");
        }
        stop.store(true, Ordering::Relaxed);
        panicker.join().unwrap();
    }

    #[test]
    fn arrays_round_trip_and_truncation_is_caught() {
        let mut e = Encoder::default();
        e.f64s(&[1.5, -2.0]);
        e.i32s(&[-3]);
        e.u32s(&[4, 5]);
        e.i64s(&[-6]);
        let mut d = Decoder { bytes: &e.bytes };
        assert_eq!(d.f64s(), Some(vec![1.5, -2.0]));
        assert_eq!(d.i32s(), Some(vec![-3]));
        assert_eq!(d.u32s(), Some(vec![4, 5]));
        assert_eq!(d.i64s(), Some(vec![-6]));
        let mut short = Decoder {
            bytes: &e.bytes[..e.bytes.len() - 1],
        };
        assert!(short.f64s().is_some() && short.i32s().is_some() && short.u32s().is_some());
        assert_eq!(short.i64s(), None);
    }
}
