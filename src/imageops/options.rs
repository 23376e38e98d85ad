//! The imaging stage's parameters (the `[imaging]` table of a job file) and the
//! choices they name: modality and polarity, threshold, denoising, phase model and
//! the sample.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::{Cylinder, SampleBox, SampleShape};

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

/// Which sample shape to fit to a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    /// The z-axis cylinder or the axis-aligned box, whichever covers the sample's
    /// footprint better.
    Auto,
    Cylinder,
    Box,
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

impl SampleSpec {
    /// Which shape to fit; None when the shape is given.
    pub fn fit_kind(&self) -> Option<ShapeKind> {
        match self {
            SampleSpec::Fit => Some(ShapeKind::Auto),
            SampleSpec::FitCylinder => Some(ShapeKind::Cylinder),
            SampleSpec::FitBox => Some(ShapeKind::Box),
            SampleSpec::Cylinder(_) | SampleSpec::Box(_) => None,
        }
    }

    /// The shape given; None when it is to be fitted.
    pub fn given(&self) -> Option<SampleShape> {
        match *self {
            SampleSpec::Cylinder(c) => Some(SampleShape::Cylinder(c)),
            SampleSpec::Box(b) => Some(SampleShape::Box(b)),
            _ => None,
        }
    }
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

/// Largest smoothing sigma in voxels: beyond it every particle the sieve keeps
/// would be smoothed away.
const MAX_SIGMA_VOX: f64 = 10.0;
/// Largest median radius in voxels: an 11^3 window, already minutes at 512^3.
const MAX_MEDIAN_RADIUS_VOX: usize = 5;

impl ImagingOptions {
    /// Every imaging option's own check, before any work.
    pub fn validate(&self) -> Result<()> {
        let sigma = |v: f64| v.is_finite() && (0.0..=MAX_SIGMA_VOX).contains(&v);
        let sigma_range = format!("a sigma in voxels from 0 to {MAX_SIGMA_VOX}");
        if let Threshold::Value(v) = self.threshold {
            Error::check_option(
                v.is_finite(),
                "imaging.threshold",
                v,
                "a grey value",
                "give the aggregate threshold in the scan's grey units, or \"auto\"",
            )?;
        }
        Error::check_option(
            sigma(self.denoise_sigma_vox),
            "imaging.denoise_sigma_vox",
            self.denoise_sigma_vox,
            &sigma_range,
            "use the default 1, or 0 for no smoothing",
        )?;
        Error::check_option(
            sigma(self.diffusion_sigma_vox),
            "imaging.diffusion_sigma_vox",
            self.diffusion_sigma_vox,
            &sigma_range,
            "use the default 1.5, more for noisier scans",
        )?;
        if let Some(v) = self.refine_sigma_vox {
            Error::check_option(
                sigma(v),
                "imaging.refine_sigma_vox",
                v,
                &sigma_range,
                "use 0 (the raw scan), a small sigma such as 0.5, or leave it unset",
            )?;
        }
        Error::check_option(
            (0.5..1.0).contains(&self.seed_confidence),
            "imaging.seed_confidence",
            self.seed_confidence,
            "a probability from 0.5 to below 1",
            "use the default 0.97, or 0.5 for no hysteresis",
        )?;
        Error::check_option(
            self.min_cnr.is_finite() && self.min_cnr >= 0.0,
            "imaging.min_cnr",
            self.min_cnr,
            "a ratio of 0 or more",
            "use the default 3",
        )?;
        Error::check_option(
            self.median_radius_vox <= MAX_MEDIAN_RADIUS_VOX,
            "imaging.median_radius_vox",
            self.median_radius_vox,
            &format!("a radius in voxels up to {MAX_MEDIAN_RADIUS_VOX}"),
            "use 0 (none), 1 or 2",
        )?;
        Error::check_option(
            self.sample_margin_mm.is_finite() && self.sample_margin_mm >= 0.0,
            "imaging.sample_margin_mm",
            self.sample_margin_mm,
            "a length of 0 or more in mm",
            "give the margin left out inside the sample's surface, e.g. 0.5",
        )?;
        self.sample.validate()
    }
}

impl SampleSpec {
    /// A given cylinder or box must be a finite solid.
    fn validate(&self) -> Result<()> {
        let finite = |v: &[f64]| v.iter().all(|c| c.is_finite());
        let ok = match self {
            SampleSpec::Cylinder(c) => {
                finite(&[c.centre[0], c.centre[1], c.radius, c.z_min, c.z_max])
                    && c.radius > 0.0
                    && c.z_min < c.z_max
            }
            SampleSpec::Box(b) => {
                finite(&b.min) && finite(&b.max) && (0..3).all(|k| b.min[k] < b.max[k])
            }
            _ => true,
        };
        Error::check_option(
            ok,
            "imaging.sample",
            self,
            "a finite cylinder (radius above 0, z_min below z_max) or box (min below max)",
            "give the sample in mm, or \"fit\" to fit it to the scan",
        )
    }
}
