//! Labelling accuracy against a phantom's ground truth, for plain components and a
//! range of watershed h, with the default imaging parameters otherwise.
//!
//! `cargo run --release --example accuracy -- [SIZE] [SEED] [--xray] [--list-missed]
//! [--neck-ratio R] [--default-only] [--contrast C] [--noise N] [--noise-correlation V]
//! [--pores N] [--container-wall V] [--container-gap V] [--container-grey G]
//! [--gaussian] [--otsu] [--refine-denoised] [--seed-confidence P] [--diffusion S]
//! [--pore-diameter MIN MAX] [--pores-apart] [--blur VOX] [--supersample K]
//! [--texture T] [--cupping C] [--rings R]`
//!
//! The phantom options model harder scans (see `PhantomOptions`): e.g. low-contrast
//! x-ray is `--xray --contrast 0.1 --noise 0.02`, a bright touching mould
//! `--container-wall 3 --container-grey 1.25`.
//!
//! Scores the truth aggregates above the sieve size: matched 1:1 (IoU >= 0.6),
//! merged, split, missed (see `tomomesh::report::match_labels`), the median IoU and
//! the aggregate volume fraction of the labels. `--pores-apart` labels pores as a
//! phase of their own (`labelling.pores = "region"`), which keeps pore rims out of
//! the particles.

use std::collections::{HashMap, HashSet};

use tomomesh::labelling::Separation;
use tomomesh::model::Volume;
use tomomesh::phantom::{generate, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig};
use tomomesh::report::match_labels;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let size = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(128);
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let xray = args.iter().any(|a| a == "--xray");
    let list_missed = args.iter().any(|a| a == "--list-missed");
    let value = |name: &str| -> Option<f64> {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
    };
    let neck_ratio = value("--neck-ratio").unwrap_or(0.0);
    let default_only = args.iter().any(|a| a == "--default-only");
    let defaults = PhantomOptions::default();
    let p = generate(&PhantomOptions {
        size,
        seed,
        xray,
        aggregate_contrast: value("--contrast"),
        noise: value("--noise"),
        noise_correlation_vox: value("--noise-correlation").unwrap_or(0.0),
        pore_count: value("--pores").map_or(defaults.pore_count, |v| v as usize),
        pore_diameter_vox: value("--pore-diameter").map(|lo| {
            let i = args.iter().position(|a| a == "--pore-diameter").unwrap();
            [
                lo,
                args.get(i + 2).and_then(|v| v.parse().ok()).unwrap_or(lo),
            ]
        }),
        container_wall_vox: value("--container-wall").unwrap_or(0.0),
        container_gap_vox: value("--container-gap").unwrap_or(0.0),
        container_grey: value("--container-grey"),
        formation: tomomesh::phantom::ImageFormation {
            blur_vox: value("--blur").unwrap_or(defaults.formation.blur_vox),
            supersample: value("--supersample")
                .map_or(defaults.formation.supersample, |k| k as usize),
            texture: value("--texture").unwrap_or(defaults.formation.texture),
            cupping: value("--cupping").unwrap_or(defaults.formation.cupping),
            rings: value("--rings").unwrap_or(defaults.formation.rings),
        },
        ..defaults
    })
    .expect("phantom");
    let grey = Volume::new(p.scan.grid, p.scan.data.mapv(f32::from));
    let above: HashSet<u32> = p
        .truth
        .aggregates
        .iter()
        .filter(|a| a.above_sieve)
        .map(|a| a.label)
        .collect();
    let vs = p.truth.voxel_size_mm;
    println!(
        "phantom {size}^3 seed {seed} {}: {} aggregates above the sieve, fraction {:.4}",
        p.truth.contrast,
        above.len(),
        p.truth.volume_fractions.aggregates_above_sieve
    );
    println!(
        "{:>8} {:>7} {:>8} {:>7} {:>6} {:>7} {:>7} {:>8} {:>8}",
        "h_vox", "labels", "matched", "merged", "split", "missed", "medIoU", "fraction", "seconds"
    );
    let default_h = match JobConfig::default().labelling.separation {
        Separation::Watershed { h_mm, .. } => Some(h_mm.map_or(0.5, |h| h / vs)),
        Separation::Components => None,
    };
    let hs = if default_only {
        vec![default_h]
    } else {
        vec![None, Some(0.5), Some(1.0), Some(1.5), Some(2.0), Some(3.0)]
    };
    for h in hs {
        let separation = match h {
            Some(h) => Separation::Watershed {
                h_mm: Some(h * vs),
                neck_ratio,
            },
            None => Separation::Components,
        };
        let mut config = JobConfig::default();
        config.labelling.sieve_radius_mm = Some(p.truth.sieve_radius_mm);
        if args.iter().any(|a| a == "--pores-apart") {
            config.labelling.pores = tomomesh::labelling::PoreMode::Region;
        }
        if !default_only {
            config.labelling.separation = separation;
        }
        if args.iter().any(|a| a == "--gaussian") {
            config.imaging.denoise = tomomesh::imageops::Denoise::Gaussian;
        }
        if args.iter().any(|a| a == "--otsu") {
            config.imaging.phases = tomomesh::imageops::PhaseModel::Otsu;
        }
        if args.iter().any(|a| a == "--refine-denoised") {
            config.imaging.refine_sigma_vox = None;
        }
        if let Some(s) = value("--diffusion") {
            config.imaging.diffusion_sigma_vox = s;
        }
        if let Some(p) = value("--seed-confidence") {
            config.imaging.seed_confidence = p;
        }
        let start = std::time::Instant::now();
        let l = Job::new(config)
            .and_then(|job| job.label(&grey))
            .expect("labelling");
        let seconds = start.elapsed().as_secs_f64();
        let m = match_labels(&p.labels.data, &l.labels.data, |r| above.contains(&r));
        let sample = l.labels.data.iter().filter(|&&v| v != 0).count() as f64;
        let fraction = l.labels.data.iter().filter(|&&v| v >= 2).count() as f64 / sample;
        let pct = |n: usize| 100.0 * n as f64 / m.reference as f64;
        println!(
            "{:>8} {:>7} {:>7.1}% {:>6.1}% {:>5.1}% {:>6.1}% {:>7.3} {:>8.4} {:>8.2}",
            h.map_or("cc".to_string(), |h| h.to_string()),
            l.report.labels.sieve.particles_kept,
            pct(m.matched),
            pct(m.merged),
            pct(m.split),
            pct(m.missed),
            m.median_iou,
            fraction,
            seconds
        );
        // Volume of each truth particle's dominant label over its own: the bias of
        // the boundaries, apart from the particles lost or merged.
        let mut overlap: HashMap<(u32, u32), u64> = HashMap::new();
        let mut predicted_size: HashMap<u32, u64> = HashMap::new();
        for (&t, &q) in p.labels.data.iter().zip(l.labels.data.iter()) {
            if q >= 2 {
                *predicted_size.entry(q).or_insert(0) += 1;
                if above.contains(&t) {
                    *overlap.entry((t, q)).or_insert(0) += 1;
                }
            }
        }
        let mut best: HashMap<u32, (u64, u32)> = HashMap::new();
        for (&(t, q), &o) in &overlap {
            let e = best.entry(t).or_insert((0, 0));
            if o > e.0 || (o == e.0 && q < e.1) {
                *e = (o, q);
            }
        }
        let mut ratios: Vec<f64> = p
            .truth
            .aggregates
            .iter()
            .filter_map(|a| {
                let (_, q) = best.get(&a.label)?;
                Some(predicted_size[q] as f64 / a.volume_voxels as f64)
            })
            .collect();
        ratios.sort_by(f64::total_cmp);
        let median_ratio = |cut: bool| {
            let mut r: Vec<f64> = p
                .truth
                .aggregates
                .iter()
                .filter(|a| (a.cut_lateral || a.cut_top || a.cut_bottom) == cut)
                .filter_map(|a| {
                    let (_, q) = best.get(&a.label)?;
                    Some(predicted_size[q] as f64 / a.volume_voxels as f64)
                })
                .collect();
            r.sort_by(f64::total_cmp);
            (r.get(r.len() / 2).copied().unwrap_or(f64::NAN), r.len())
        };
        println!(
            "         dominant label / truth, median: inside {:?}, cut by the sample surface {:?}",
            median_ratio(false),
            median_ratio(true)
        );
        println!(
            "         matched particles' volume error: median {:+.2} %, median absolute {:.2} %; boundary level {:?}, blur {:?} vox",
            100.0 * m.median_volume_error,
            100.0 * m.median_abs_volume_error,
            l.report.imaging.boundary_level,
            l.report.imaging.boundary_blur_vox
        );
        if !ratios.is_empty() {
            println!(
                "         volume of the dominant label / truth: median {:.3}, quartiles {:.3} {:.3}",
                ratios[ratios.len() / 2],
                ratios[ratios.len() / 4],
                ratios[3 * ratios.len() / 4]
            );
        }
        let label_of = |t: u32| tomomesh::report::dominant_label(&p.labels.data, &l.labels.data, t);
        let separated = p
            .truth
            .near_touching_pairs
            .iter()
            .filter(|t| label_of(t.a) != label_of(t.b))
            .count();
        println!(
            "         touching pairs separated: {separated} of {}",
            p.truth.near_touching_pairs.len()
        );
        if h.is_none() || default_only {
            let c = &p.truth.cylinder;
            println!(
                "         threshold {:.0}; sample: {} (truth: centre ({:.3}, {:.3}) r = {:.3}, z {:.3}..{:.3} mm)",
                l.report.imaging.aggregate_threshold,
                l.report.imaging.sample.describe(),
                c.centre[0],
                c.centre[1],
                c.radius,
                c.z_min,
                c.z_max
            );
            if let Some(n) = &l.report.imaging.noise {
                println!(
                    "         noise in the mortar {:.1} -> {:.1}, CNR {:.1} -> {:.1}; unseeded {}{}",
                    n.mortar_sigma_raw,
                    n.mortar_sigma_denoised,
                    n.cnr_raw,
                    n.cnr_denoised,
                    l.report.imaging.unseeded_regions,
                    n.warning.as_deref().map_or(String::new(), |w| format!("\n  warning: {w}"))
                );
            }
            if let Some(c) = &l.report.imaging.classes {
                let f = |g: &tomomesh::imageops::GreyClass| {
                    format!("{:.0}±{:.0} ({:.3})", g.mean, g.sigma, g.weight)
                };
                println!(
                    "         classes: pores {}, mortar {}, aggregate {}",
                    f(&c.pores),
                    f(&c.mortar),
                    f(&c.aggregate)
                );
            }
            if let Some(f) = &l.report.imaging.sample_fit {
                println!(
                    "         walls {:.3} / {:.3} / {:.3} mm",
                    f.lateral_wall_mm, f.bottom_wall_mm, f.top_wall_mm
                );
            }
        }
        if list_missed && (h == Some(1.0) || default_only) {
            for a in p.truth.aggregates.iter().filter(|a| a.above_sieve) {
                let mut counts: HashMap<u32, u64> = HashMap::new();
                for (&t, &q) in p.labels.data.iter().zip(l.labels.data.iter()) {
                    if t == a.label {
                        *counts.entry(q).or_insert(0) += 1;
                    }
                }
                let best = counts
                    .iter()
                    .filter(|(&q, _)| q >= 2)
                    .map(|(_, &c)| c)
                    .max()
                    .unwrap_or(0);
                if 2 * best < a.volume_voxels {
                    println!(
                        "  missed truth {}: r_eq {:.2} mm, cut lateral/top/bottom {}/{}/{}, {} voxels, labels {:?}",
                        a.label, a.equivalent_radius_mm, a.cut_lateral, a.cut_top, a.cut_bottom, a.volume_voxels, counts
                    );
                }
            }
        }
    }
}
