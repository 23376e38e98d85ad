//! The imaging stage: from a grey scan to the phase masks the labelling needs.
//!
//! Air is found first (three-class Otsu on the whole volume), then the sample (a
//! fitted cylinder or box, or the one given, less any container wall), then the
//! grey values are flattened (cupping and the blurred rim) and denoised inside the
//! sample (guided diffusion, its edge scale from the noise in the mortar), and the
//! phases are fitted there (pores, mortar, aggregates: a mixture of the flattest
//! voxels; polarity: the less populous solid phase). The denoised mask, grown from
//! confident seeds, says which particles exist; a sharper one, at a level corrected
//! for curvature, says how far each extends.

use std::borrow::Cow;

use ndarray::{Array3, Zip};
use serde::{Deserialize, Serialize};

use super::classes::{fit_phases, PhaseClasses};
use super::container::normal_cdf;
use super::diffusion::{
    anisotropic_diffusion, diffusion_steps, quantile_of, robust_sigma, robust_step_sigma,
};
use super::filter::{gaussian_blur_within, median_filter};
use super::flatten::{apply_flattening, measure_flattening, Flattening};
use super::pores::{near, pore_mask, PORE_GROWTH_VOX};
use super::sample::{fit_sample, SampleFit, ShapeKind};
use super::threshold::{class_stats, multi_otsu3, otsu};
use crate::error::{Error, Result};
use crate::model::{zone, Cylinder, PhaseMasks, SampleBox, SampleShape, Volume};
use crate::shared::components::{connected_components, Connectivity};
use crate::shared::gaussian::blur_in_place;
use crate::shared::histogram::{histogram, Histogram};

/// How the scan was made, which sets the polarity from physics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Modality {
    /// Neutrons: the hydrogen-rich cement paste attenuates more than the
    /// aggregates, which are darker.
    Neutron,
    /// X-rays: the denser aggregates (or grains) are brighter than the paste (or the
    /// pore space around them).
    Xray,
}

impl Modality {
    pub fn polarity(self) -> Polarity {
        match self {
            Modality::Neutron => Polarity::Dark,
            Modality::Xray => Polarity::Bright,
        }
    }
}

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

/// How the scan is denoised before the phases are separated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Denoise {
    /// A Gaussian of `denoise_sigma_vox` (shrinks curved particles and blurs
    /// low-contrast boundaries into the noise).
    Gaussian,
    /// Anisotropic diffusion guided by that Gaussian (see
    /// [`super::diffusion::anisotropic_diffusion`]): smooths within phases, not
    /// across their boundaries; its edge scale is set from the noise measured in
    /// the mortar.
    Diffusion,
}

/// How the phases inside the sample are told apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PhaseModel {
    /// Otsu's two classes of the solid voxels (needs two well-separated peaks).
    Otsu,
    /// Pores, mortar and aggregates as a Gaussian mixture of the histogram (see
    /// [`super::classes::fit_phases`]).
    Mixture,
}

/// Noise and contrast measured in the sample.
#[derive(Debug, Clone, Serialize)]
pub struct NoiseReport {
    /// Robust deviation of the grey values in the mortar, before and after
    /// denoising (scan units, after flattening).
    pub mortar_sigma_raw: f64,
    pub mortar_sigma_denoised: f64,
    /// Aggregate/mortar step over those deviations.
    pub cnr_raw: f64,
    pub cnr_denoised: f64,
    /// Set when the contrast-to-noise ratio is too low to trust the boundaries.
    pub warning: Option<String>,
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
    /// How the scan was made: sets the polarity (neutron: aggregates dark; x-ray:
    /// bright). None: `polarity`, else inferred.
    pub modality: Option<Modality>,
    /// None: from `modality`, else inferred (the aggregates are the phase that forms
    /// separate bodies, the mortar the one that holds together).
    pub polarity: Option<Polarity>,
    /// How the scan is denoised before the phases are separated (default:
    /// edge-preserving diffusion).
    pub denoise: Denoise,
    /// Gaussian smoothing in voxels (default 1; 0 for none): the denoising itself
    /// with `denoise = "gaussian"`, the guide that tells edges from noise with
    /// `"diffusion"`.
    pub denoise_sigma_vox: f64,
    /// With diffusion: how far it smooths flat regions, as the sigma in voxels of
    /// the Gaussian that would smooth them alike (default 1.5).
    pub diffusion_sigma_vox: f64,
    /// How the phases inside the sample are told apart (default: a mixture model of
    /// pores, mortar and aggregates).
    pub phases: PhaseModel,
    /// With the mixture model: particles must hold a voxel that is aggregate with at
    /// least this posterior probability (hysteresis from confident seeds); their
    /// boundaries are then at the half-contrast level. 0.5: no hysteresis
    /// (default 0.97).
    pub seed_confidence: f64,
    /// Below this aggregate/mortar contrast-to-noise ratio after denoising, the run
    /// warns that particle boundaries are uncertain (default 3).
    pub min_cnr: f64,
    /// 3D median filter radius in voxels, applied before the Gaussian (default 0).
    pub median_radius_vox: usize,
    /// Restore particle extent from a sharper mask: particles are found on the
    /// denoised image, then clipped to and grown (up to 3 voxels) into it. 0, the
    /// default: with the mixture model, the diffused image with boundaries placed
    /// by their curvature and the measured blur (see `curvature_corrected_extent`),
    /// else the raw scan at the threshold; above 0: the scan smoothed with this
    /// sigma (voxels) at the threshold. None: keep the denoised extent, which is
    /// smaller (smoothing shrinks curved bodies).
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
            modality: None,
            polarity: None,
            denoise: Denoise::Diffusion,
            denoise_sigma_vox: 1.0,
            diffusion_sigma_vox: 1.5,
            phases: PhaseModel::Mixture,
            seed_confidence: 0.97,
            min_cnr: 3.0,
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
    /// What the inferred polarity rests on (None when given).
    pub polarity_evidence: Option<PolarityEvidence>,
    /// The sample the labels fill.
    pub sample: SampleShape,
    /// How the sample was fitted (None: given).
    pub sample_fit: Option<SampleFit>,
    pub flattening: Flattening,
    /// The phases fitted to the denoised values inside the sample (None when the
    /// histogram could not be fitted, e.g. a single grey value).
    pub classes: Option<PhaseClasses>,
    /// None without a mixture fit to say where the mortar is.
    pub noise: Option<NoiseReport>,
    /// Particles given up because no voxel of theirs was a confident seed.
    pub unseeded_regions: usize,
    /// Particle boundaries were placed on the denoised image (the raw scan being
    /// too noisy), not on the raw scan.
    pub boundaries_on_denoised: bool,
    /// The blur of the aggregate/mortar boundaries, in voxels (the sigma of a
    /// Gaussian point-spread function), measured where the particles' extent was
    /// placed; None when it was not measured.
    pub boundary_blur_vox: Option<f64>,
}

/// Why the polarity was inferred as it was: each reading of the histogram's second
/// solid phase (aggregates darker, or brighter, than the mortar) as a mask at its
/// half level. Aggregates are many separate bodies; a reading whose "aggregates"
/// are few and hold together is the mortar (or the sample's rim) read the wrong way.
#[derive(Debug, Clone, Serialize)]
pub struct PolarityEvidence {
    /// The darker reading (None: no darker second phase was fitted).
    pub dark: Option<PolarityReading>,
    pub bright: Option<PolarityReading>,
    /// Set when the evidence is weak: the two readings' body counts are close.
    pub warning: Option<String>,
}

/// One reading's aggregate mask.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PolarityReading {
    /// 6-connected pieces of at least the smallest kept particle's volume (27
    /// voxels at least).
    pub bodies: usize,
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
/// the phase masks; with `find_pores`, the pores' mask too (see [`pore_mask`]). Give
/// the scan owned (`Cow::Owned`) to free it as soon as the masks are made, before
/// the labelling's peak.
///
/// `smallest_particle_vox`, the radius in voxels of the smallest particle the job
/// keeps (its sieve radius), caps the smoothing: a Gaussian guide of sigma s moves
/// the half level of a particle of radius R inward by about s^2 / R, so the guide
/// is at most R / 5 (a tenth of a voxel at R = 2.5) and the diffusion at most R / 3.
pub fn segment(
    scan: Cow<'_, Volume<f32>>,
    options: &ImagingOptions,
    find_pores: bool,
    smallest_particle_vox: Option<f64>,
) -> Result<Segmented> {
    let cap = |sigma: f64, share: f64| {
        smallest_particle_vox
            .filter(|r| r.is_finite() && *r > 0.0)
            .map_or(sigma, |r| sigma.min(share * r))
    };
    let guide_sigma = cap(options.denoise_sigma_vox, 0.2);
    let diffusion_sigma = cap(options.diffusion_sigma_vox, 1.0 / 3.0);
    let given_polarity = options
        .polarity
        .or(options.modality.map(Modality::polarity));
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
    // The flattened scan (set to air outside when flattening); the scan itself is
    // freed here when it was given owned.
    let mut flat = match median {
        Some(m) => m,
        None => match scan {
            Cow::Owned(v) => v.data,
            Cow::Borrowed(v) => v.data.clone(),
        },
    };
    if options.flatten {
        apply_flattening(&mut flat, &grid, &flattening);
    }
    // The Gaussian: the denoised image itself, or the diffusion's guide. When
    // flattening it averages sample voxels only.
    let sigma = guide_sigma;
    let smooth = match (sigma > 0.0, options.flatten) {
        (false, _) => flat.clone(),
        (true, true) => {
            gaussian_blur_within(flat.clone(), &grid, &sample, [sigma; 3], air_level as f32)
        }
        (true, false) => {
            let mut v = flat.clone();
            blur_in_place(&mut v, [sigma; 3]);
            v
        }
    };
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
    let inner = zones.mapv(|z| z == zone::INNER);
    // The phases are fitted to the voxels inside them: the flattest of the guide,
    // where no boundary blurs two phases together.
    let flat_inner =
        (options.phases == PhaseModel::Mixture).then(|| flattest(&smooth, &inner, FLAT_FRACTION));
    let phase_fit = |values: &Array3<f32>, brighter: Option<bool>| {
        flat_inner.as_ref().and_then(|m| {
            fit_phases(
                &histogram(values, Some(m), MIXTURE_BINS),
                air_level,
                brighter,
            )
        })
    };
    // The noise is measured in the flattest mortar, away from boundaries.
    let mortar_where =
        |c: &PhaseClasses, values| surely_mortar(*c, values, flat_inner.as_ref().unwrap_or(&inner));
    // The polarity: given, or the reading of the guide's phases whose aggregates are
    // separate bodies.
    let (guide_classes, polarity_evidence) = match given_polarity {
        Some(p) => (phase_fit(&smooth, Some(p == Polarity::Bright)), None),
        None => {
            let readings = [false, true].map(|bright| phase_fit(&smooth, Some(bright)));
            infer_polarity(readings, &smooth, &inner, smallest_particle_vox)
        }
    };
    let denoised = match options.denoise {
        Denoise::Gaussian => None,
        Denoise::Diffusion => {
            // The edge scale: three deviations of the guide's voxel-to-voxel steps in
            // the mortar, so that noise diffuses and boundaries do not. Without a fit,
            // the guide's steps everywhere inside.
            let steps = match &guide_classes {
                Some(c) => robust_step_sigma(&smooth, mortar_where(c, &smooth)),
                None => robust_step_sigma(&smooth, |z, y, x| inner[[z, y, x]]),
            };
            steps.filter(|s| *s > 0.0).map(|s| {
                anisotropic_diffusion(
                    flat.clone(),
                    &smooth,
                    &zones,
                    (3.0 * s) as f32,
                    diffusion_steps(diffusion_sigma),
                )
            })
        }
    };
    let values = denoised.as_ref().unwrap_or(&smooth);
    let classes = match (&denoised, guide_classes) {
        (Some(d), Some(g)) => phase_fit(d, Some(g.aggregate_brighter())).or(Some(g)),
        (_, c) => c,
    };
    // Noise before and after denoising, over the same voxels (the surest mortar by
    // the final phases): so the two are comparable and denoising cannot seem to add
    // noise by measuring it elsewhere.
    let noise = classes.as_ref().and_then(|c| {
        let raw = robust_sigma(&flat, mortar_where(c, values))?;
        let denoised_sigma = robust_sigma(values, mortar_where(c, values))?;
        let step = (c.aggregate.mean - c.mortar.mean).abs();
        let (cnr_raw, cnr_denoised) = (step / raw.max(1e-12), step / denoised_sigma.max(1e-12));
        let warning = (cnr_denoised < options.min_cnr).then(|| {
            format!(
                "the aggregate/mortar contrast-to-noise ratio is {cnr_denoised:.1} after \
                 denoising ({cnr_raw:.1} before): particle boundaries are uncertain; raise \
                 imaging.diffusion_sigma_vox (now {diffusion_sigma:.2}), add \
                 imaging.median_radius_vox = 1, or scan with more exposure"
            )
        });
        Some(NoiseReport {
            mortar_sigma_raw: raw,
            mortar_sigma_denoised: denoised_sigma,
            cnr_raw,
            cnr_denoised,
            warning,
        })
    });
    drop(flat_inner);
    let solid = Zip::from(values)
        .and(&inner)
        .par_map_collect(|&v, &i| i && f64::from(v) > air_threshold);
    drop(inner);
    let hist = histogram(values, Some(&solid), 256);
    // The mixture decides unless the threshold is given.
    let mixture = classes.filter(|_| options.threshold == Threshold::Auto);
    let (aggregate_threshold, polarity, polarity_inferred) = match mixture {
        Some(c) => (c.half_level(), polarity_of(&c), given_polarity.is_none()),
        None => {
            let t = match options.threshold {
                Threshold::Auto => otsu(&hist),
                Threshold::Value(v) => v,
            };
            let below = Zip::from(values)
                .and(&solid)
                .fold(0u64, |n, &v, &s| n + u64::from(s && f64::from(v) < t));
            let total = solid.iter().filter(|&&s| s).count() as u64;
            // With a given threshold the fitted phases still tell the polarity;
            // without them, the aggregates are the minority.
            let fitted = classes.as_ref().map(polarity_of);
            let minority = if 2 * below < total {
                Polarity::Dark
            } else {
                Polarity::Bright
            };
            match given_polarity {
                Some(p) => (t, p, false),
                None => (t, fitted.unwrap_or(minority), true),
            }
        }
    };
    let pores = if find_pores {
        let c = classes.as_ref().ok_or_else(|| {
            Error::stage(
                "pores",
                "the grey values inside the sample could not be fitted as pores, mortar and aggregates",
                "mesh the pores as matrix (`--pores matrix`), or check the scan's contrast",
            )
        })?;
        let blur = edge_blur_vox(values, &solid, c);
        Some(pore_mask(values, &smooth, &zones, c, air_level, blur))
    } else {
        None
    };
    let mut particle = aggregate_mask(values, &solid, polarity, aggregate_threshold);
    // A pore's blurred rim passes through the aggregates' grey level in neutron
    // contrast: it is neither aggregate nor a seed of one.
    let near_pores = pores.as_ref().map(|p| {
        remove_from(&mut particle, p);
        near(p, PORE_GROWTH_VOX)
    });
    let unseeded_regions = match mixture {
        Some(c) if options.seed_confidence > 0.5 => {
            let confidence = options.seed_confidence.min(0.999_999);
            // The values' correlation volume: that of a Gaussian of the smoothing
            // they had, (2 sqrt(pi) s)^3 voxels.
            let smoothing = if denoised.is_some() {
                diffusion_sigma.max(guide_sigma)
            } else {
                guide_sigma
            };
            let mean_seed = MeanSeed {
                mortar: c.mortar.mean,
                sigma: c.mortar.sigma,
                voxels_per_sample: (2.0 * std::f64::consts::PI.sqrt() * smoothing)
                    .powi(3)
                    .max(1.0),
                z: normal_quantile(confidence),
            };
            keep_seeded(
                &mut particle,
                values,
                polarity,
                c.aggregate_level(confidence),
                near_pores.as_ref(),
                Some(mean_seed),
            )
        }
        _ => 0,
    };
    drop(near_pores);
    // The denoised image decides which particles exist and where they touch; a less
    // smoothed one decides their extent (smoothing shrinks curved bodies).
    let on_denoised = mixture.is_some()
        && options.refine_sigma_vox == Some(0.0)
        && denoised.is_some()
        && noise
            .as_ref()
            .is_some_and(|n| n.cnr_raw < RAW_BOUNDARY_MIN_CNR);
    let mut boundary_blur_vox = None;
    let fine = options.refine_sigma_vox.map(|sigma| {
        // With the mixture, boundaries are placed on the raw scan when its noise
        // allows, else on the edge-preserving denoised image (which loses some volume
        // of small particles: 7 % at four voxels' radius), at a level corrected for
        // the shrinkage the blur gives curved particles.
        let mixture_extent = mixture.filter(|_| sigma == 0.0).and_then(|c| {
            let source = if on_denoised {
                denoised.as_ref()?
            } else {
                &flat
            };
            let blur = edge_blur_vox(source, &solid, &c)?;
            Some((
                curvature_corrected_extent(source, &smooth, &solid, &c, blur),
                blur,
            ))
        });
        if let Some((extent, blur)) = mixture_extent {
            boundary_blur_vox = Some(blur);
            extent
        } else if sigma > 0.0 {
            let smoothed = if options.flatten {
                gaussian_blur_within(flat.clone(), &grid, &sample, [sigma; 3], air_level as f32)
            } else {
                let mut v = flat.clone();
                blur_in_place(&mut v, [sigma; 3]);
                v
            };
            aggregate_mask(&smoothed, &solid, polarity, aggregate_threshold)
        } else {
            aggregate_mask(&flat, &solid, polarity, aggregate_threshold)
        }
    });
    let fine = match (fine, &pores) {
        (Some(mut f), Some(p)) => {
            remove_from(&mut f, p);
            Some(f)
        }
        (f, _) => f,
    };
    Ok(Segmented {
        masks: PhaseMasks {
            grid,
            zone: zones,
            particles: particle,
            extent: fine,
            pores,
        },
        report: ImagingReport {
            air_threshold,
            aggregate_threshold,
            polarity,
            polarity_inferred,
            polarity_evidence: polarity_evidence.filter(|_| polarity_inferred),
            sample,
            sample_fit,
            flattening,
            classes,
            noise,
            unseeded_regions,
            boundaries_on_denoised: on_denoised,
            boundary_blur_vox,
        },
        sample_histogram: hist,
    })
}

/// The polarity the fitted phases say.
fn polarity_of(c: &PhaseClasses) -> Polarity {
    if c.aggregate_brighter() {
        Polarity::Bright
    } else {
        Polarity::Dark
    }
}

/// Below this ratio of the two readings' body counts the polarity is called weakly
/// supported.
const POLARITY_CLEAR_RATIO: f64 = 1.5;

/// The smallest piece of a reading's aggregate mask that counts as a body, in
/// voxels, when the job keeps every size: 3^3, below which a piece is as likely
/// noise. Else a body holds the smallest kept particle's volume: pores and specks
/// of the mortar are smaller.
const BODY_VOXELS: f64 = 27.0;

/// Of the two readings of the phases (aggregates darker, brighter), the one whose
/// aggregate mask at its half level on `values` within `inside` holds more separate
/// bodies. Aggregates are many bodies; the same mask of the other reading is the
/// brighter or darker part of the mortar, or a rim darkened by the reconstruction,
/// which holds together in few large pieces and noise specks.
fn infer_polarity(
    [dark, bright]: [Option<PhaseClasses>; 2],
    values: &Array3<f32>,
    inside: &Array3<bool>,
    smallest_particle_vox: Option<f64>,
) -> (Option<PhaseClasses>, Option<PolarityEvidence>) {
    let body_voxels = smallest_particle_vox.map_or(BODY_VOXELS, |r| {
        BODY_VOXELS.max(4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
    }) as u64;
    let bodies = |c: &PhaseClasses| {
        let mask = aggregate_mask(values, inside, polarity_of(c), c.half_level());
        let pieces = connected_components(&mask, Connectivity::Six);
        let mut sizes = vec![0u64; pieces.count as usize + 1];
        for &id in &pieces.ids {
            sizes[id as usize] += 1;
        }
        PolarityReading {
            bodies: sizes[1..].iter().filter(|&&n| n >= body_voxels).count(),
        }
    };
    let dark_reading = dark.as_ref().map(bodies);
    let bright_reading = bright.as_ref().map(bodies);
    let (chosen, warning) = match (&dark_reading, &bright_reading) {
        (Some(d), Some(b)) => {
            let chosen = if d.bodies >= b.bodies { dark } else { bright };
            let (more, fewer) = (d.bodies.max(b.bodies), d.bodies.min(b.bodies));
            let weak = (more as f64) < POLARITY_CLEAR_RATIO * fewer as f64;
            let warning = weak.then(|| {
                format!(
                    "the polarity is uncertain: read with darker aggregates the scan holds {} \
                     bodies, with brighter ones {}; give --modality neutron|xray \
                     (imaging.modality) or --polarity dark|bright",
                    d.bodies, b.bodies
                )
            });
            (chosen, warning)
        }
        (Some(_), None) => (dark, None),
        (None, Some(_)) => (bright, None),
        (None, None) => (None, None),
    };
    let evidence = chosen.map(|_| PolarityEvidence {
        dark: dark_reading,
        bright: bright_reading,
        warning,
    });
    (chosen, evidence)
}

/// Where `within` holds and the sample is surely mortar, by the classes fitted to
/// `values`.
fn surely_mortar<'a>(
    classes: PhaseClasses,
    values: &'a Array3<f32>,
    within: &'a Array3<bool>,
) -> impl Fn(usize, usize, usize) -> bool + Sync + 'a {
    move |z, y, x| {
        within[[z, y, x]] && classes.mortar_posterior(f64::from(values[[z, y, x]])) > 0.99
    }
}

/// Below this contrast-to-noise ratio of the raw scan, particle boundaries are
/// placed on the denoised image: at the phantoms' usual contrasts (8-12) the raw
/// scan gives unbiased volumes, at low contrast (4-5) its noise roughens them.
const RAW_BOUNDARY_MIN_CNR: f64 = 6.0;

/// Share of the inner voxels, the flattest, that the phases are fitted to.
const FLAT_FRACTION: f64 = 0.4;

/// The `fraction` of `inside` voxels where `values` has the smallest gradient
/// (central differences; the cut is found on a strided sample of voxels).
fn flattest(values: &Array3<f32>, inside: &Array3<bool>, fraction: f64) -> Array3<bool> {
    let (nz, ny, nx) = values.dim();
    let gradient2 = |z: usize, y: usize, x: usize| {
        let d = |a: f32, b: f32| 0.5 * (a - b);
        let gx = d(
            values[[z, y, (x + 1).min(nx - 1)]],
            values[[z, y, x.saturating_sub(1)]],
        );
        let gy = d(
            values[[z, (y + 1).min(ny - 1), x]],
            values[[z, y.saturating_sub(1), x]],
        );
        let gz = d(
            values[[(z + 1).min(nz - 1), y, x]],
            values[[z.saturating_sub(1), y, x]],
        );
        gx * gx + gy * gy + gz * gz
    };
    let cut = quantile_of(values.dim(), fraction, |z, y, x| {
        inside[[z, y, x]].then(|| gradient2(z, y, x))
    });
    let Some(cut) = cut else {
        return inside.clone();
    };
    Zip::indexed(inside).par_map_collect(|(z, y, x), &i| i && gradient2(z, y, x) <= cut)
}

/// Bins of the histogram the phases are fitted to: fine enough that a step of a
/// few percent of the grey range spans tens of bins.
const MIXTURE_BINS: usize = 1024;

/// Voxels of `solid` on the aggregate side of their boundary, placed by the level
/// a blurred curved boundary has. Blurring a particle of principal curvatures k1,
/// k2 (1/voxel) by a Gaussian of `blur_vox` leaves its true surface not at half
/// contrast but at about 0.5 - 0.2 blur (k1 + k2) of the way from mortar to
/// aggregate (0.44 for a sphere of five voxels' radius at 0.85 voxels of blur): a
/// half-contrast boundary shrinks convex particles and loses the small ones' volume.
/// The curvature is that of the guide's isosurface at the voxel; the level stays
/// within 0.25..0.75, and is 0.5 where the guide's gradient is too weak to say.
fn curvature_corrected_extent(
    values: &Array3<f32>,
    guide: &Array3<f32>,
    solid: &Array3<bool>,
    classes: &PhaseClasses,
    blur_vox: f64,
) -> Array3<bool> {
    let (mortar, contrast) = (
        classes.mortar.mean,
        classes.aggregate.mean - classes.mortar.mean,
    );
    // The curvature of a particle's outward normal, which points down the guide's
    // gradient for bright particles and up it for dark ones.
    let orientation = if contrast > 0.0 { -1.0 } else { 1.0 };
    let (nz, ny, nx) = guide.dim();
    Zip::indexed(values)
        .and(solid)
        .par_map_collect(|(z, y, x), &v, &s| {
            if !s {
                return false;
            }
            let f = (f64::from(v) - mortar) / contrast;
            if !(0.25..0.75).contains(&f) {
                return f >= 0.75;
            }
            let level = isophote_curvature(guide, [z, y, x], [nz, ny, nx], 0.1 * contrast.abs())
                .map_or(0.5, |k| {
                    (0.5 - 0.2 * blur_vox * orientation * k).clamp(0.25, 0.75)
                });
            f >= level
        })
}

/// The blur in voxels of the boundaries between mortar and aggregate in `values`:
/// a step of contrast C blurred by a Gaussian of sigma has a gradient of
/// C / (sigma sqrt(2 pi)) at half contrast; the median gradient over voxels within
/// a tenth of the contrast of that level gives sigma. None with too few such voxels.
fn edge_blur_vox(
    values: &Array3<f32>,
    solid: &Array3<bool>,
    classes: &PhaseClasses,
) -> Option<f64> {
    let (mortar, contrast) = (
        classes.mortar.mean,
        classes.aggregate.mean - classes.mortar.mean,
    );
    let (nz, ny, nx) = values.dim();
    let gradient = quantile_of(values.dim(), 0.5, |z, y, x| {
        let f = (f64::from(values[[z, y, x]]) - mortar) / contrast;
        if !solid[[z, y, x]] || (f - 0.5).abs() > 0.1 || z == 0 || y == 0 || x == 0 {
            return None;
        }
        if z + 1 == nz || y + 1 == ny || x + 1 == nx {
            return None;
        }
        let d = |a: f32, b: f32| 0.5 * (a - b);
        let gx = d(values[[z, y, x + 1]], values[[z, y, x - 1]]);
        let gy = d(values[[z, y + 1, x]], values[[z, y - 1, x]]);
        let gz = d(values[[z + 1, y, x]], values[[z - 1, y, x]]);
        Some((gx * gx + gy * gy + gz * gz).sqrt())
    })?;
    (gradient > 0.0)
        .then(|| contrast.abs() / ((2.0 * std::f64::consts::PI).sqrt() * f64::from(gradient)))
}

/// Divergence of the unit gradient of `g` at a voxel (the sum of the principal
/// curvatures of its isosurface, signed along the gradient), by central differences
/// with edges clamped; None where the gradient is below `min_gradient` per voxel.
pub(super) fn isophote_curvature(
    g: &Array3<f32>,
    [z, y, x]: [usize; 3],
    [nz, ny, nx]: [usize; 3],
    min_gradient: f64,
) -> Option<f64> {
    let at = |dz: i64, dy: i64, dx: i64| {
        let c = |i: usize, d: i64, n: usize| (i as i64 + d).clamp(0, n as i64 - 1) as usize;
        f64::from(g[[c(z, dz, nz), c(y, dy, ny), c(x, dx, nx)]])
    };
    let v = at(0, 0, 0);
    let (gx, gy, gz) = (
        0.5 * (at(0, 0, 1) - at(0, 0, -1)),
        0.5 * (at(0, 1, 0) - at(0, -1, 0)),
        0.5 * (at(1, 0, 0) - at(-1, 0, 0)),
    );
    let norm2 = gx * gx + gy * gy + gz * gz;
    if norm2 < min_gradient * min_gradient {
        return None;
    }
    let (gxx, gyy, gzz) = (
        at(0, 0, 1) - 2.0 * v + at(0, 0, -1),
        at(0, 1, 0) - 2.0 * v + at(0, -1, 0),
        at(1, 0, 0) - 2.0 * v + at(-1, 0, 0),
    );
    let cross = |a: [i64; 3], b: [i64; 3]| {
        let p = |s: i64, t: i64| {
            at(
                s * a[0] + t * b[0],
                s * a[1] + t * b[1],
                s * a[2] + t * b[2],
            )
        };
        0.25 * (p(1, 1) - p(1, -1) - p(-1, 1) + p(-1, -1))
    };
    let (ex, ey, ez) = ([0, 0, 1], [0, 1, 0], [1, 0, 0]);
    let (gxy, gxz, gyz) = (cross(ex, ey), cross(ex, ez), cross(ey, ez));
    let numerator = (gyy + gzz) * gx * gx + (gxx + gzz) * gy * gy + (gxx + gyy) * gz * gz
        - 2.0 * (gx * gy * gxy + gx * gz * gxz + gy * gz * gyz);
    Some(numerator / norm2.powf(1.5))
}

/// A second way for a piece to be a seed: its mean is beyond the mortar's level by
/// `z` standard errors of the mean of its voxels. A voxel of a low-contrast scan is
/// never a confident aggregate on its own, a piece of a hundred voxels is.
#[derive(Debug, Clone, Copy)]
pub(super) struct MeanSeed {
    pub mortar: f64,
    /// Deviation of the mortar's values (texture and noise).
    pub sigma: f64,
    /// Voxels per independent sample of that deviation (its correlation volume).
    pub voxels_per_sample: f64,
    pub z: f64,
}

/// Hysteresis: keeps the 6-connected pieces of `mask` that hold a voxel beyond
/// `seed_level` (a confident aggregate, or pore with [`Polarity::Dark`]) outside
/// `not_seeds`, or whose mean passes `mean_seed`; returns how many pieces were
/// dropped.
pub(super) fn keep_seeded(
    mask: &mut Array3<bool>,
    values: &Array3<f32>,
    polarity: Polarity,
    seed_level: f64,
    not_seeds: Option<&Array3<bool>>,
    mean_seed: Option<MeanSeed>,
) -> usize {
    let pieces = connected_components(mask, Connectivity::Six);
    let n = pieces.count as usize + 1;
    let mut seeded = vec![false; n];
    // Sum and count of each piece's values outside `not_seeds`.
    let mut sums = vec![(0.0f64, 0u64); n];
    Zip::indexed(&pieces.ids)
        .and(values)
        .for_each(|q, &id, &v| {
            let excluded = not_seeds.is_some_and(|n| n[q]);
            if id != 0 && !excluded {
                seeded[id as usize] |= is_aggregate(v, polarity, seed_level);
                let s = &mut sums[id as usize];
                s.0 += f64::from(v);
                s.1 += 1;
            }
        });
    if let Some(m) = mean_seed {
        for (seed, &(sum, count)) in seeded.iter_mut().zip(&sums).skip(1) {
            if count > 0 {
                let error = m.sigma / (count as f64 / m.voxels_per_sample).max(1.0).sqrt();
                let level = match polarity {
                    Polarity::Dark => m.mortar - m.z * error,
                    Polarity::Bright => m.mortar + m.z * error,
                };
                *seed |= is_aggregate((sum / count as f64) as f32, polarity, level);
            }
        }
    }
    Zip::from(mask).and(&pieces.ids).par_for_each(|m, &id| {
        if id != 0 && !seeded[id as usize] {
            *m = false;
        }
    });
    seeded[1..].iter().filter(|&&s| !s).count()
}

/// The standard normal quantile of `p` in (0, 1), by bisection of its distribution.
fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-10.0f64, 10.0f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Clears `mask` where `other` holds.
fn remove_from(mask: &mut Array3<bool>, other: &Array3<bool>) {
    Zip::from(mask).and(other).par_for_each(|m, &o| *m &= !o);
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
