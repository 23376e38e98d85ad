//! Another material with the same defaults: a granular packing that fills the field
//! of view (a box) with air as its matrix. The grains, brighter than the air, are
//! the particles; the pore space between them is the matrix.

mod common;

use tomomesh::imageops::{Modality, Polarity};
use tomomesh::model::{SampleShape, MATRIX_LABEL};
use tomomesh::phantom::{generate, Phantom, PhantomOptions};

fn packing(seed: u64) -> Phantom {
    generate(&PhantomOptions {
        size: 80,
        seed,
        xray: true,
        air_caps: false,
        granular: true,
        ..Default::default()
    })
    .expect("phantom")
}

/// Labelled with `--modality xray` and inferred: the sample is the whole volume,
/// the grains are matched one to one (>= 85 %; touching irregular grains are split
/// where the distance map says, which gives some of a grain to its neighbour), the matrix is the
/// air between them, and the solid fraction is the truth's.
#[test]
fn a_granular_packing_gives_its_grains_as_particles_and_the_air_as_matrix() {
    let p = packing(3);
    let truth_fraction = p.truth.volume_fractions.aggregates;
    for modality in [Some(Modality::Xray), None] {
        let mut config = common::job_for(&p);
        config.imaging.modality = modality;
        let l = common::label_scan(&common::grey(&p), &config).expect("labelling");
        let i = &l.report.imaging;
        let m = common::score_against_truth(&p, &l.labels.data);
        let matched = m.matched as f64 / m.reference as f64;
        let summary = format!(
            "{modality:?}: {}, {:?}, {m:?}",
            i.sample.describe(),
            i.polarity
        );
        println!("{summary}");
        assert_eq!(i.polarity, Polarity::Bright, "{summary}");
        let SampleShape::Box(b) = i.sample else {
            panic!("a box: {summary}")
        };
        let edge = 80.0 * p.truth.voxel_size_mm;
        let extent = [0, 1, 2].map(|k| b.max[k] - b.min[k]);
        assert!(
            extent
                .iter()
                .all(|e| (e - edge).abs() < 1.01 * p.truth.voxel_size_mm),
            "{summary}"
        );
        assert!(matched >= 0.85, "{summary}");
        assert!(m.median_abs_volume_error <= 0.08, "{summary}");
        // The matrix is the air: 90 % of the truth's air is matrix, and 90 % of the
        // matrix is air (the rest is within a voxel of a grain's surface).
        let (mut air, mut matrix, mut both) = (0u64, 0u64, 0u64);
        for (&t, &l) in p.labels.data.iter().zip(&l.labels.data) {
            air += u64::from(t == MATRIX_LABEL);
            matrix += u64::from(l == MATRIX_LABEL);
            both += u64::from(t == MATRIX_LABEL && l == MATRIX_LABEL);
        }
        assert!(both as f64 >= 0.9 * air.max(matrix) as f64, "{summary}");
        let sample = l.labels.data.iter().filter(|&&v| v != 0).count() as f64;
        let solid = l.labels.data.iter().filter(|&&v| v >= 2).count() as f64;
        let fraction = solid / sample;
        assert!(
            (fraction - truth_fraction).abs() < 0.03,
            "solid fraction {fraction:.3} vs {truth_fraction:.3}: {summary}"
        );
    }
}
