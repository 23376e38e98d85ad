//! What the commands print: one-line summaries of each run.
//! [`imaging`] the sample, phases and particles; [`summary`] the whole mesh run and
//! the surface stage; [`compare`] two meshes side by side.

use std::path::Path;

use tomomesh::phantom::Truth;
use tomomesh::pipeline::{DemoRun, ScanInfo};

/// Appends a line to a report string.
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

mod compare;
mod imaging;
mod summary;

pub use compare::compare;
pub use imaging::label;
pub use summary::{mesh, surface};

/// Prints a report; a closed pipe (`| head`) is not an error.
pub fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

pub(super) fn paths(written: &[std::path::PathBuf]) -> String {
    written
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

pub fn phantom(truth: &Truth, size: usize, out: &Path, seconds: f64) {
    let t = truth;
    print_out(&format!(
        "phantom {size}^3, seed {}, {} contrast, voxel {:.4} mm: {} aggregates ({} above the {} mm sieve radius), aggregate fraction {:.3}, {} near-touching pairs, {} pores -> {} ({:.1} s)\n",
        t.seed,
        t.contrast,
        t.voxel_size_mm,
        t.aggregates.len(),
        t.aggregates.iter().filter(|a| a.above_sieve).count(),
        t.sieve_radius_mm,
        t.volume_fractions.aggregates,
        t.near_touching_pairs.len(),
        t.pores,
        out.display(),
        seconds
    ));
}

pub fn demo(run: &DemoRun, size: usize) {
    let t = &run.truth;
    print_out(&format!(
        "phantom: {size}^3 voxels of {:.4} mm, {} aggregates ({} above the {} mm sieve radius) in {:.1} s -> {}\n",
        t.voxel_size_mm,
        t.aggregates.len(),
        t.aggregates.iter().filter(|a| a.above_sieve).count(),
        t.sieve_radius_mm,
        run.phantom_seconds,
        run.scan.display()
    ));
    mesh(&run.mesh);
}

pub fn info(i: &ScanInfo) {
    let mut out = String::new();
    let [nz, ny, nx] = i.shape;
    outln!(out, "{}: {}", i.path.display(), i.format);
    outln!(
        out,
        "shape (z, y, x): {nz} x {ny} x {nx} = {} voxels, {}",
        nz * ny * nx,
        i.dtype
    );
    match i.voxel_size {
        Some(v) => outln!(
            out,
            "voxel size (x, y, z): {:.6} x {:.6} x {:.6} mm (from the file)",
            v[0],
            v[1],
            v[2]
        ),
        None => outln!(
            out,
            "voxel size: unknown (not in the file); pass --voxel-size MM to the other commands"
        ),
    }
    outln!(
        out,
        "memory: {:.1} MB as stored, {:.1} MB as f32; read in {:.2} s ({:.0} MB/s)",
        i.bytes_stored as f64 / 1e6,
        (nz * ny * nx * 4) as f64 / 1e6,
        i.read_seconds,
        i.bytes_stored as f64 / 1e6 / i.read_seconds.max(1e-9)
    );
    outln!(out, "min {}, max {}, mean {:.4}", i.min, i.max, i.mean);
    let pct: Vec<String> = i
        .percentiles
        .iter()
        .map(|(p, v)| format!("p{p} {v}"))
        .collect();
    outln!(out, "percentiles: {}", pct.join(", "));
    let h = &i.histogram;
    let max = *h.counts.iter().max().unwrap_or(&1) as f64;
    for (k, &c) in h.counts.iter().enumerate() {
        let lo = h.lo + (h.hi - h.lo) * k as f64 / h.counts.len() as f64;
        let bar = "#".repeat(((c as f64 / max) * 50.0).round() as usize);
        outln!(out, "{lo:>12.3} | {bar} {c}");
    }
    if i.non_finite > 0 {
        outln!(out, "warning: {} voxels are NaN or infinite", i.non_finite);
    }
    print_out(&out);
}

/// A batch's closing lines: its counts and the summary's files.
pub fn batch(run: &tomomesh::pipeline::RunSummary) {
    let failed = run.scans.iter().filter(|s| s.error.is_some()).count();
    let outside = run
        .scans
        .iter()
        .filter(|s| s.error.is_none() && !s.quality_bound_met)
        .count();
    print_out(&format!(
        "batch: {} scans, {} meshed ({outside} outside the quality bound), {failed} failed\nwrote {}\n",
        run.scans.len(),
        run.scans.len() - failed,
        paths(&run.written)
    ));
}
