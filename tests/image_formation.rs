//! Imaging on phantoms formed otherwise than the usual one: sharper and blurrier
//! point-spread functions, partial volume by sub-sampling, grey texture inside the
//! phases, correlated noise, stronger cupping and ring artefacts. The boundary rule
//! must hold for images it was not tuned on.

mod common;

use common::label_scan;
use tomomesh::phantom::{generate, ImageFormation, Phantom, PhantomOptions};
use tomomesh::report::LabelMatch;

/// The labels' match to the truth, and the boundary blur the imaging measured.
fn score(p: &Phantom) -> (LabelMatch, Option<f64>) {
    let l = label_scan(&common::grey(p), &common::job_for(p)).expect("labelling");
    (
        common::score_against_truth(p, &l.labels.data),
        l.report.imaging.boundary_blur_vox,
    )
}

/// Sub-sampled partial volume, texture, correlated noise, 10 % cupping and rings, at
/// a blur of half a voxel and of one voxel in both contrasts: 98 % of the particles
/// matched one to one, the median signed volume error within 2 %, the median
/// absolute one within 4 %; the boundary blur measured within a fifth of a voxel of
/// the one formed. (Not resolved yet: at 1.5 voxels of blur 94 % (neutron) and 96 %
/// (x-ray) match, and neutron contrast comes out 2.9 % small with a median absolute
/// error of 5.7 %.)
#[test]
fn boundaries_are_unbiased_on_scans_formed_otherwise() {
    let mut failures = Vec::new();
    for (blur, xray) in [(0.5, false), (0.5, true), (1.0, false), (1.0, true)] {
        let p = generate(&PhantomOptions {
            size: 96,
            seed: 3,
            xray,
            noise_correlation_vox: 1.0,
            formation: ImageFormation {
                blur_vox: blur,
                supersample: 2,
                texture: 0.03,
                cupping: 0.1,
                rings: 0.005,
            },
            ..Default::default()
        })
        .expect("phantom");
        let (m, measured_blur) = score(&p);
        let matched = m.matched as f64 / m.reference as f64;
        let case = format!("blur {blur}, x-ray {xray}: {m:?}, measured blur {measured_blur:?}");
        println!("{case}");
        // The point-spread function and the partial volume of a voxel (a box of
        // variance 1/12) together; the central differences read a sharp edge a
        // little wider.
        let formed_blur = (blur * blur + 1.0 / 12.0_f64).sqrt();
        if !(measured_blur.is_some_and(|b| (b - formed_blur).abs() <= 0.2)
            && matched >= 0.98
            && m.median_volume_error.abs() <= 0.02
            && m.median_abs_volume_error <= 0.04)
        {
            failures.push(case);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}
