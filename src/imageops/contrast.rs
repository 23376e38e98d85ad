//! Whether the scan holds what the imaging looks for: a sample standing out of the
//! air, and two solid phases standing out of the noise. Below these bounds the
//! classes fitted are noise, and every later stage would mesh that noise.

use ndarray::Array3;

use super::classes::PhaseClasses;
use super::diffusion::robust_step_sigma;
use super::phases::NoiseReport;
use crate::error::{Error, Result};

/// The least step from air to the sample, in noise deviations. Real scans have
/// 10 or more; a volume of noise alone, split in three classes, has below 1.
const MIN_SAMPLE_CNR: f64 = 3.0;

/// The least aggregate/mortar step, in deviations of the raw scan's noise. The
/// seed's real x-ray scan, at low contrast, has 2.2; one phase split in two by the
/// mixture fit has well below 1.
const MIN_PHASE_CNR: f64 = 1.0;

/// Refuses a scan in which the "sample" is as grey as the air within the noise:
/// the noise is measured on differences of neighbours, so that no class boundary
/// truncates it.
pub(super) fn check_sample_contrast(
    values: &Array3<f32>,
    air_level: f64,
    sample_level: f64,
) -> Result<()> {
    let Some(step_sigma) = robust_step_sigma(values, |_, _, _| true) else {
        return Ok(());
    };
    let noise = step_sigma / std::f64::consts::SQRT_2;
    let cnr = (sample_level - air_level).abs() / noise.max(1e-12);
    if cnr < MIN_SAMPLE_CNR {
        return Err(Error::stage(
            "sample mask",
            format!(
                "no sample stands out of the air: the brightest class ({sample_level:.1}) is \
                 {cnr:.2} noise deviations ({noise:.1}) above the air ({air_level:.1}), \
                 {MIN_SAMPLE_CNR} at least are needed"
            ),
            "check that the scan contains a sample (a volume of air or noise alone has none)",
        ));
    }
    Ok(())
}

/// Refuses two solid phases that are one within the noise: the aggregate/mortar
/// step over the raw noise in the mortar, or, where no voxel is surely mortar, over
/// the classes' own spread.
pub(super) fn check_phase_contrast(
    classes: &PhaseClasses,
    noise: Option<&NoiseReport>,
) -> Result<()> {
    let (m, a) = (classes.mortar, classes.aggregate);
    let step = (a.mean - m.mean).abs();
    let cnr = noise.map_or_else(
        || {
            step / (0.5 * (m.sigma * m.sigma + a.sigma * a.sigma))
                .sqrt()
                .max(1e-12)
        },
        |n| n.cnr_raw,
    );
    if cnr < MIN_PHASE_CNR {
        return Err(Error::stage(
            "imaging",
            format!(
                "the sample holds one solid phase: the two fitted, {:.1} (mortar) and {:.1}, \
                 are {cnr:.2} noise deviations apart, {MIN_PHASE_CNR} at least are needed for \
                 aggregates",
                m.mean, a.mean
            ),
            "check that the scan shows aggregates; if it does, give their grey level with \
             `imaging.threshold` and `imaging.polarity`",
        ));
    }
    Ok(())
}
