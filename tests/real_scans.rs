//! The seed's real concrete pair: one cylinder scanned by neutrons and x-rays at
//! once (100^3 u16, 1 mm voxels after 16x binning), from the `spam` 0.9.1 wheel.
//! `.ci/fetch-fixtures` puts them in TOMOMESH_FIXTURES (default
//! ~/.cache/tomomesh/fixtures); in CI a missing fixture fails the test.

mod common;

use std::path::PathBuf;

use ndarray::Axis;
use tomomesh::imageops::{Modality, Polarity};
use tomomesh::io::{read_volume, ReadOptions};
use tomomesh::model::Volume;
use tomomesh::pipeline::{Job, JobConfig, Labelled};

const NEUTRON: &str = "concrete_neutron-bin16.tif";
const XRAY: &str = "concrete_x-ray-bin16.tif";

/// The fixture's path; None (the test then passes as skipped, saying so) only
/// outside CI.
fn fixture(name: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("TOMOMESH_FIXTURES")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/tomomesh/fixtures"))
        })
        .expect("TOMOMESH_FIXTURES or HOME is set");
    let path = dir.join(name);
    if path.is_file() {
        return Some(path);
    }
    let message = format!(
        "real-scan fixture {} is missing: run `bash .ci/fetch-fixtures`",
        path.display()
    );
    if std::env::var_os("CI").is_some() {
        panic!("{message}");
    }
    eprintln!("skipped: {message}");
    None
}

fn scan(name: &str) -> Option<Volume<f32>> {
    let path = fixture(name)?;
    let scan = read_volume(&path, &ReadOptions::default()).expect("fixture reads");
    let grid = scan.grid(Some(1.0)).expect("grid");
    Some(Volume::new(grid, scan.data.into_f32()))
}

/// The acceptance's job: defaults, 1 mm voxels, sieve radius 2.5 mm.
fn config(modality: Option<Modality>) -> JobConfig {
    let mut config = JobConfig::default();
    config.labelling.sieve_radius_mm = Some(2.5);
    config.imaging.modality = modality;
    config
}

fn label(scan: &Volume<f32>, modality: Option<Modality>) -> Labelled {
    common::label_scan(scan, &config(modality)).expect("labelling")
}

/// Particle voxels over sample voxels, after sieving.
fn aggregate_fraction(l: &Labelled) -> f64 {
    let d = &l.labels.data;
    let sample = d.iter().filter(|&&v| v != 0).count() as f64;
    d.iter().filter(|&&v| v >= 2).count() as f64 / sample
}

fn summary(l: &Labelled) -> String {
    let i = &l.report.imaging;
    format!(
        "{:?} (inferred {}), {}, {} particles, fraction {:.3}, classes {:?}, noise {:?}, evidence {:?}",
        i.polarity,
        i.polarity_inferred,
        i.sample.describe(),
        l.measures.particles.len(),
        aggregate_fraction(l),
        i.classes,
        i.noise,
        i.polarity_evidence
    )
}

/// Denoising never raises the noise it measures in the mortar.
fn assert_denoising_lowers_noise(l: &Labelled) {
    let noise = l.report.imaging.noise.as_ref().expect("noise measured");
    assert!(
        noise.mortar_sigma_denoised <= noise.mortar_sigma_raw,
        "{}",
        summary(l)
    );
}

/// The neutron scan with defaults: aggregates inferred darker, the bright plastic
/// mould found and left out (the concrete's radius is 44-46 mm), the two peaks
/// found as mortar and aggregates, and a plausible aggregate content.
#[test]
fn the_real_neutron_scan_is_read_right() {
    let Some(neutron) = scan(NEUTRON) else { return };
    let l = label(&neutron, None);
    let s = summary(&l);
    println!("neutron: {s}");
    let i = &l.report.imaging;
    assert_eq!(i.polarity, Polarity::Dark, "{s}");
    assert!(i.polarity_inferred, "{s}");
    let evidence = i.polarity_evidence.as_ref().expect("evidence");
    assert!(evidence.warning.is_none(), "{s}");
    let c = i.sample.as_cylinder().expect("a cylinder");
    assert!((44.0..=46.0).contains(&c.radius), "{s}");
    let fit = i.sample_fit.as_ref().expect("fitted");
    assert!((3.5..=6.0).contains(&fit.lateral_wall_mm), "{s}");
    // The two raw peaks: aggregates about 37 800, mortar about 45 700.
    let classes = i.classes.expect("phases fitted");
    assert!(
        (35_000.0..40_000.0).contains(&classes.aggregate.mean),
        "{s}"
    );
    assert!((43_500.0..47_500.0).contains(&classes.mortar.mean), "{s}");
    // 0.331 over the whole sample (more inside r < 43 mm: aggregates thin out at
    // the mould, and paste-rich layers lie at the top and bottom).
    let fraction = aggregate_fraction(&l);
    assert!((0.33..=0.42).contains(&fraction), "{s}");
    assert!(l.measures.particles.len() >= 600, "{s}");
    assert_denoising_lowers_noise(&l);
    // The modality gives the same labels as the inference.
    let given = label(&neutron, Some(Modality::Neutron));
    assert!(!given.report.imaging.polarity_inferred);
    assert_eq!(given.labels.data, l.labels.data);
}

/// Volume-weighted median of the particles' equivalent diameters (mm): d50 of the
/// sieve curve.
fn d50(l: &Labelled) -> f64 {
    let mut sizes: Vec<(f64, f64)> = l
        .measures
        .particles
        .iter()
        .map(|m| (2.0 * m.equivalent_radius_mm, m.volume_mm3))
        .collect();
    sizes.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = sizes.iter().map(|s| s.1).sum();
    let mut passing = 0.0;
    for (d, v) in sizes {
        passing += v;
        if passing >= 0.5 * total {
            return d;
        }
    }
    f64::NAN
}

/// The x-ray scan: aggregates inferred brighter (the rim the reconstruction darkens
/// and the mortar's darker part make fewer bodies), the same with `--modality
/// xray`, denoising that lowers the noise, and the neutron scan's specimen: counts
/// within 25 %, sieve-curve d50 within 15 %, aggregate fractions within 2 points
/// (the boundary half level measured at the gradient's ridges in both).
#[test]
fn the_real_xray_scan_agrees_with_the_neutron_scan() {
    let (Some(xray), Some(neutron)) = (scan(XRAY), scan(NEUTRON)) else {
        return;
    };
    let inferred = label(&xray, None);
    let s = summary(&inferred);
    println!("x-ray inferred: {s}, d50 {:.2} mm", d50(&inferred));
    let i = &inferred.report.imaging;
    assert_eq!(i.polarity, Polarity::Bright, "{s}");
    let evidence = i.polarity_evidence.as_ref().expect("evidence");
    assert!(evidence.warning.is_none(), "{s}");
    assert_denoising_lowers_noise(&inferred);
    // No container around the x-ray's concrete: the plastic mould barely attenuates.
    let fit = i.sample_fit.as_ref().expect("fitted");
    assert_eq!(fit.lateral_wall_mm, 0.0, "{s}");
    let given = label(&xray, Some(Modality::Xray));
    assert_eq!(given.report.imaging.polarity, Polarity::Bright);
    assert_eq!(given.labels.data, inferred.labels.data);
    let n = label(&neutron, Some(Modality::Neutron));
    println!("neutron: {}, d50 {:.2} mm", summary(&n), d50(&n));
    let (cn, cx) = (
        n.measures.particles.len() as f64,
        inferred.measures.particles.len() as f64,
    );
    assert!(
        (cx - cn).abs() <= 0.25 * cn,
        "{cx} x-ray particles vs {cn} neutron"
    );
    let (fnt, fx) = (aggregate_fraction(&n), aggregate_fraction(&inferred));
    assert!(
        (fx - fnt).abs() <= 0.02,
        "fractions x-ray {fx:.3} vs neutron {fnt:.3}"
    );
    let (dn, dx) = (d50(&n), d50(&inferred));
    assert!(
        (dx - dn).abs() <= 0.15 * dn,
        "d50 x-ray {dx:.2} vs neutron {dn:.2} mm"
    );
}

/// The labels of the neutron scan do not depend on its grey scale's offset and
/// gain, on 8-bit quantisation, or on a mirrored orientation.
#[test]
fn real_scan_labels_do_not_depend_on_grey_scale_or_orientation() {
    let Some(neutron) = scan(NEUTRON) else { return };
    let reference = label(&neutron, None);
    let (count, fraction) = (
        reference.measures.particles.len() as f64,
        aggregate_fraction(&reference),
    );
    let (lo, hi) = neutron
        .data
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let variants: [(&str, Volume<f32>); 3] = [
        (
            "offset and gain",
            Volume::new(neutron.grid, neutron.data.mapv(|v| 0.37 * v - 2500.0)),
        ),
        (
            "8-bit",
            Volume::new(
                neutron.grid,
                neutron
                    .data
                    .mapv(|v| ((v - lo) / (hi - lo) * 255.0).round()),
            ),
        ),
        ("mirrored in x and y", {
            let mut d = neutron.data.clone();
            d.invert_axis(Axis(1));
            d.invert_axis(Axis(2));
            Volume::new(neutron.grid, d)
        }),
    ];
    for (name, variant) in variants {
        let l = label(&variant, None);
        let s = summary(&l);
        println!("{name}: {s}");
        assert_eq!(l.report.imaging.polarity, Polarity::Dark, "{name}: {s}");
        let n = l.measures.particles.len() as f64;
        assert!(
            (n - count).abs() <= 0.03 * count,
            "{name}: {n} vs {count} particles"
        );
        let f = aggregate_fraction(&l);
        assert!(
            (f - fraction).abs() <= 0.01,
            "{name}: fraction {f:.4} vs {fraction:.4}"
        );
    }
}

/// `tomomesh mesh` on each real scan with the acceptance's settings: every
/// particle meshed, the quality bound met, the mesh's volume that of the fitted
/// sample and each particle's that of its voxels.
#[test]
fn both_real_scans_mesh_within_the_quality_bound() {
    for name in [NEUTRON, XRAY] {
        let Some(grey) = scan(name) else { return };
        let out = Job::new(config(None))
            .expect("job")
            .run_owned(grey)
            .expect("meshing");
        let s = &out.summary;
        let q = &s.quality;
        println!(
            "{name}: {} particles meshed of {}, {} tets, dihedral {:.2}..{:.2}, {:.2} % >= 20, worst particle volume error {:.3} %",
            s.particles_meshed,
            s.particles_in,
            s.tets,
            q.min_dihedral_deg,
            q.max_dihedral_deg,
            100.0 * q.share_min_dihedral_at_least_20,
            100.0 * s.particle_volume_errors.worst
        );
        assert_eq!(s.particles_meshed, s.particles_in, "{name}");
        assert!(q.bound_met, "{name}: {:?}", q.bound_failures);
        let volume_error = (s.mesh_volume_mm3 - s.sample_volume_mm3) / s.sample_volume_mm3;
        assert!(volume_error.abs() < 0.005, "{name}: {volume_error}");
        assert!(s.particle_volume_errors.p90 < 0.01, "{name}");
    }
}

/// A region of interest cropped inside the sample (50 x 50 x 80 mm about the axis)
/// shows no air: the sample is then the whole view, no class is taken for air, the
/// polarity is still inferred right, and the particle voxels are those of the whole
/// scan's labelling there (cut particles at the crop's faces aside).
#[test]
fn a_crop_inside_the_sample_is_read_as_the_whole_scan_reads_it() {
    for (name, polarity, least_agreement) in [
        (NEUTRON, Polarity::Dark, 0.93),
        (XRAY, Polarity::Bright, 0.90),
    ] {
        let Some(whole) = scan(name) else { return };
        let whole_labels = label(&whole, None).labels.data;
        let region = ndarray::s![10..90, 25..75, 25..75];
        let crop_grid = tomomesh::model::Grid::new([80, 50, 50], [1.0; 3]);
        let crop = Volume::new(crop_grid, whole.data.slice(region).to_owned());
        let l = label(&crop, None);
        let s = summary(&l);
        println!("{name}: {s}");
        let i = &l.report.imaging;
        assert_eq!(i.air_threshold, None, "{name}: no air in view: {s}");
        assert_eq!(i.polarity, polarity, "{name}: {s}");
        let full = whole_labels.slice(region);
        let agree = full
            .iter()
            .zip(&l.labels.data)
            .filter(|(&a, &b)| (a >= 2) == (b >= 2))
            .count() as f64
            / full.len() as f64;
        assert!(
            agree >= least_agreement,
            "{name}: {agree:.3} of the crop's voxels agree with the whole scan's: {s}"
        );
    }
}

/// A TetGen that runs out of the memory it was given (capped here by
/// `TOMOMESH_BACKEND_MEMORY_MB`: the real neutron scan's 206 000 surface triangles
/// take TetGen a few hundred MB) is reported as that, with the memory and the fix,
/// exit code 4 as for a job refused before it: not rerun to find fault with the
/// input, nothing written. CGAL's processes, not capped, work as before.
#[test]
fn a_tetgen_out_of_memory_is_reported_as_that() {
    let Some(scan) = fixture(NEUTRON) else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .arg("mesh")
        .arg(&scan)
        .args(["--voxel-size", "1", "--sieve-radius", "2.5", "-q", "-o"])
        .arg(out.path().join("m.msh"))
        .env("TOMOMESH_BACKEND_MEMORY_MB", "TetGen=40")
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "{e}");
    assert!(
        e.contains("tetrahedralization (TetGen): TetGen ran out of memory")
            && e.contains("41.9 MB beyond")
            && e.contains("TOMOMESH_BACKEND_MEMORY_MB")
            && e.contains("fix: coarsen the surfaces"),
        "{e}"
    );
    assert!(
        !e.contains("TetGen -d") && !e.contains("detection (-d)"),
        "TetGen is not rerun to blame the input: {e}"
    );
    assert_eq!(
        std::fs::read_dir(out.path()).unwrap().count(),
        0,
        "nothing written"
    );
}
