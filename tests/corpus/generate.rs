//! Writes the bad-input corpus: damaged files, degenerate scans and job files, each
//! small and made from scratch (no fixture), so that the corpus is the same on every
//! machine. `TOMOMESH_CORPUS_DIR=DIR cargo test --test corpus write_the_corpus --
//! --ignored` leaves a copy in DIR to try by hand.

use std::path::{Path, PathBuf};

use ndarray::Array3;
use ndarray_npy::WriteNpyExt;
use tomomesh::phantom::{generate, PhantomOptions};

/// Grey levels of the synthetic scans, neutron-like: aggregates darker than mortar,
/// a third of the way to the air as in the seed's real neutron scan.
const AIR: f32 = 4_000.0;
const MORTAR: f32 = 30_000.0;
const AGGREGATE: f32 = 22_000.0;

/// A small deterministic generator for the noise (xorshift).
struct Noise(u64);

impl Noise {
    fn gaussian(&mut self) -> f32 {
        // Sum of four uniforms: close enough to Gaussian for a scan's noise.
        (0..4).map(|_| self.uniform()).sum::<f32>() - 2.0
    }

    fn uniform(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A scan of `n^3` voxels: `grey(z, y, x)` plus noise of 3 % of the mortar-air step.
fn scan(n: usize, grey: impl Fn(f64, f64, f64) -> f32) -> Array3<u16> {
    let mut noise = Noise(0x9e37_79b9_7f4a_7c15);
    let sigma = 0.03 * (MORTAR - AIR);
    Array3::from_shape_fn((n, n, n), |(z, y, x)| {
        let g = grey(z as f64, y as f64, x as f64) + sigma * noise.gaussian();
        g.clamp(0.0, 65_535.0) as u16
    })
}

/// Inside the cylinder of axis z through the centre of an `n^3` volume, with air
/// caps of `cap` voxels.
fn in_cylinder(n: usize, radius: f64, cap: usize, z: f64, y: f64, x: f64) -> bool {
    let c = (n as f64 - 1.0) / 2.0;
    (y - c).powi(2) + (x - c).powi(2) <= radius * radius && z >= cap as f64 && z < (n - cap) as f64
}

/// A mortar cylinder with the given aggregates, `(centre, radius)` in voxels.
fn concrete(n: usize, radius: f64, cap: usize, spheres: &[([f64; 3], f64)]) -> Array3<u16> {
    scan(n, |z, y, x| {
        if !in_cylinder(n, radius, cap, z, y, x) {
            AIR
        } else if spheres
            .iter()
            .any(|(c, r)| (z - c[0]).powi(2) + (y - c[1]).powi(2) + (x - c[2]).powi(2) <= r * r)
        {
            AGGREGATE
        } else {
            MORTAR
        }
    })
}

fn write_tiff(path: &Path, data: &Array3<u16>) {
    tomomesh::io::write_tiff_stack(path, data, [1.0; 3]).unwrap();
}

fn write_npy_f32(path: &Path, data: &Array3<f32>) {
    data.write_npy(std::fs::File::create(path).unwrap())
        .unwrap();
}

/// Writes every corpus file into `dir` and returns `dir`.
pub fn write_corpus(dir: &Path) -> PathBuf {
    let n = 40;
    let good = generate(&PhantomOptions {
        size: n,
        seed: 2,
        voxel_size: Some(1.0),
        ..PhantomOptions::default()
    })
    .unwrap()
    .scan
    .data;
    let good_path = dir.join("scan.tif");
    write_tiff(&good_path, &good);
    let bytes = std::fs::read(&good_path).unwrap();

    // Damaged files.
    std::fs::write(dir.join("truncated.tif"), &bytes[..bytes.len() * 3 / 5]).unwrap();
    let mut corrupt = bytes.clone();
    corrupt[8..16].fill(0xff);
    std::fs::write(dir.join("corrupt_header.tif"), corrupt).unwrap();
    std::fs::write(
        dir.join("not_a_tiff.tif"),
        b"this is a text file, not a scan\n",
    )
    .unwrap();
    std::fs::write(dir.join("empty.tif"), b"").unwrap();
    std::fs::write(dir.join("scan.raw"), vec![100u8; 1000]).unwrap();
    let mut npy_header_only = Vec::new();
    Array3::<u16>::zeros((40, 40, 40))
        .write_npy(&mut npy_header_only)
        .unwrap();
    npy_header_only.truncate(200);
    std::fs::write(dir.join("truncated.npy"), npy_header_only).unwrap();

    // Grey values that are not numbers.
    let mut with_nan = good.mapv(f32::from);
    with_nan[[20, 20, 20]] = f32::NAN;
    write_npy_f32(&dir.join("nan.npy"), &with_nan);
    let mut with_inf = good.mapv(f32::from);
    with_inf[[3, 5, 7]] = f32::INFINITY;
    write_npy_f32(&dir.join("inf.npy"), &with_inf);

    // Degenerate scans.
    write_tiff(
        &dir.join("constant.tif"),
        &Array3::from_elem((n, n, n), 1000),
    );
    write_tiff(&dir.join("empty_sample.tif"), &scan(n, |_, _, _| AIR));
    write_tiff(&dir.join("no_aggregates.tif"), &concrete(n, 16.0, 3, &[]));
    let dense: Vec<([f64; 3], f64)> = (0..5)
        .flat_map(|k| (0..5).flat_map(move |j| (0..5).map(move |i| (k, j, i))))
        .map(|(k, j, i)| {
            (
                [
                    4.0 + 8.0 * k as f64,
                    4.0 + 8.0 * j as f64,
                    4.0 + 8.0 * i as f64,
                ],
                4.6,
            )
        })
        .collect();
    write_tiff(
        &dir.join("all_aggregate.tif"),
        &concrete(n, 20.0, 0, &dense),
    );
    let c = (n as f64 - 1.0) / 2.0;
    write_tiff(
        &dir.join("one_giant_particle.tif"),
        &concrete(n, 16.0, 3, &[([c, c, c], 11.0)]),
    );
    let spheres = [([12.0, 14.0, 14.0], 4.0), ([26.0, 24.0, 22.0], 5.0)];
    write_tiff(
        &dir.join("touching_the_border.tif"),
        &concrete(n, 20.5, 0, &spheres),
    );
    tomomesh::io::write_tiff_stack(
        &dir.join("anisotropic.tif"),
        &concrete(n, 16.0, 3, &spheres),
        [0.5, 0.5, 1.0],
    )
    .unwrap();
    write_tiff(&dir.join("many_particles.tif"), &many_particles());

    // Job files.
    std::fs::write(dir.join("bad_syntax.toml"), "[surface\nsmoothing = \n").unwrap();
    std::fs::write(
        dir.join("unknown_key.toml"),
        "[mesh]\nmax_tet_volum = 3.0\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("wrong_type.toml"),
        "[mesh]\nmax_tet_volume = \"big\"\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("absurd_value.toml"),
        "[labelling]\nsieve_radius_mm = -4.0\n",
    )
    .unwrap();
    dir.to_path_buf()
}

/// Over 70 000 particles (more than u16 labels hold): 4x4x4-voxel aggregates every
/// 6 voxels filling a mortar cylinder 278 voxels across, in air.
fn many_particles() -> Array3<u16> {
    let n = 280;
    scan(n, |z, y, x| {
        let inside = |v: f64| (v as usize) % 6 >= 1 && (v as usize) % 6 <= 4;
        if !in_cylinder(n, 139.0, 0, z, y, x) {
            AIR
        } else if inside(z) && inside(y) && inside(x) {
            AGGREGATE
        } else {
            MORTAR
        }
    })
}
