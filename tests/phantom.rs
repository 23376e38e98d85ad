//! The phantom: deterministic, with a truth that matches its label volume.

mod common;

use std::collections::BTreeMap;

use tomomesh::io::{read_volume, ReadOptions};
use tomomesh::model::AnyVolume;

#[test]
fn same_seed_same_volume_other_seed_other_volume() {
    let a = common::phantom(48, 3, false);
    let b = common::phantom(48, 3, false);
    let c = common::phantom(48, 4, false);
    assert_eq!(a.scan.data, b.scan.data);
    assert_eq!(a.labels.data, b.labels.data);
    assert_ne!(a.labels.data, c.labels.data);
}

#[test]
fn same_phantom_whatever_the_thread_count() {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| common::phantom(48, 5, true));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| common::phantom(48, 5, true));
    assert_eq!(one.scan.data, two.scan.data);
    assert_eq!(one.labels.data, two.labels.data);
}

#[test]
fn truth_json_matches_truth_labels_tif() {
    let p = common::phantom(96, 2, false);
    let dir = tempfile::tempdir().unwrap();
    tomomesh::pipeline::write_phantom(&p, dir.path()).unwrap();
    let labels = read_volume(
        &dir.path().join("truth_labels.tif"),
        &ReadOptions::default(),
    )
    .unwrap();
    let AnyVolume::U16(labels) = labels.data else {
        panic!("labels are u16")
    };
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    labels
        .iter()
        .for_each(|&l| *counts.entry(l).or_insert(0) += 1);
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("truth.json")).unwrap()).unwrap();
    let aggregates = truth["aggregates"].as_array().unwrap();
    assert_eq!(aggregates.len(), counts.keys().filter(|&&l| l >= 2).count());
    let vs = truth["voxel_size_mm"].as_f64().unwrap();
    let mut previous = u64::MAX;
    for a in aggregates {
        let label = a["label"].as_u64().unwrap() as u16;
        let voxels = a["volume_voxels"].as_u64().unwrap();
        assert_eq!(counts[&label], voxels, "label {label}");
        assert!((a["volume_mm3"].as_f64().unwrap() - voxels as f64 * vs.powi(3)).abs() < 1e-6);
        assert!(
            voxels <= previous,
            "labels are numbered by decreasing volume"
        );
        previous = voxels;
    }
    let scan = read_volume(&dir.path().join("scan.tif"), &ReadOptions::default()).unwrap();
    let v = scan.voxel_size.expect("scan.tif carries its voxel size");
    assert!((v[0] - vs).abs() < 1e-6 * vs && (v[2] - vs).abs() < 1e-9);
}

#[test]
fn phantom_has_the_features_the_pipeline_must_handle() {
    let p = common::phantom(128, 1, false);
    let t = &p.truth;
    let f = t.volume_fractions.aggregates;
    assert!((0.35..=0.45).contains(&f), "aggregate fraction {f}");
    let big: Vec<_> = t.aggregates.iter().filter(|a| !a.sand).collect();
    assert!(
        big.iter().any(|a| a.cut_lateral),
        "some aggregate is cut by the lateral surface"
    );
    assert!(
        big.iter().any(|a| a.cut_top),
        "some aggregate is cut by the top face"
    );
    assert!(
        big.iter().any(|a| a.cut_bottom),
        "some aggregate is cut by the bottom face"
    );
    assert!(
        t.aggregates
            .iter()
            .filter(|a| a.sand && !a.above_sieve)
            .count()
            > 50,
        "sand below the sieve size"
    );
    assert!(!t.near_touching_pairs.is_empty());
    assert!(
        t.near_touching_pairs.iter().all(|p| p.gap_voxels <= 1),
        "{:?}",
        t.near_touching_pairs
    );
    assert!(t.pores > 0 && t.volume_fractions.pores > 0.0);
    // Not spheres: semi-axes differ.
    assert!(big
        .iter()
        .all(|a| a.semi_axes_mm[0] > 1.05 * a.semi_axes_mm[2]));
    // The cylinder is inside the volume, with air above and below.
    let top = (t.shape[0] as f64 - 0.5) * t.voxel_size_mm;
    assert!(t.cylinder.z_min > 0.0 && t.cylinder.z_max < top);
}

#[test]
fn contrast_follows_the_modality() {
    for xray in [false, true] {
        let p = common::phantom(48, 9, xray);
        let mean = |pred: &dyn Fn(u32) -> bool| {
            let (mut s, mut n) = (0.0, 0.0);
            for (&v, &l) in p.scan.data.iter().zip(p.labels.data.iter()) {
                if pred(l) {
                    s += f64::from(v);
                    n += 1.0;
                }
            }
            s / n
        };
        let (air, mortar, aggregate) = (mean(&|l| l == 0), mean(&|l| l == 1), mean(&|l| l >= 2));
        assert!(air < mortar.min(aggregate));
        assert_eq!(
            aggregate > mortar,
            xray,
            "xray {xray}: aggregate {aggregate}, mortar {mortar}"
        );
    }
}
