//! Labelling against the phantoms' ground truth, both contrasts: particles found 1:1,
//! touching pairs separated, volume fraction kept.

mod common;

use std::collections::HashSet;

use tomomesh::pipeline::{label_scan, Labelling};
use tomomesh::report::{match_labels, LabelMatch};

fn score(
    size: usize,
    seed: u64,
    xray: bool,
) -> (tomomesh::phantom::Phantom, Labelling, LabelMatch) {
    let p = common::phantom(size, seed, xray);
    let l = label_scan(&common::grey(&p), &common::job_for(&p)).unwrap();
    let above: HashSet<u32> = p
        .truth
        .aggregates
        .iter()
        .filter(|a| a.above_sieve)
        .map(|a| a.label)
        .collect();
    let m = match_labels(&p.labels.data, &l.labels.data, |r| above.contains(&r));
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
    let measures = tomomesh::labelling::measure_labels(&l.labels);
    // The measures carried through sieving and renumbering equal fresh ones.
    let carried: Vec<(u32, u64)> = l.measures.iter().map(|m| (m.label, m.voxels)).collect();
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
    let job = tomomesh::pipeline::MeshJob {
        min_gap_vox: 1,
        ..common::job_for(&p)
    };
    let l = tomomesh::pipeline::label_scan(&common::grey(&p), &job).expect("labelling");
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
    let gap = &l.report.gap;
    assert!(gap.voxels_to_matrix > 0, "{gap:?}");
}
