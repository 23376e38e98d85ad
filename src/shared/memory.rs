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

/// Bytes the process may still allocate, None where nothing says.
pub fn available_bytes() -> Option<u64> {
    let limits = [
        mem_available(),
        cgroup_room(),
        std::env::var(MEMORY_LIMIT_ENV)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map(|mb| mb.saturating_mul(1 << 20)),
    ];
    limits.into_iter().flatten().min()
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
fn size(bytes: u64) -> String {
    if bytes < 1_000_000_000 {
        format!("{:.1} MB", bytes as f64 / 1e6)
    } else {
        format!("{:.2} GB", bytes as f64 / 1e9)
    }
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
