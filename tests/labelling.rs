//! Labelling against the phantoms' ground truth, both contrasts: particles found 1:1,
//! touching pairs separated, volume fraction kept.

mod common;

use std::collections::HashSet;

use common::label_scan;
use tomomesh::pipeline::Labelled as Labelling;
use tomomesh::report::{match_labels, LabelMatch};

fn score(
    size: usize,
    seed: u64,
    xray: bool,
) -> (tomomesh::phantom::Phantom, Labelling, LabelMatch) {
    let p = common::phantom(size, seed, xray);
    let l = label_scan(&common::grey(&p), &common::job_for(&p)).unwrap();
    let m = common::score_against_truth(&p, &l.labels.data);
    (p, l, m)
}

fn assert_accurate(size: usize, seed: u64, xray: bool) {
    let (p, l, m) = score(size, seed, xray);
    let pct = |n: usize| n as f64 / m.reference as f64;
    assert!(pct(m.matched) >= 0.95, "{m:?}");
    assert!(pct(m.merged) <= 0.02, "{m:?}");
    assert!(pct(m.split) <= 0.02, "{m:?}");
    assert!(m.median_iou >= 0.85, "{m:?}");
    let sample = l.labels.data.iter().filter(|&&v| v != 0).count() as f64;
    let fraction = l.labels.data.iter().filter(|&&v| v >= 2).count() as f64 / sample;
    let truth = p.truth.volume_fractions.aggregates_above_sieve;
    assert!(
        (fraction - truth).abs() <= 0.01,
        "aggregate fraction {fraction:.4} vs truth {truth:.4}"
    );
    // Touching pairs in the truth end up as two labels.
    for pair in &p.truth.near_touching_pairs {
        let label_of = |t: u32| tomomesh::report::dominant_label(&p.labels.data, &l.labels.data, t);
        assert_ne!(
            label_of(pair.a),
            label_of(pair.b),
            "touching pair {pair:?} merged"
        );
    }
}

#[test]
fn neutron_phantom_particles_match_the_truth() {
    assert_accurate(128, 1, false);
}

#[test]
fn xray_phantom_particles_match_the_truth() {
    assert_accurate(128, 3, true);
}

#[test]
fn labels_are_numbered_by_decreasing_volume() {
    let (_, l, _) = score(64, 7, false);
    let measures = tomomesh::shared::measures::measure_labels(&l.labels);
    // The measures carried through sieving and renumbering equal fresh ones.
    let carried: Vec<(u32, u64)> = l
        .measures
        .particles
        .iter()
        .map(|m| (m.label, m.voxels))
        .collect();
    let fresh: Vec<(u32, u64)> = measures.iter().map(|m| (m.label, m.voxels)).collect();
    assert_eq!(carried, fresh);
    assert!(measures.windows(2).all(|w| w[0].voxels >= w[1].voxels));
    assert_eq!(measures.first().map(|m| m.label), Some(2));
    assert_eq!(
        measures.last().map(|m| m.label as usize),
        Some(measures.len() + 1)
    );
}

/// With a minimum gap of one voxel no two particles touch, even across an edge or a
/// corner, and no particle is lost to it.
#[test]
fn min_gap_keeps_particles_apart() {
    let p = common::phantom(64, 7, false);
    let mut job = common::job_for(&p);
    job.labelling.min_gap_vox = 1;
    let l = label_scan(&common::grey(&p), &job).expect("labelling");
    let d = &l.labels.data;
    let (nz, ny, nx) = d.dim();
    for ((z, y, x), &a) in d.indexed_iter() {
        if a < 2 {
            continue;
        }
        for (dz, dy, dx) in (0..27).map(|k| (k / 9 - 1, k / 3 % 3 - 1, k % 3 - 1)) {
            let (zz, yy, xx) = (z as i64 + dz, y as i64 + dy, x as i64 + dx);
            if zz < 0 || yy < 0 || xx < 0 || zz >= nz as i64 || yy >= ny as i64 || xx >= nx as i64 {
                continue;
            }
            let b = d[[zz as usize, yy as usize, xx as usize]];
            assert!(
                b < 2 || b == a,
                "particles {a} and {b} touch at {z},{y},{x}"
            );
        }
    }
    // A speck the gap would erase is kept whole and the larger particle gives way
    // around it: nothing touches, as checked above.
    let gap = &l.report.labels.gap;
    assert!(gap.voxels_to_matrix > 0, "{gap:?}");
}

/// The two phantoms where cut particles just above the sieve size used to be lost
/// at the sample surface.
#[test]
fn particles_cut_by_the_surface_are_kept_on_hard_seeds() {
    assert_accurate(128, 2, false);
    assert_accurate(96, 5, true);
}

/// A homogeneous container tube around the sample (touching it, the whole height of
/// the scan) is found and left out, for either contrast: the fitted cylinder is the
/// sample's within a voxel and the particles still match the truth.
#[test]
fn a_container_wall_is_left_out() {
    for xray in [false, true] {
        let p = tomomesh::phantom::generate(&tomomesh::phantom::PhantomOptions {
            size: 96,
            seed: 4,
            xray,
            container_wall_vox: 3.0,
            ..Default::default()
        })
        .unwrap();
        let l = label_scan(&common::grey(&p), &common::job_for(&p)).unwrap();
        let vs = p.truth.voxel_size_mm;
        let fit = l.report.imaging.sample_fit.as_ref().expect("fitted");
        assert!((fit.lateral_wall_mm - 3.0 * vs).abs() < vs, "{fit:?}");
        let c = l.report.imaging.sample.as_cylinder().expect("a cylinder");
        let t = &p.truth.cylinder;
        assert!((c.radius - t.radius).abs() < vs, "{c:?} vs {t:?}");
        assert!((c.centre[0] - t.centre[0]).abs() < vs, "{c:?} vs {t:?}");
        assert!((c.centre[1] - t.centre[1]).abs() < vs, "{c:?} vs {t:?}");
        assert!((c.z_min - t.z_min).abs() < vs && (c.z_max - t.z_max).abs() < vs);
        let m = common::score_against_truth(&p, &l.labels.data);
        assert!(
            m.matched as f64 >= 0.95 * m.reference as f64,
            "xray {xray}: {m:?}"
        );
        assert!(m.merged + m.split <= m.reference / 50, "xray {xray}: {m:?}");
    }
}

/// A prism cut out of the middle of a scan (the sample fills the field of view
/// sideways) is fitted as a box with the cut's own faces, and its particles match.
#[test]
fn a_box_sample_is_fitted_as_a_box() {
    use ndarray::s;
    let p = common::phantom(128, 6, true);
    let grey = common::grey(&p);
    let (y0, y1, x0, x1) = (30usize, 98usize, 24usize, 100usize);
    let crop_grid = tomomesh::model::Grid {
        shape: [128, y1 - y0, x1 - x0],
        spacing: grey.grid.spacing,
        origin: grey.grid.world([0, y0, x0]),
    };
    let scan = tomomesh::model::Volume::new(
        crop_grid,
        grey.data.slice(s![.., y0..y1, x0..x1]).to_owned(),
    );
    let truth = p.labels.data.slice(s![.., y0..y1, x0..x1]).to_owned();
    let l = label_scan(&scan, &common::job_for(&p)).unwrap();
    let tomomesh::model::SampleShape::Box(b) = l.report.imaging.sample else {
        panic!("fitted {:?}", l.report.imaging.sample)
    };
    let vs = p.truth.voxel_size_mm;
    let half = 0.5 * vs;
    let lo = crop_grid.world([0, 0, 0]);
    let hi = crop_grid.world([127, y1 - y0 - 1, x1 - x0 - 1]);
    for k in 0..2 {
        assert!((b.min[k] - (lo[k] - half)).abs() < 1e-9, "{b:?}");
        assert!((b.max[k] - (hi[k] + half)).abs() < 1e-9, "{b:?}");
    }
    assert!((b.min[2] - p.truth.cylinder.z_min).abs() < vs, "{b:?}");
    assert!((b.max[2] - p.truth.cylinder.z_max).abs() < vs, "{b:?}");
    // Truth particles above the sieve by their part inside the prism.
    let mut voxels = std::collections::HashMap::new();
    for &t in truth.iter().filter(|&&t| t >= 2) {
        *voxels.entry(t).or_insert(0u64) += 1;
    }
    let sieve_voxels = 4.0 / 3.0 * std::f64::consts::PI * (p.truth.sieve_radius_mm / vs).powi(3);
    let above: HashSet<u32> = voxels
        .iter()
        .filter(|(_, &n)| n as f64 >= 1.2 * sieve_voxels)
        .map(|(&t, _)| t)
        .collect();
    let m = match_labels(&truth, &l.labels.data, |r| above.contains(&r));
    assert!(m.matched as f64 >= 0.95 * m.reference as f64, "{m:?}");
}

/// Per-particle closing in the pipeline only turns matrix into particle, keeps every
/// particle and makes no new contact between particles.
#[test]
fn closing_only_fills_matrix_and_keeps_particles_apart() {
    let p = common::phantom(64, 7, false);
    let plain = label_scan(&common::grey(&p), &common::job_for(&p)).unwrap();
    let mut job = common::job_for(&p);
    job.labelling.closing_radius_mm = 1.5 * p.truth.voxel_size_mm;
    let closed = label_scan(&common::grey(&p), &job).unwrap();
    assert!(
        closed.report.labels.closing.voxels_added > 0,
        "{:?}",
        closed.report.labels.closing
    );
    // The sieve comes after the cleaning: closing may lift a particle just below the
    // sieve size above it (three on this phantom), and loses none.
    assert!(
        closed.measures.particles.len() >= plain.measures.particles.len(),
        "{} particles closed, {} plain",
        closed.measures.particles.len(),
        plain.measures.particles.len()
    );
    let (a, b) = (&plain.labels.data, &closed.labels.data);
    // Renumbering by volume may reorder the particles: each particle maps to the
    // label most of its voxels have. The only particle voxels that may differ are
    // island fragments, which closing can join back to their own particle.
    let mut overlap: std::collections::HashMap<(u32, u32), usize> = Default::default();
    for (q, &before) in a.indexed_iter() {
        let after = b[q];
        match before {
            0 => assert_eq!(after, 0, "outside changed at {q:?}"),
            1 => assert!(after >= 1, "matrix became outside at {q:?}"),
            l => *overlap.entry((l, after)).or_default() += 1,
        }
    }
    let mut best: std::collections::HashMap<u32, (u32, usize)> = Default::default();
    for (&(l, after), &n) in &overlap {
        let e = best.entry(l).or_insert((after, 0));
        if n > e.1 {
            *e = (after, n);
        }
    }
    let moved: usize = overlap
        .iter()
        .filter(|((l, after), _)| best[l].0 != *after)
        .map(|(_, &n)| n)
        .sum();
    assert!(
        moved as u64 <= plain.report.labels.islands.voxels,
        "{moved} particle voxels moved"
    );
    let images: HashSet<u32> = best.values().map(|v| v.0).collect();
    assert_eq!(images.len(), best.len(), "two particles became one");
    // No two particles touch across a face where one of the two voxels was matrix,
    // but for a particle the sieve took out of the plain labelling (its voxels
    // were matrix there).
    for ((z, y, x), &v) in b.indexed_iter() {
        for n in [[z + 1, y, x], [z, y + 1, x], [z, y, x + 1]] {
            if let Some(&w) = b.get(n) {
                let kept_before = images.contains(&v) && images.contains(&w);
                let new = kept_before && (a[[z, y, x]] == 1 || a[n] == 1);
                assert!(
                    !(v >= 2 && w >= 2 && v != w && new),
                    "new contact {v}/{w} at {z},{y},{x}"
                );
            }
        }
    }
}

/// A deep watershed (h = 3 voxels, against over-splitting rough grains) merges some
/// touching grains; the neck rule keeps them apart where their contact is narrow.
#[test]
fn the_neck_rule_splits_grains_a_deep_watershed_merges() {
    let p = common::phantom(128, 2, false);
    let merged = |neck_ratio: f64| {
        let mut job = common::job_for(&p);
        job.labelling.separation = tomomesh::labelling::Separation::Watershed {
            h_mm: Some(3.0 * p.truth.voxel_size_mm),
            neck_ratio,
        };
        let l = label_scan(&common::grey(&p), &job).unwrap();
        common::score_against_truth(&p, &l.labels.data)
    };
    let (plain, necked) = (merged(0.0), merged(0.7));
    assert!(plain.merged >= 4, "{plain:?}");
    assert!(necked.merged * 4 <= plain.merged, "{necked:?} vs {plain:?}");
    assert!(necked.split <= plain.split + 1, "{necked:?} vs {plain:?}");
}

/// Fitting, flattening, thresholds and the watershed give the same labels whatever
/// the thread count (here with a container wall, so every fitting step runs).
#[test]
fn labels_do_not_depend_on_the_thread_count() {
    let p = tomomesh::phantom::generate(&tomomesh::phantom::PhantomOptions {
        size: 80,
        seed: 9,
        container_wall_vox: 2.0,
        ..Default::default()
    })
    .unwrap();
    let grey = common::grey(&p);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| label_scan(&grey, &common::job_for(&p)).unwrap())
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.labels.data, two.labels.data);
    assert_eq!(
        one.report.imaging.aggregate_threshold,
        two.report.imaging.aggregate_threshold
    );
    assert_eq!(
        format!("{:?}", one.report.imaging.flattening),
        format!("{:?}", two.report.imaging.flattening)
    );
}

/// Handing the scan over (so it is freed before the watershed) changes nothing, with
/// the median and a smoothed extent too.
#[test]
fn an_owned_scan_gives_the_same_labels() {
    let p = common::phantom(64, 3, true);
    let mut job = common::job_for(&p);
    job.imaging.median_radius_vox = 1;
    job.imaging.refine_sigma_vox = Some(0.5);
    let borrowed = label_scan(&common::grey(&p), &job).unwrap();
    let owned = tomomesh::pipeline::Job::new(job)
        .unwrap()
        .label_owned(common::grey(&p))
        .unwrap();
    assert_eq!(borrowed.labels.data, owned.labels.data);
    assert!(owned.measures.particles.len() > 10);
}
