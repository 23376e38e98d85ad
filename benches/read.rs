//! Reading 16-bit scans: a multi-page TIFF, `.npy` and raw of N^3 voxels, each read
//! by tomomesh (to its sample type, then to f32 as the pipeline does) and as plain
//! bytes (the disk's or the page cache's rate), cold where the page cache can be
//! dropped (root), else warm. Prints a table; no timing assertions.
//!
//! `cargo bench --bench read -- [N ...]` (default 512; 1024 writes 2 GB per format)

use std::path::Path;
use std::time::Instant;

use ndarray::Array3;
use tomomesh::io::{read_volume, Endian, RawSpec, ReadOptions};

/// Drops the page cache (needs root): the next read comes from the disk.
fn drop_cache() -> bool {
    let _ = std::process::Command::new("sync").status();
    std::fs::write("/proc/sys/vm/drop_caches", "3").is_ok()
}

fn seconds(f: impl FnOnce()) -> f64 {
    let start = Instant::now();
    f();
    start.elapsed().as_secs_f64()
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() { vec![512] } else { sizes };
    let dir = tempfile::tempdir().expect("a temporary folder");
    println!(
        "| N^3 | format | MB | cache | plain bytes MB/s | tomomesh read s | MB/s | to f32 s |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for n in sizes {
        // A texture that no codec would shorten (the files are uncompressed anyway).
        let data = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            ((x * 7919 + y * 104_729 + z * 1_299_709) % 65_521) as u16
        });
        let tif = dir.path().join("scan.tif");
        tomomesh::io::write_tiff_stack(&tif, &data, [0.1; 3]).expect("TIFF written");
        let npy = dir.path().join("scan.npy");
        ndarray_npy::write_npy(&npy, &data).expect("npy written");
        let raw = dir.path().join("scan.raw");
        std::fs::write(
            &raw,
            data.iter()
                .flat_map(|v| v.to_le_bytes())
                .collect::<Vec<u8>>(),
        )
        .expect("raw written");
        drop(data);
        let raw_options = ReadOptions {
            raw: Some(RawSpec {
                dims: [n, n, n],
                dtype: "u16".into(),
                endian: Endian::Little,
                header_bytes: 0,
            }),
        };
        for (name, path, options) in [
            ("multi-page TIFF", &tif, ReadOptions::default()),
            ("npy", &npy, ReadOptions::default()),
            ("raw", &raw, raw_options),
        ] {
            row(n, name, path, &options);
        }
    }
}

fn row(n: usize, name: &str, path: &Path, options: &ReadOptions) {
    let megabytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
    let cold = drop_cache();
    let plain = seconds(|| {
        std::hint::black_box(std::fs::read(path).expect("readable"));
    });
    drop_cache();
    let mut scan = None;
    let read = seconds(|| scan = Some(read_volume(path, options).expect("read")));
    let scan = scan.expect("read");
    let to_f32 = seconds(|| {
        std::hint::black_box(scan.data.into_f32());
    });
    println!(
        "| {n}^3 | {name} | {megabytes:.0} | {} | {:.0} | {read:.2} | {:.0} | {to_f32:.2} |",
        if cold { "cold" } else { "warm" },
        megabytes / plain,
        megabytes / read
    );
}
