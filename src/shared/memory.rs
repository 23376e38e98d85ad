//! How much memory a run may still take, and the check a stage makes before it
//! starts: a job that cannot fit is refused with the estimate and the fix, not
//! killed half-way by the kernel.
//!
//! The memory is the least of the kernel's `MemAvailable`, the room left under the
//! cgroup's limit (a batch system's job: SLURM, containers), and
//! `TOMOMESH_MEMORY_MB` where set (a limit tomomesh cannot see, or a test's).

use crate::error::{Error, Result};

/// The environment variable that caps the memory tomomesh counts on, in MB.
pub const MEMORY_LIMIT_ENV: &str = "TOMOMESH_MEMORY_MB";

/// What to do when the surfaces or their tets would take more memory than there is.
pub const MESHING_MEMORY_FIX: &str = "coarsen the surfaces (larger \
    `surface.remesh.sizing.min_size_mm` and `surface.remesh.sizing.max_size_mm`), downscale the \
    labels (`downscale`) or the grey scan (`grey_downscale`), or use a machine with more memory";

/// Caps the memory of backend processes, in MB: `NAME=MB` for one backend
/// (`TetGen=200`, `CGAL=500`), or `MB` for all. For a host that knows its limits
/// better, and for the tests of what running out of memory says.
pub const BACKEND_MEMORY_VARIABLE: &str = "TOMOMESH_BACKEND_MEMORY_MB";

/// Address space a backend's child may map beyond its parent's at the fork and
/// the memory left, for what both take while it starts.
const CHILD_ADDRESS_MARGIN: u64 = 64 << 20;

/// The memory a backend's child process gets.
#[derive(Debug, Clone, Copy)]
pub struct ChildMemory {
    /// Bytes it may take beyond its parent's (None: nothing says).
    pub room: Option<u64>,
    /// The cap on its address space, bytes.
    pub address_limit: Option<u64>,
    /// The parent's resident memory now, which the child shares at the fork.
    pub resident: u64,
}

/// What `backend`'s child, forked now, may take: the memory left (and a margin for
/// its start), or [`BACKEND_MEMORY_VARIABLE`]'s cap to the byte.
pub fn for_child(backend: &str) -> ChildMemory {
    let cap = backend_memory_cap(backend);
    let system = available_bytes();
    let extra = system
        .map(|s| s + CHILD_ADDRESS_MARGIN)
        .into_iter()
        .chain(cap)
        .min();
    ChildMemory {
        room: system.into_iter().chain(cap).min(),
        address_limit: extra
            .zip(address_space_bytes())
            .map(|(extra, mapped)| mapped + extra),
        resident: resident_bytes().unwrap_or(0),
    }
}

/// `backend`'s cap from [`BACKEND_MEMORY_VARIABLE`], in bytes.
fn backend_memory_cap(backend: &str) -> Option<u64> {
    parse_cap(&std::env::var(BACKEND_MEMORY_VARIABLE).ok()?, backend)
}

/// `value` (`NAME=MB` or `MB`) as `backend`'s cap in bytes.
fn parse_cap(value: &str, backend: &str) -> Option<u64> {
    let megabytes = match value.split_once('=') {
        Some((name, mb)) if name.trim().eq_ignore_ascii_case(backend) => mb,
        Some(_) => return None,
        None => value,
    };
    megabytes.trim().parse::<u64>().ok().map(|mb| mb << 20)
}

/// Bytes the process may still allocate, None where nothing says.
pub fn available_bytes() -> Option<u64> {
    let limits = [
        mem_available(),
        cgroup_room(),
        std::env::var(MEMORY_LIMIT_ENV)
            .ok()
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|mb| *mb >= 0.0)
            .map(|mb| (mb * (1u64 << 20) as f64) as u64),
    ];
    limits.into_iter().flatten().min()
}

/// The address space this process has mapped (VmSize), which an address-space
/// limit counts.
pub fn address_space_bytes() -> Option<u64> {
    status_kb("VmSize:").map(|kb| kb * 1024)
}

/// The largest resident memory of this process so far (VmHWM) and of any backend
/// child it ran, whichever is larger.
pub fn peak_resident_bytes() -> Option<u64> {
    let own = status_kb("VmHWM:").map(|kb| kb * 1024);
    let children = CHILD_PEAK.load(std::sync::atomic::Ordering::Relaxed);
    own.map(|own| own.max(children))
}

/// The largest resident memory of a backend child so far, bytes.
static CHILD_PEAK: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Records a backend child's resident peak (bytes, the pages it shared with this
/// process included).
pub fn record_child_peak(bytes: u64) {
    CHILD_PEAK.fetch_max(bytes, std::sync::atomic::Ordering::Relaxed);
}

/// This process's resident memory (VmRSS).
pub fn resident_bytes() -> Option<u64> {
    status_kb("VmRSS:").map(|kb| kb * 1024)
}

/// A `/proc/self/status` field in kB.
fn status_kb(field: &str) -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = text.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The room under the cgroup v2 limit of this process (None: no limit).
fn cgroup_room() -> Option<u64> {
    let cgroup = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let path = cgroup.lines().find_map(|l| l.strip_prefix("0::"))?;
    let dir = std::path::Path::new("/sys/fs/cgroup").join(path.trim_start_matches('/'));
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).ok();
    let max: u64 = read("memory.max")?.trim().parse().ok()?; // "max": no limit
    let current: u64 = read("memory.current")?.trim().parse().ok()?;
    Some(max.saturating_sub(current))
}

/// Bytes as MB below a GB, else GB.
pub fn size(bytes: u64) -> String {
    if bytes < 1_000_000_000 {
        format!("{:.1} MB", bytes as f64 / 1e6)
    } else {
        format!("{:.2} GB", bytes as f64 / 1e9)
    }
}

/// The error of `stage` whose `backend` process ran out of memory with `room`
/// bytes given beyond what this process held: said as that, and `fix`, not blamed
/// on the input.
pub fn exhausted(stage: &'static str, backend: &str, room: Option<u64>, fix: &str) -> Error {
    let room = room.map_or_else(String::new, |r| {
        format!(
            ": it could take about {} beyond this process's (the least of MemAvailable, the \
             cgroup's limit, {MEMORY_LIMIT_ENV} and {})",
            size(r),
            BACKEND_MEMORY_VARIABLE
        )
    });
    Error::stage(stage, format!("{backend} ran out of memory{room}"), fix)
}

/// Refuses `stage` when its estimated extra memory `need` does not fit in what is
/// available, naming the estimate and `fix`.
pub fn check_fits(stage: &'static str, need: u64, what: &str, fix: &str) -> Result<()> {
    match available_bytes() {
        Some(available) if need > available => Err(Error::stage(
            stage,
            format!(
                "{what} needs about {} more memory, but {} are available (the least of \
                 MemAvailable, the cgroup's limit and {MEMORY_LIMIT_ENV})",
                size(need),
                size(available)
            ),
            fix,
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_backend_cap_names_its_backend_or_all() {
        assert_eq!(parse_cap("TetGen=20", "TetGen"), Some(20 << 20));
        assert_eq!(parse_cap("tetgen = 20", "TetGen"), Some(20 << 20));
        assert_eq!(parse_cap("TetGen=20", "CGAL"), None);
        assert_eq!(parse_cap("300", "CGAL"), Some(300 << 20));
        assert_eq!(parse_cap("lots", "CGAL"), None);
    }
}
