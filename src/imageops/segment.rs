//! The imaging stage: from a grey scan to the phase masks the labelling needs.
//!
//! Air is found first (three-class Otsu on the whole volume), then the sample (a
//! fitted cylinder or box, or the one given, less any container wall), then the
//! grey values are flattened (cupping and the blurred rim) and denoised inside the
//! sample, and the aggregates are thresholded there (Otsu, polarity inferred as the
//! minority phase). The denoised mask says which particles exist; a sharper one
//! says how far each extends.

use std::borrow::Cow;

use ndarray::{Array3, Zip};
use serde::{Deserialize, Serialize};

use super::filter::{gaussian_blur_within, median_filter};
use super::flatten::{apply_flattening, measure_flattening, Flattening};
use super::sample::{fit_sample, SampleFit, ShapeKind};
use super::threshold::{class_stats, multi_otsu3, otsu};
use crate::error::{Error, Result};
use crate::model::{zone, Cylinder, PhaseMasks, SampleBox, SampleShape, Volume};
use crate::shared::gaussian::blur_in_place;
use crate::shared::histogram::{histogram, Histogram};

/// Which phase the aggregates are, relative to the mortar.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// Aggregates darker than mortar (neutron imaging of concrete).
    Dark,
    /// Aggregates brighter than mortar (x-ray imaging).
    Bright,
}

/// The aggregate/mortar threshold; in TOML `"auto"` or a number.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "ThresholdRepr", into = "ThresholdRepr")]
pub enum Threshold {
    /// Otsu on the smoothed values inside the fitted sample.
    Auto,
    /// A grey value in the scan's own units.
    Value(f64),
}

#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum ThresholdRepr {
    Word(AutoWord),
    Value(f64),
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum AutoWord {
    Auto,
}

impl From<ThresholdRepr> for Threshold {
    fn from(r: ThresholdRepr) -> Self {
        match r {
            ThresholdRepr::Word(AutoWord::Auto) => Threshold::Auto,
            ThresholdRepr::Value(v) => Threshold::Value(v),
        }
    }
}

impl From<Threshold> for ThresholdRepr {
    fn from(t: Threshold) -> Self {
        match t {
            Threshold::Auto => ThresholdRepr::Word(AutoWord::Auto),
            Threshold::Value(v) => ThresholdRepr::Value(v),
        }
    }
}

/// Where the sample is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SampleSpec {
    /// Fitted to the scan (see [`fit_sample`]): a z-axis cylinder or an axis-aligned
    /// box, whichever covers the sample's footprint better.
    Fit,
    FitCylinder,
    FitBox,
    /// A given cylinder, in mm.
    Cylinder(Cylinder),
    /// A given box, in mm.
    Box(SampleBox),
}

/// Parameters of the imaging stage (the `[imaging]` table of a job file).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImagingOptions {
    pub threshold: Threshold,
    /// None: inferred (aggregates are the minority phase of the sample).
    pub polarity: Option<Polarity>,
    /// Gaussian denoising before thresholding, in voxels (default 1; 0 for none).
    pub denoise_sigma_vox: f64,
    /// 3D median filter radius in voxels, applied before the Gaussian (default 0).
    pub median_radius_vox: usize,
    /// Restore particle extent from the scan smoothed with this sigma (voxels;
    /// 0, the default, for the raw scan; raise it for noisy scans): particles are
    /// found on the denoised image, then clipped to and grown (up to 3 voxels) into
    /// the sharper mask. None: keep the denoised extent, which is smaller (smoothing
    /// shrinks curved bodies: about 2 points of aggregate fraction on the phantoms).
    pub refine_sigma_vox: Option<f64>,
    /// The sample: fitted (default) or given.
    pub sample: SampleSpec,
    /// When fitting, find a homogeneous container wall (a tube, its floor or lid)
    /// inside the fitted shape and leave it out (default true).
    pub find_container_wall: bool,
    /// Removed from the sample's sides, in mm: a container wall the fit did not find,
    /// or a damaged skin (default 0).
    pub sample_margin_mm: f64,
    /// Correct cupping and the partial-volume rim at the sample surface by gains
    /// measured on the scan's mean profiles (see [`Flattening`]) before denoising and
    /// thresholding; the Gaussian denoising then ignores the air around the sample
    /// (default true).
    pub flatten: bool,
}

impl Default for ImagingOptions {
    fn default() -> Self {
        ImagingOptions {
            threshold: Threshold::Auto,
            polarity: None,
            denoise_sigma_vox: 1.0,
            median_radius_vox: 0,
            refine_sigma_vox: Some(0.0),
            sample: SampleSpec::Fit,
            find_container_wall: true,
            sample_margin_mm: 0.0,
            flatten: true,
        }
    }
}

/// What the imaging stage decided, for the reports.
#[derive(Debug, Clone, Serialize)]
pub struct ImagingReport {
    pub air_threshold: f64,
    pub aggregate_threshold: f64,
    pub polarity: Polarity,
    pub polarity_inferred: bool,
    /// The sample the labels fill.
    pub sample: SampleShape,
    /// How the sample was fitted (None: given).
    pub sample_fit: Option<SampleFit>,
    pub flattening: Flattening,
}

/// The imaging stage's result.
pub struct Segmented {
    pub masks: PhaseMasks,
    pub report: ImagingReport,
    /// Denoised values inside the sample, where the aggregate threshold was chosen.
    pub sample_histogram: Histogram,
}

/// Rim of the sample (in voxels) where, without flattening, partial volume with the
/// air makes grey values meaningless; its voxels take the labels of their inner
/// neighbours.
const RIM_VOXELS: f64 = 2.0;
/// With flattening, the rim is where the flat-field gain is below this.
const RIM_GAIN: f64 = 0.3;

/// The imaging stage: sample, flattening, denoising, threshold and polarity, and
/// the phase masks. Give the scan owned (`Cow::Owned`) to free it as soon as the
/// masks are made, before the labelling's peak.
pub fn segment(scan: Cow<'_, Volume<f32>>, options: &ImagingOptions) -> Result<Segmented> {
    let grid = scan.grid;
    // Intermediate volumes are dropped as soon as they are used: peak memory matters
    // at 512^3 and beyond.
    let median = (options.median_radius_vox > 0)
        .then(|| median_filter(&scan.data, options.median_radius_vox));
    let filtered = median.as_ref().unwrap_or(&scan.data);
    // Air is the lowest of three classes in the whole volume, for either contrast;
    // the mortar is the more populous of the other two. The sample surface is where
    // the value crosses halfway from air to mortar, which is unbiased for a blurred
    // edge (the air/solid Otsu threshold is not: it sits near the air).
    let whole = histogram(filtered, None, 256);
    let (air_threshold, t2) = multi_otsu3(&whole);
    let classes = class_stats(&whole, &[air_threshold, t2]);
    let mortar_level = if classes[1].1 >= classes[2].1 {
        classes[1].0
    } else {
        classes[2].0
    };
    let air_level = classes[0].0;
    let edge_threshold = 0.5 * (air_level + mortar_level);
    let fit_kind = match options.sample {
        SampleSpec::Fit => Some(ShapeKind::Auto),
        SampleSpec::FitCylinder => Some(ShapeKind::Cylinder),
        SampleSpec::FitBox => Some(ShapeKind::Box),
        SampleSpec::Cylinder(_) | SampleSpec::Box(_) => None,
    };
    let (found, sample_fit) = match (fit_kind, options.sample) {
        (Some(kind), _) => {
            let fit = fit_sample(
                filtered,
                edge_threshold,
                &grid,
                kind,
                options.find_container_wall,
            )
            .ok_or_else(|| {
                Error::stage(
                    "sample mask",
                    "no voxel is brighter than the air threshold",
                    "check that the scan contains a sample",
                )
            })?;
            (fit.shape, Some(fit))
        }
        (None, SampleSpec::Cylinder(c)) => (SampleShape::Cylinder(c), None),
        (None, SampleSpec::Box(b)) => (SampleShape::Box(b), None),
        (None, _) => unreachable!("every fitted spec has a kind"),
    };
    let sample = (options.sample_margin_mm >= 0.0)
        .then(|| found.shrunk(options.sample_margin_mm, 0.0))
        .flatten()
        .ok_or_else(|| {
            Error::parameter(
                format!(
                    "sample margin {} mm does not fit the sample ({})",
                    options.sample_margin_mm,
                    found.describe()
                ),
                "give a margin of 0 or more and below half the sample's width",
            )
        })?;
    let flattening = if options.flatten {
        measure_flattening(filtered, &grid, &sample, air_level)
    } else {
        Flattening::none(sample, &grid)
    };
    // Flattened (and, when flattening, set to air outside), then denoised; when
    // flattening the blur averages sample voxels only.
    let prepare = |mut v: Array3<f32>, sigma: f64| {
        if options.flatten {
            apply_flattening(&mut v, &grid, &flattening);
        }
        match (sigma > 0.0, options.flatten) {
            (false, _) => v,
            (true, true) => gaussian_blur_within(v, &grid, &sample, [sigma; 3], air_level as f32),
            (true, false) => {
                blur_in_place(&mut v, [sigma; 3]);
                v
            }
        }
    };
    // The median is worked on in place; the scan itself is needed again for the
    // particles' extent.
    let smooth = prepare(
        median.unwrap_or_else(|| scan.data.clone()),
        options.denoise_sigma_vox,
    );
    // The rim: voxels whose grey value says little (the outermost, mixed with air,
    // where the flat-field gain is below 0.3; two voxels deep without flattening)
    // take the labels of their inner neighbours.
    let geometric_inner = sample.shrunk(RIM_VOXELS * grid.spacing[0], RIM_VOXELS * grid.spacing[2]);
    let Some(geometric_inner) = geometric_inner else {
        return Err(Error::stage(
            "sample mask",
            "the fitted sample is only a few voxels across",
            "check the scan and its contrast",
        ));
    };
    // One byte per voxel for where it is: outside, rim, or inside the rim.
    let zones = Zip::indexed(&smooth).par_map_collect(|(z, y, x), _| {
        let p = grid.world([z, y, x]);
        let inner = if options.flatten {
            flattening.rim_gain(p) >= RIM_GAIN
        } else {
            geometric_inner.contains(p)
        };
        match (sample.contains(p), inner) {
            (false, _) => zone::OUTSIDE,
            (true, false) => zone::RIM,
            (true, true) => zone::INNER,
        }
    });
    let solid = Zip::from(&smooth)
        .and(&zones)
        .par_map_collect(|&v, &z| z == zone::INNER && f64::from(v) > air_threshold);
    let hist = histogram(&smooth, Some(&solid), 256);
    let (aggregate_threshold, polarity, polarity_inferred) = {
        let t = match options.threshold {
            Threshold::Auto => otsu(&hist),
            Threshold::Value(v) => v,
        };
        let below = Zip::from(&smooth)
            .and(&solid)
            .fold(0u64, |n, &v, &s| n + u64::from(s && f64::from(v) < t));
        let total = solid.iter().filter(|&&s| s).count() as u64;
        match options.polarity {
            Some(p) => (t, p, false),
            None => (
                t,
                if 2 * below < total {
                    Polarity::Dark
                } else {
                    Polarity::Bright
                },
                true,
            ),
        }
    };
    let particle = aggregate_mask(&smooth, &solid, polarity, aggregate_threshold);
    drop(smooth);
    // The smoothed image decides which particles exist and where they touch; a less
    // smoothed one decides their extent (smoothing shrinks curved bodies).
    let fine = options.refine_sigma_vox.map(|sigma| {
        if sigma > 0.0 {
            aggregate_mask(
                &prepare(scan.data.clone(), sigma),
                &solid,
                polarity,
                aggregate_threshold,
            )
        } else {
            Zip::indexed(&scan.data)
                .and(&solid)
                .par_map_collect(|(z, y, x), &v, &s| {
                    let v = if options.flatten {
                        flattening.apply(v, grid.world([z, y, x]))
                    } else {
                        v
                    };
                    s && is_aggregate(v, polarity, aggregate_threshold)
                })
        }
    });
    Ok(Segmented {
        masks: PhaseMasks {
            grid,
            zone: zones,
            particles: particle,
            extent: fine,
        },
        report: ImagingReport {
            air_threshold,
            aggregate_threshold,
            polarity,
            polarity_inferred,
            sample,
            sample_fit,
            flattening,
        },
        sample_histogram: hist,
    })
}

/// Voxels of `solid` on the aggregate side of `threshold`.
fn aggregate_mask(
    values: &Array3<f32>,
    solid: &Array3<bool>,
    polarity: Polarity,
    threshold: f64,
) -> Array3<bool> {
    Zip::from(values)
        .and(solid)
        .par_map_collect(|&v, &s| s && is_aggregate(v, polarity, threshold))
}

fn is_aggregate(v: f32, polarity: Polarity, threshold: f64) -> bool {
    match polarity {
        Polarity::Dark => f64::from(v) < threshold,
        Polarity::Bright => f64::from(v) > threshold,
    }
}
