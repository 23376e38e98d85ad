//! The CGAL bridge. Private: the safe API is in `super`.
#![allow(unsafe_code)]

#[cxx::bridge(namespace = "tomomesh")]
pub(super) mod bridge {
    struct SoupCheck {
        /// Pairs of intersecting triangle indices, flattened, at most `max_reported`.
        intersecting_pairs: Vec<u32>,
        intersecting_count: u64,
        degenerate: Vec<u32>,
    }

    struct RemeshedPatch {
        /// Flattened coordinates of the remeshed patch's vertices.
        points: Vec<f64>,
        triangles: Vec<u32>,
        /// Per vertex: the input vertex it still is (kept in place), or -1 for a
        /// new or moved vertex.
        kept: Vec<i64>,
    }

    unsafe extern "C++" {
        include!("cgal/bridge.h");

        fn cgal_check_triangle_soup(
            points: &[f64],
            triangles: &[u32],
            max_reported: u64,
        ) -> Result<SoupCheck>;

        fn cgal_remesh_patch(
            points: &[f64],
            triangles: &[u32],
            constrained: &[u8],
            target_edge_length: f64,
            iterations: u32,
        ) -> Result<RemeshedPatch>;
    }
}

/// Runs `work` in a forked child process and returns the bytes it produced, or
/// why it produced none: CGAL's own bugs (a segfault in 5.5's remeshing was seen)
/// then end the child, never the caller. `work` must not use rayon (the child has
/// only the calling thread).
pub(super) fn run_isolated(
    work: impl FnOnce() -> Result<Vec<u8>, String>,
) -> Result<Vec<u8>, String> {
    use std::io::{Read, Write};
    use std::os::fd::{FromRawFd, OwnedFd};
    let mut fds = [0i32; 2];
    // SAFETY: pipe2 writes two descriptors into the array we own.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(format!(
            "cannot create a pipe: {}",
            std::io::Error::last_os_error()
        ));
    }
    // SAFETY: both descriptors were just created and are owned by nobody else.
    let (read_end, write_end) =
        unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    let _ = std::io::stdout().flush();
    let _ = std::io::stderr().flush();
    // SAFETY: the child runs CGAL on its own copy of the memory (malloc is reset by
    // glibc's fork handlers), writes to a descriptor it owns and leaves with _exit.
    let pid = unsafe { libc::fork() };
    if pid < 0 {
        return Err(format!(
            "cannot start a process (fork): {}",
            std::io::Error::last_os_error()
        ));
    }
    if pid == 0 {
        drop(read_end);
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(work));
        let mut message = Vec::new();
        match result {
            Ok(Ok(bytes)) => {
                message.push(0u8);
                message.extend(bytes);
            }
            Ok(Err(reason)) => {
                message.push(1u8);
                message.extend_from_slice(reason.as_bytes());
            }
            Err(_) => {
                message.push(1u8);
                message.extend_from_slice(b"panic in the CGAL process");
            }
        }
        let written = std::fs::File::from(write_end).write_all(&message).is_ok();
        // SAFETY: leaves the child without running the parent's handlers.
        unsafe { libc::_exit(if written { 0 } else { 1 }) }
    }
    drop(write_end);
    let mut payload = Vec::new();
    let read = std::fs::File::from(read_end).read_to_end(&mut payload);
    let mut status = 0i32;
    let waited = loop {
        // SAFETY: waits for the child forked above; status is a valid out-pointer.
        let r = unsafe { libc::waitpid(pid, &mut status, 0) };
        if r == -1 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
            continue;
        }
        break r;
    };
    if waited != pid {
        return Err(format!(
            "lost track of the CGAL process: {}",
            std::io::Error::last_os_error()
        ));
    }
    if libc::WIFSIGNALED(status) {
        return Err(format!("CGAL crashed (signal {})", libc::WTERMSIG(status)));
    }
    match (read, payload.first()) {
        (Ok(_), Some(0)) => Ok(payload.split_off(1)),
        (Ok(_), Some(_)) => Err(String::from_utf8_lossy(&payload[1..]).into_owned()),
        _ => Err(format!(
            "the CGAL process ended (exit status {}) without a result",
            libc::WEXITSTATUS(status)
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::run_isolated;

    #[test]
    fn a_crash_in_the_child_comes_back_as_an_error() {
        let crashed = run_isolated(|| {
            // SAFETY: ends this (child) process with the signal a CGAL bug raises
            // (Rust's own handler, for stack overflows, would let raise() return).
            unsafe {
                libc::signal(libc::SIGSEGV, libc::SIG_DFL);
                libc::raise(libc::SIGSEGV);
            }
            Ok(Vec::new())
        });
        assert_eq!(crashed, Err("CGAL crashed (signal 11)".to_string()));
        assert_eq!(run_isolated(|| Ok(vec![7, 8])), Ok(vec![7, 8]));
        assert_eq!(run_isolated(|| Err("no".into())), Err("no".to_string()));
    }
}
