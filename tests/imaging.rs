//! Imaging on the harder scans the phantom models: low aggregate/mortar contrast
//! with correlated noise and pores, thin container walls of any grey level touching
//! the sample or not, and one specimen seen in neutron and x-ray contrast.

mod common;

use common::label_scan;
use tomomesh::phantom::{generate, Phantom, PhantomOptions};
use tomomesh::pipeline::Labelled;
use tomomesh::report::LabelMatch;

fn phantom(options: PhantomOptions) -> Phantom {
    generate(&options).expect("phantom")
}

fn label(p: &Phantom) -> Labelled {
    label_scan(&common::grey(p), &common::job_for(p)).expect("labelling")
}

fn score(p: &Phantom, l: &Labelled) -> LabelMatch {
    common::score_against_truth(p, &l.labels.data)
}

fn aggregate_fraction(l: &Labelled) -> f64 {
    let d = &l.labels.data;
    let sample = d.iter().filter(|&&v| v != 0).count() as f64;
    d.iter().filter(|&&v| v >= 2).count() as f64 / sample
}

/// Low-contrast x-ray: aggregates 10 % of the mortar-air step brighter than the
/// mortar, noise 2 % of that step.
fn low_contrast(size: usize, seed: u64, xray: bool) -> PhantomOptions {
    PhantomOptions {
        size,
        seed,
        xray,
        aggregate_contrast: Some(0.1),
        noise: Some(0.02),
        ..Default::default()
    }
}

/// The phantom makes what it is asked for: the aggregate/mortar step and the noise
/// as fractions of the mortar-air step, and noise correlated over neighbours.
#[test]
fn the_phantom_models_contrast_and_correlated_noise() {
    for correlation in [0.0, 1.0] {
        let p = phantom(PhantomOptions {
            size: 64,
            seed: 2,
            xray: true,
            aggregate_contrast: Some(0.1),
            noise: Some(0.02),
            noise_correlation_vox: correlation,
            ..Default::default()
        });
        let scan = p.scan.data.mapv(f64::from);
        // The air in the corners of the top slab, away from the sample, is noise.
        let air: Vec<(f64, f64)> = (0..3)
            .flat_map(|z| (0..12).flat_map(move |y| (0..12).map(move |x| (z, y, x))))
            .map(|(z, y, x)| (scan[[z, y, x]], scan[[z, y, x + 1]]))
            .collect();
        let n = air.len() as f64;
        let mean = air.iter().map(|a| a.0).sum::<f64>() / n;
        let sd = (air.iter().map(|a| (a.0 - mean).powi(2)).sum::<f64>() / n).sqrt();
        let neighbours =
            air.iter().map(|a| (a.0 - mean) * (a.1 - mean)).sum::<f64>() / n / (sd * sd);
        // Scan units: 50 000 per unit of grey; x-ray mortar 0.5, air 0.05.
        let step = 0.45 * 50_000.0;
        assert!((sd / step - 0.02).abs() < 0.003, "noise {}", sd / step);
        if correlation == 0.0 {
            assert!(
                neighbours.abs() < 0.1,
                "white noise correlates {neighbours}"
            );
        } else {
            // A Gaussian of 1 voxel colours white noise to exp(-1/4) between neighbours.
            assert!((neighbours - 0.78).abs() < 0.1, "correlation {neighbours}");
        }
        // Deep aggregate and mortar voxels (all six neighbours alike) differ by a
        // tenth of the step, cupping aside.
        let labels = &p.labels.data;
        let (mut agg, mut mortar) = ((0.0, 0.0), (0.0, 0.0));
        for z in 2..62 {
            for y in 2..62 {
                for x in 2..62 {
                    let l = labels[[z, y, x]];
                    let same = [(1, 0, 0), (0, 1, 0), (0, 0, 1)].iter().all(|&(a, b, c)| {
                        labels[[z + a, y + b, x + c]] == l && labels[[z - a, y - b, x - c]] == l
                    });
                    if !same || l == 0 {
                        continue;
                    }
                    let v = scan[[z, y, x]];
                    let acc = if l >= 2 { &mut agg } else { &mut mortar };
                    acc.0 += v;
                    acc.1 += 1.0;
                }
            }
        }
        let contrast = (agg.0 / agg.1 - mortar.0 / mortar.1) / step;
        assert!((contrast - 0.1).abs() < 0.015, "contrast {contrast}");
    }
}

/// At low contrast, in both polarities, the particles are still found one to one,
/// with their shapes and volume fraction, and the noise and contrast-to-noise ratio
/// are reported as measured in the mortar.
#[test]
fn low_contrast_scans_match_the_truth() {
    for xray in [true, false] {
        let p = phantom(low_contrast(128, 1, xray));
        let l = label(&p);
        let m = score(&p, &l);
        let share = |n: usize| n as f64 / m.reference as f64;
        assert!(share(m.matched) >= 0.90, "xray {xray}: {m:?}");
        assert!(m.median_iou >= 0.8, "xray {xray}: {m:?}");
        let truth = p.truth.volume_fractions.aggregates_above_sieve;
        let fraction = aggregate_fraction(&l);
        assert!(
            (fraction - truth).abs() <= 0.015,
            "xray {xray}: fraction {fraction:.4} vs truth {truth:.4}"
        );
        let imaging = &l.report.imaging;
        let classes = imaging.classes.expect("phases fitted");
        assert_eq!(classes.aggregate_brighter(), xray, "{classes:?}");
        let noise = imaging.noise.as_ref().expect("noise measured");
        // The phantom's noise is 2 % of the mortar-air step, 0.02 * step * 50 000 in
        // scan units; the flattening scales it by a few percent.
        let step = if xray { 0.45 } else { 0.70 } * 50_000.0;
        let expected = 0.02 * step;
        assert!(
            (noise.mortar_sigma_raw / expected - 1.0).abs() < 0.15,
            "noise {} vs {expected}",
            noise.mortar_sigma_raw
        );
        // The step is 0.1 of the mortar-air step: a ratio of 5 before denoising.
        assert!((noise.cnr_raw - 5.0).abs() < 1.0, "{noise:?}");
        assert!(noise.cnr_denoised > 2.0 * noise.cnr_raw, "{noise:?}");
        assert!(noise.warning.is_none(), "{noise:?}");
    }
}

/// Contrast too low to trust is reported with the fix, and the run still succeeds.
#[test]
fn too_little_contrast_is_warned_about() {
    let p = phantom(PhantomOptions {
        size: 64,
        seed: 3,
        xray: true,
        aggregate_contrast: Some(0.03),
        noise: Some(0.05),
        noise_correlation_vox: 1.5,
        ..Default::default()
    });
    let l = label(&p);
    let noise = l.report.imaging.noise.as_ref().expect("noise measured");
    let warning = noise.warning.as_deref().expect("a warning");
    assert!(
        warning.contains("contrast-to-noise ratio") && warning.contains("diffusion_sigma_vox"),
        "{warning}"
    );
}

/// Thin container walls brighter or darker than the mortar, two to four voxels
/// thick, touching the sample or beyond a gap, in either contrast: the fitted
/// radius is the concrete's within a voxel, and nothing of the wall is labelled.
#[test]
fn thin_container_walls_of_any_grey_level_are_left_out() {
    let cases = [
        // (x-ray, wall voxels, gap voxels, wall grey / mortar grey)
        (false, 2.0, 0.0, 1.25),
        (true, 2.0, 0.0, 1.25),
        (false, 3.0, 0.0, 0.75),
        (true, 4.0, 0.0, 0.75),
        (true, 4.0, 0.0, 1.25),
        (false, 3.0, 1.0, 1.25),
    ];
    for (xray, wall, gap, grey) in cases {
        let p = phantom(PhantomOptions {
            size: 96,
            seed: 4,
            xray,
            container_wall_vox: wall,
            container_gap_vox: gap,
            container_grey: Some(grey),
            ..Default::default()
        });
        let l = label(&p);
        let case = format!("x-ray {xray}, wall {wall}, gap {gap}, grey {grey}");
        let vs = p.truth.voxel_size_mm;
        let c = l.report.imaging.sample.as_cylinder().expect("a cylinder");
        let t = &p.truth.cylinder;
        assert!(
            (c.radius - t.radius).abs() < vs,
            "{case}: radius {} vs {}",
            c.radius,
            t.radius
        );
        // No sample voxel beyond the concrete's radius plus a voxel.
        let grid = l.labels.grid;
        for ((z, y, x), &v) in l.labels.data.indexed_iter() {
            let w = grid.world([z, y, x]);
            let r = ((w[0] - t.centre[0]).powi(2) + (w[1] - t.centre[1]).powi(2)).sqrt();
            assert!(
                v == 0 || r <= t.radius + vs,
                "{case}: label {v} at {r:.3} mm"
            );
        }
        let m = score(&p, &l);
        assert!(
            m.matched as f64 >= 0.9 * m.reference as f64,
            "{case}: {m:?}"
        );
    }
}

/// Where there is no container, none is found (the concrete's own skin is not one).
#[test]
fn no_wall_is_found_on_bare_samples() {
    for (seed, xray) in [(2, false), (4, false), (1, true), (5, true)] {
        let p = phantom(PhantomOptions {
            size: 96,
            seed,
            xray,
            ..Default::default()
        });
        let job = tomomesh::pipeline::Job::new(common::job_for(&p)).unwrap();
        let s = job.segment(&common::grey(&p)).unwrap();
        let fit = s.report.sample_fit.as_ref().expect("fitted");
        assert_eq!(
            fit.lateral_wall_mm, 0.0,
            "seed {seed} x-ray {xray}: {fit:?}"
        );
    }
}

/// One specimen scanned in neutron and in x-ray contrast, at the usual contrasts
/// and with the x-ray one at low contrast, gives the same particles: counts within
/// 5 %, aggregate fractions within a point, and size curves that overlap (the
/// volume-weighted passing fractions differ by at most 0.075 at any size; one large
/// particle is a step of about 0.02, and the few largest that the sample's surface
/// cuts come out a few percent smaller in neutron contrast).
#[test]
fn neutron_and_xray_scans_of_one_specimen_agree() {
    let neutron = label(&phantom(PhantomOptions {
        size: 128,
        seed: 5,
        ..Default::default()
    }));
    for xray in [
        PhantomOptions {
            size: 128,
            seed: 5,
            xray: true,
            ..Default::default()
        },
        low_contrast(128, 5, true),
    ] {
        let low = xray.aggregate_contrast.is_some();
        let x = label(&phantom(xray));
        let (a, b) = (
            neutron.measures.particles.len() as f64,
            x.measures.particles.len() as f64,
        );
        assert!((a - b).abs() <= 0.05 * a, "low {low}: {a} vs {b} particles");
        let (fa, fb) = (aggregate_fraction(&neutron), aggregate_fraction(&x));
        assert!(
            (fa - fb).abs() <= 0.01,
            "low {low}: fractions {fa:.4} vs {fb:.4}"
        );
        let passing = |l: &Labelled, r: f64| {
            let total: f64 = l.measures.particles.iter().map(|m| m.volume_mm3).sum();
            l.measures
                .particles
                .iter()
                .filter(|m| m.equivalent_radius_mm <= r)
                .map(|m| m.volume_mm3)
                .sum::<f64>()
                / total
        };
        let worst = neutron
            .measures
            .particles
            .iter()
            .chain(&x.measures.particles)
            .map(|m| {
                let r = m.equivalent_radius_mm;
                (passing(&neutron, r) - passing(&x, r)).abs()
            })
            .fold(0.0, f64::max);
        println!(
            "low {low}: {a} vs {b} particles, fractions {fa:.4} vs {fb:.4}, curves {worst:.3}"
        );
        assert!(
            worst <= 0.075,
            "low {low}: size curves differ by {worst:.3}"
        );
    }
}

/// The low-contrast path (diffusion, mixture, hysteresis, boundaries on the
/// denoised image) gives the same labels for one and two threads.
#[test]
fn low_contrast_labels_do_not_depend_on_the_thread_count() {
    let p = phantom(PhantomOptions {
        noise_correlation_vox: 1.0,
        pore_count: 60,
        ..low_contrast(64, 8, true)
    });
    let grey = common::grey(&p);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| label_scan(&grey, &common::job_for(&p)).unwrap())
    };
    let (one, two) = (run(1), run(2));
    assert!(one.report.imaging.noise.as_ref().unwrap().cnr_raw < 6.0);
    assert_eq!(one.labels.data, two.labels.data);
    assert_eq!(
        format!("{:?}", one.report.imaging.classes),
        format!("{:?}", two.report.imaging.classes)
    );
}
