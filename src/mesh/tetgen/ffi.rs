//! The TetGen bridge and the child process it runs in.
//!
//! Debian's TetGen 1.5.0 frees its memory before throwing and frees it again while
//! unwinding (SIGSEGV), and its `assert()`s abort. So every call runs in a forked
//! child: the child calls TetGen, streams the mesh back through a pipe and exits;
//! TetGen's own printed diagnostics go to an in-memory file the parent reads. A
//! crash ends the child, never the caller. Fork (rather than exec of a helper) also
//! works when tomomesh is a shared library inside a solver.
#![allow(unsafe_code)]

use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

#[cxx::bridge(namespace = "tomomesh")]
mod bridge {
    struct TetgenOutput {
        points: Vec<f64>,
        tets: Vec<i32>,
        tet_regions: Vec<f64>,
        faces: Vec<i32>,
        face_markers: Vec<i32>,
    }

    unsafe extern "C++" {
        include!("tetgen/bridge.h");

        fn tetgen_tetrahedralize(
            switches: &str,
            points: &[f64],
            facet_offsets: &[u32],
            facet_vertices: &[i32],
            facet_markers: &[i32],
            regions: &[f64],
        ) -> Result<TetgenOutput>;
    }
}

/// The PLC as flat arrays, in TetGen's layout. Facets are single polygons.
pub(super) struct RawPlc<'a> {
    pub switches: &'a str,
    pub points: &'a [f64],
    pub facet_offsets: &'a [u32],
    pub facet_vertices: &'a [i32],
    pub facet_markers: &'a [i32],
    /// Per region: x, y, z, attribute, max volume (-1 for none).
    pub regions: &'a [f64],
}

/// TetGen's output as flat arrays.
pub(super) struct RawMesh {
    pub points: Vec<f64>,
    pub tets: Vec<i32>,
    pub tet_regions: Vec<f64>,
    pub faces: Vec<i32>,
    pub face_markers: Vec<i32>,
}

/// Why an isolated TetGen run produced no mesh.
pub(super) struct RawFailure {
    /// The reason as TetGen's C++ side or the child's exit status gives it.
    pub reason: String,
    /// What TetGen printed (its diagnostics name the intersecting facets).
    pub log: String,
}

const STATUS_OK: u8 = 0;
const STATUS_ERR: u8 = 1;

fn os_error(what: &str) -> RawFailure {
    RawFailure {
        reason: format!("{what}: {}", std::io::Error::last_os_error()),
        log: String::new(),
    }
}

/// Runs TetGen in a forked child process and returns its mesh or its failure.
pub(super) fn tetrahedralize_isolated(plc: &RawPlc<'_>) -> Result<RawMesh, RawFailure> {
    let mut pipe_fds = [0i32; 2];
    // SAFETY: pipe2 writes two descriptors into the array we own.
    if unsafe { libc::pipe2(pipe_fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(os_error("cannot create a pipe for the TetGen process"));
    }
    // SAFETY: both descriptors were just created and are owned by nobody else.
    let (read_end, write_end) = unsafe {
        (
            OwnedFd::from_raw_fd(pipe_fds[0]),
            OwnedFd::from_raw_fd(pipe_fds[1]),
        )
    };
    // SAFETY: memfd_create takes a NUL-terminated name and returns a new descriptor.
    let log_fd = unsafe { libc::memfd_create(c"tomomesh-tetgen-log".as_ptr(), libc::MFD_CLOEXEC) };
    if log_fd < 0 {
        return Err(os_error("cannot create the TetGen log"));
    }
    // SAFETY: log_fd is a fresh descriptor owned by this function.
    let log = unsafe { OwnedFd::from_raw_fd(log_fd) };

    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    // SAFETY: the child only calls TetGen (malloc and stdio, both reset by glibc's
    // fork handlers), writes to descriptors it owns and leaves with _exit.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(os_error("cannot start the TetGen process (fork)"));
    }
    if pid == 0 {
        drop(read_end);
        run_child(plc, write_end, log);
    }
    drop(write_end);

    let mut payload = Vec::new();
    let read_result = std::fs::File::from(read_end).read_to_end(&mut payload);
    let mut status = 0i32;
    // SAFETY: waits for the child forked above; status is a valid out-pointer.
    let waited = loop {
        let r = unsafe { libc::waitpid(pid, &mut status, 0) };
        if r == -1 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
            continue;
        }
        break r;
    };
    let log_text = read_log(&log);
    if waited != pid {
        return Err(RawFailure {
            reason: format!(
                "lost track of the TetGen process: {}",
                std::io::Error::last_os_error()
            ),
            log: log_text,
        });
    }
    if libc::WIFSIGNALED(status) {
        let signal = libc::WTERMSIG(status);
        return Err(RawFailure {
            reason: format!("TetGen crashed ({})", signal_name(signal)),
            log: log_text,
        });
    }
    if read_result.is_err() || payload.is_empty() {
        return Err(RawFailure {
            reason: format!(
                "TetGen process ended (exit status {}) without a result",
                libc::WEXITSTATUS(status)
            ),
            log: log_text,
        });
    }
    match payload[0] {
        STATUS_OK => decode_mesh(&payload[1..]).ok_or_else(|| RawFailure {
            reason: "TetGen process returned a truncated mesh".into(),
            log: log_text,
        }),
        _ => Err(RawFailure {
            reason: String::from_utf8_lossy(&payload[1..]).into_owned(),
            log: log_text,
        }),
    }
}

fn run_child(plc: &RawPlc<'_>, write_end: OwnedFd, log: OwnedFd) -> ! {
    // SAFETY: redirects this child's stdout/stderr (TetGen's printf) into the log.
    unsafe {
        libc::dup2(log.as_raw_fd(), 1);
        libc::dup2(log.as_raw_fd(), 2);
    }
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        bridge::tetgen_tetrahedralize(
            plc.switches,
            plc.points,
            plc.facet_offsets,
            plc.facet_vertices,
            plc.facet_markers,
            plc.regions,
        )
    }));
    let mut message = Vec::new();
    match result {
        Ok(Ok(out)) => {
            message.push(STATUS_OK);
            encode_f64(&mut message, &out.points);
            encode_i32(&mut message, &out.tets);
            encode_f64(&mut message, &out.tet_regions);
            encode_i32(&mut message, &out.faces);
            encode_i32(&mut message, &out.face_markers);
        }
        Ok(Err(e)) => {
            message.push(STATUS_ERR);
            message.extend_from_slice(e.what().as_bytes());
        }
        Err(_) => {
            message.push(STATUS_ERR);
            message.extend_from_slice(b"panic in the TetGen process");
        }
    }
    let mut pipe = std::fs::File::from(write_end);
    let written = pipe.write_all(&message).is_ok();
    // SAFETY: flushes C stdio so TetGen's buffered output reaches the log, then
    // leaves without running the parent's atexit handlers or destructors.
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

fn signal_name(signal: i32) -> String {
    let name = match signal {
        libc::SIGSEGV => "SIGSEGV, a memory fault",
        libc::SIGABRT => "SIGABRT, a failed assertion",
        libc::SIGKILL => "SIGKILL, probably the out-of-memory killer",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        _ => "signal",
    };
    format!("{name} {signal}")
}

fn encode_f64(out: &mut Vec<u8>, values: &[f64]) {
    out.extend_from_slice(&(values.len() as u64).to_le_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn encode_i32(out: &mut Vec<u8>, values: &[i32]) {
    out.extend_from_slice(&(values.len() as u64).to_le_bytes());
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

struct Decoder<'a> {
    bytes: &'a [u8],
}

impl Decoder<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        if self.bytes.len() < n {
            return None;
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Some(head)
    }

    fn len(&mut self) -> Option<usize> {
        let raw = self.take(8)?;
        usize::try_from(u64::from_le_bytes(raw.try_into().ok()?)).ok()
    }

    fn f64s(&mut self) -> Option<Vec<f64>> {
        let n = self.len()?;
        let raw = self.take(n.checked_mul(8)?)?;
        Some(
            raw.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect(),
        )
    }

    fn i32s(&mut self) -> Option<Vec<i32>> {
        let n = self.len()?;
        let raw = self.take(n.checked_mul(4)?)?;
        Some(
            raw.chunks_exact(4)
                .map(|c| i32::from_le_bytes(c.try_into().unwrap()))
                .collect(),
        )
    }
}

fn decode_mesh(bytes: &[u8]) -> Option<RawMesh> {
    let mut d = Decoder { bytes };
    let mesh = RawMesh {
        points: d.f64s()?,
        tets: d.i32s()?,
        tet_regions: d.f64s()?,
        faces: d.i32s()?,
        face_markers: d.i32s()?,
    };
    d.bytes.is_empty().then_some(mesh)
}
