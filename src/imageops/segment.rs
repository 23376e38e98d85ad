//! The imaging stage: from a grey scan to the phase masks the labelling needs.
//!
//! Air is found first (three-class Otsu on the whole volume; none where the sample
//! fills the view, see [`super::locate`]), then the sample (a
//! fitted cylinder or box, or the one given, less any container wall), then the
//! grey values are flattened (cupping and the blurred rim) and denoised inside the
//! sample (guided diffusion, its edge scale from the noise in the mortar), and the
//! phases are fitted there (pores, mortar, aggregates: a mixture of the flattest
//! voxels; polarity: the less populous solid phase). The denoised mask, grown from
//! confident seeds, says which particles exist; a sharper one, at a level corrected
//! for curvature, says how far each extends.

use std::borrow::Cow;

use ndarray::{Array3, Zip};
use serde::Serialize;

use super::boundary::{edge_blur_vox, BoundaryFit, ExtentSource};
use super::classes::PhaseClasses;
use super::contrast::check_phase_contrast;
use super::filter::{gaussian_blur_within, median_filter};
use super::flatten::{apply_flattening, measure_flattening, Flattening};
use super::hysteresis::{aggregate_mask, remove_from, Seeding};
use super::locate::{locate_sample, Located};
use super::options::{ImagingOptions, Modality, PhaseModel, Polarity, Threshold};
use super::phases::{
    fit_phases_and_denoise, flattest, noise_report, NoiseReport, PhaseInputs, Phases, FLAT_FRACTION,
};
use super::polarity::{polarity_of, PolarityEvidence};
use super::pores::{near, pore_mask, PORE_GROWTH_VOX};
use super::sample::SampleFit;
use super::threshold::otsu;
use crate::error::{Error, Result};
use crate::model::{zone, Grid, PhaseMasks, SampleShape, Volume};
use crate::shared::gaussian::blur_in_place;
use crate::shared::histogram::{histogram, Histogram};

/// What the imaging stage decided, for the reports.
#[derive(Debug, Clone, Serialize)]
pub struct ImagingReport {
    /// None: no air in view (the sample fills it), every voxel is the sample's.
    pub air_threshold: Option<f64>,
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
    /// The grey level halfway across those boundaries, measured at their steepest
    /// (see [`super::boundary::ridge_half_level`]); None when not measured.
    pub boundary_level: Option<f64>,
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
    let (guide_sigma, diffusion_sigma) = capped_smoothing(options, smallest_particle_vox);
    let given_polarity = options
        .polarity
        .or(options.modality.map(Modality::polarity));
    let grid = scan.grid;
    // Intermediate volumes are dropped as soon as they are used: peak memory matters
    // at 512^3 and beyond.
    let median = (options.median_radius_vox > 0)
        .then(|| median_filter(&scan.data, options.median_radius_vox));
    let filtered = median.as_ref().unwrap_or(&scan.data);
    let located = locate_sample(filtered, &grid, options, find_pores)?;
    let allowed = located.options_for(options);
    let options: &ImagingOptions = &allowed;
    let (flattening, flat, smooth) =
        flatten_and_guide(scan, median, &located, options, guide_sigma);
    let zones = sample_zones(&smooth, &grid, &located, &flattening, options.flatten)?;
    let inner = zones.mapv(|z| z == zone::INNER);
    let (
        Phases {
            denoised,
            classes,
            polarity_evidence,
        },
        noise,
        smoothing_of_values,
    ) = phases_and_noise(
        (&flat, &smooth, &inner, &zones),
        located.pore_anchor(),
        options,
        given_polarity,
        (guide_sigma, diffusion_sigma),
        smallest_particle_vox,
    )?;
    let values = denoised.as_ref().unwrap_or(&smooth);
    let solid = Zip::from(values)
        .and(&inner)
        .par_map_collect(|&v, &i| i && f64::from(v) > located.air_threshold);
    drop(inner);
    let hist = histogram(values, Some(&solid), 256);
    // The mixture decides unless the threshold is given.
    let mixture = classes.filter(|_| options.threshold == Threshold::Auto);
    let (aggregate_threshold, polarity, polarity_inferred) = decide_threshold(
        mixture,
        classes.as_ref(),
        values,
        &solid,
        &hist,
        options.threshold,
        given_polarity,
    );
    let seeding = seeding_of(mixture, options, polarity, smoothing_of_values);
    let PhaseMaskParts {
        pores,
        particle,
        unseeded_regions,
    } = particle_and_pore_masks(
        ParticleInputs {
            values,
            guide: &smooth,
            solid: &solid,
            zones: &zones,
            air_level: located.air_level,
        },
        find_pores.then_some(classes.as_ref()),
        (aggregate_threshold, polarity),
        seeding,
    )?;
    let source = ExtentSource {
        flat: &flat,
        denoised: denoised.as_ref(),
        guide: &smooth,
        solid: &solid,
        sample: &located.sample,
        air_level: located.air_level,
        flatten: options.flatten,
    };
    let (fine, on_denoised, boundary) = particle_extent(
        &source,
        options,
        mixture,
        noise.as_ref(),
        (aggregate_threshold, polarity),
        pores.as_ref(),
        &grid,
    );
    Ok(Segmented {
        masks: PhaseMasks {
            grid,
            zone: zones,
            particles: particle,
            extent: fine,
            pores,
        },
        report: ImagingReport {
            air_threshold: located.reported_air_threshold(),
            aggregate_threshold,
            polarity,
            polarity_inferred,
            polarity_evidence: polarity_evidence.filter(|_| polarity_inferred),
            sample: located.sample,
            sample_fit: located.sample_fit,
            flattening,
            classes,
            noise,
            unseeded_regions,
            boundaries_on_denoised: on_denoised,
            boundary_blur_vox: boundary.map(|b| b.blur_vox),
            boundary_level: boundary.map(|b| b.half_level),
        },
        sample_histogram: hist,
    })
}

/// The phases fitted (and the scan denoised) on the flattest voxels inside them,
/// the noise before and after denoising, and the smoothing the values had (the
/// guide's sigma, or the diffusion's where it denoised). Fitted phases that are one
/// within the noise are refused, unless the threshold is given.
fn phases_and_noise(
    (flat, smooth, inner, zones): (&Array3<f32>, &Array3<f32>, &Array3<bool>, &Array3<u8>),
    air_level: Option<f64>,
    options: &ImagingOptions,
    given_polarity: Option<Polarity>,
    (guide_sigma, diffusion_sigma): (f64, f64),
    smallest_particle_vox: Option<f64>,
) -> Result<(Phases, Option<NoiseReport>, f64)> {
    // The phases are fitted to the voxels inside them: the flattest of the guide,
    // where no boundary blurs two phases together.
    let flat_inner =
        (options.phases == PhaseModel::Mixture).then(|| flattest(smooth, inner, FLAT_FRACTION));
    let phases = fit_phases_and_denoise(
        PhaseInputs {
            flat,
            guide: smooth,
            inner,
            flat_inner: flat_inner.as_ref(),
            zones,
            air_level,
        },
        given_polarity,
        options.denoise,
        diffusion_sigma,
        smallest_particle_vox,
    );
    let values = phases.denoised.as_ref().unwrap_or(smooth);
    // The values' correlation volume follows the smoothing they had.
    let smoothing_of_values = if phases.denoised.is_some() {
        diffusion_sigma.max(guide_sigma)
    } else {
        guide_sigma
    };
    // Noise before and after denoising, over the same voxels (the surest mortar by
    // the final phases): so the two are comparable and denoising cannot seem to add
    // noise by measuring it elsewhere.
    let noise = phases.classes.as_ref().and_then(|c| {
        let within = flat_inner.as_ref().unwrap_or(inner);
        noise_report(c, flat, values, within, options.min_cnr, diffusion_sigma)
    });
    if let Some(c) = phases.classes.as_ref() {
        if options.threshold == Threshold::Auto {
            check_phase_contrast(c, noise.as_ref())?;
        }
    }
    Ok((phases, noise, smoothing_of_values))
}

/// The guide's and the diffusion's sigma in voxels, capped by the smallest
/// particle's radius (see [`segment`]).
fn capped_smoothing(options: &ImagingOptions, smallest_particle_vox: Option<f64>) -> (f64, f64) {
    let cap = |sigma: f64, share: f64| {
        smallest_particle_vox
            .filter(|r| r.is_finite() && *r > 0.0)
            .map_or(sigma, |r| sigma.min(share * r))
    };
    (
        cap(options.denoise_sigma_vox, 0.2),
        cap(options.diffusion_sigma_vox, 1.0 / 3.0),
    )
}

/// How confident seeds are found, when the mixture decides and seeds are asked for.
fn seeding_of(
    mixture: Option<PhaseClasses>,
    options: &ImagingOptions,
    polarity: Polarity,
    smoothing: f64,
) -> Option<Seeding> {
    mixture
        .filter(|_| options.seed_confidence > 0.5)
        .map(|c| Seeding {
            classes: c,
            confidence: options.seed_confidence.min(0.999_999),
            smoothing,
            polarity,
        })
}

/// The particles' extent (see [`ImagingOptions::refine_sigma_vox`]) with the pores
/// left out, whether it was placed on the denoised image, and the boundary blur
/// measured there. The denoised image decides which particles exist and where they
/// touch; a less smoothed one decides their extent (smoothing shrinks curved bodies).
fn particle_extent(
    source: &ExtentSource<'_>,
    options: &ImagingOptions,
    mixture: Option<PhaseClasses>,
    noise: Option<&NoiseReport>,
    threshold: (f64, Polarity),
    pores: Option<&Array3<bool>>,
    grid: &Grid,
) -> (Option<Array3<bool>>, bool, Option<BoundaryFit>) {
    let on_denoised = mixture.is_some()
        && options.refine_sigma_vox == Some(0.0)
        && source.denoised.is_some()
        && noise.is_some_and(|n| n.cnr_raw < RAW_BOUNDARY_MIN_CNR);
    let Some(sigma) = options.refine_sigma_vox else {
        return (None, on_denoised, None);
    };
    let (mut extent, blur) = source.extent(sigma, mixture, on_denoised, threshold, grid);
    if let Some(p) = pores {
        remove_from(&mut extent, p);
    }
    (Some(extent), on_denoised, blur)
}

/// Below this contrast-to-noise ratio of the raw scan, particle boundaries are
/// placed on the denoised image: at the phantoms' usual contrasts (8-12) the raw
/// scan gives unbiased volumes, at low contrast (4-5) its noise roughens them.
const RAW_BOUNDARY_MIN_CNR: f64 = 6.0;

/// One byte per voxel for where it is: outside, rim, or inside the rim. The rim's
/// voxels (the outermost, mixed with air, where the flat-field gain is below
/// [`RIM_GAIN`]; [`RIM_VOXELS`] deep without flattening, none where the sample fills
/// the view) say little and take the labels of their inner neighbours.
fn sample_zones(
    smooth: &Array3<f32>,
    grid: &Grid,
    located: &Located,
    flattening: &Flattening,
    flatten: bool,
) -> Result<Array3<u8>> {
    let sample = &located.sample;
    let rim_vox = located.rim_vox(RIM_VOXELS);
    let geometric_inner = sample.shrunk(rim_vox * grid.spacing[0], rim_vox * grid.spacing[2]);
    let Some(geometric_inner) = geometric_inner else {
        return Err(Error::stage(
            "sample mask",
            "the fitted sample is only a few voxels across",
            "check the scan and its contrast",
        ));
    };
    // One byte per voxel for where it is: outside, rim, or inside the rim.
    let zones = Zip::indexed(smooth).par_map_collect(|(z, y, x), _| {
        let p = grid.world([z, y, x]);
        let inner = if flatten {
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
    Ok(zones)
}

/// The aggregate threshold and the polarity: the mixture's half level and its
/// polarity, else the threshold given or Otsu's; then the polarity is the given one,
/// the fitted phases', or the minority's side. The last value: it was inferred.
fn decide_threshold(
    mixture: Option<PhaseClasses>,
    classes: Option<&PhaseClasses>,
    values: &Array3<f32>,
    solid: &Array3<bool>,
    hist: &Histogram,
    threshold: Threshold,
    given_polarity: Option<Polarity>,
) -> (f64, Polarity, bool) {
    match mixture {
        Some(c) => (c.half_level(), polarity_of(&c), given_polarity.is_none()),
        None => {
            let t = match threshold {
                Threshold::Auto => otsu(hist),
                Threshold::Value(v) => v,
            };
            let below = Zip::from(values)
                .and(solid)
                .fold(0u64, |n, &v, &s| n + u64::from(s && f64::from(v) < t));
            let total = solid.iter().filter(|&&s| s).count() as u64;
            // With a given threshold the fitted phases still tell the polarity;
            // without them, the aggregates are the minority.
            let fitted = classes.map(polarity_of);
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
    }
}

/// The flattening measured on the (median-filtered) scan, the flattened scan (set
/// to air outside when flattening; the scan itself is freed here when given owned)
/// and the Gaussian guide of `guide_sigma`: the denoised image itself, or the
/// diffusion's guide, averaging sample voxels only when flattening.
fn flatten_and_guide(
    scan: Cow<'_, Volume<f32>>,
    median: Option<Array3<f32>>,
    located: &Located,
    options: &ImagingOptions,
    guide_sigma: f64,
) -> (Flattening, Array3<f32>, Array3<f32>) {
    let (sample, air_level) = (&located.sample, located.air_level);
    let grid = scan.grid;
    let filtered = median.as_ref().unwrap_or(&scan.data);
    let flattening = if options.flatten {
        measure_flattening(filtered, &grid, sample, air_level)
    } else {
        Flattening::none(*sample, &grid)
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
            gaussian_blur_within(flat.clone(), &grid, sample, [sigma; 3], air_level as f32)
        }
        (true, false) => {
            let mut v = flat.clone();
            blur_in_place(&mut v, [sigma; 3]);
            v
        }
    };
    (flattening, flat, smooth)
}

/// The images the particle and pore masks are made from.
struct ParticleInputs<'a> {
    /// The denoised values.
    values: &'a Array3<f32>,
    guide: &'a Array3<f32>,
    /// Inside the rim and above the air threshold.
    solid: &'a Array3<bool>,
    zones: &'a Array3<u8>,
    air_level: f64,
}

/// The masks that say which particles exist, and where the pores are.
struct PhaseMaskParts {
    pores: Option<Array3<bool>>,
    particle: Array3<bool>,
    unseeded_regions: usize,
}

/// The pores (when `pore_classes` is given: the phases they are found with, an
/// error when none were fitted) and the particle mask at the threshold, less the
/// pores and, with `seeding`, the pieces no confident seed holds.
fn particle_and_pore_masks(
    inputs: ParticleInputs,
    pore_classes: Option<Option<&PhaseClasses>>,
    (aggregate_threshold, polarity): (f64, Polarity),
    seeding: Option<Seeding>,
) -> Result<PhaseMaskParts> {
    let ParticleInputs {
        values,
        guide,
        solid,
        zones,
        air_level,
    } = inputs;
    let pores = if let Some(classes) = pore_classes {
        let c = classes.ok_or_else(|| {
            Error::stage(
                "pores",
                "the grey values inside the sample could not be fitted as pores, mortar and aggregates",
                "mesh the pores as matrix (`--pores matrix`), or check the scan's contrast",
            )
        })?;
        let blur = edge_blur_vox(values, solid, c);
        Some(pore_mask(values, guide, zones, c, air_level, blur))
    } else {
        None
    };
    let mut particle = aggregate_mask(values, solid, polarity, aggregate_threshold);
    // A pore's blurred rim passes through the aggregates' grey level in neutron
    // contrast: it is neither aggregate nor a seed of one.
    let near_pores = pores.as_ref().map(|p| {
        remove_from(&mut particle, p);
        near(p, PORE_GROWTH_VOX)
    });
    let unseeded_regions = seeding.map_or(0, |seeds| {
        seeds.keep_seeded(&mut particle, values, near_pores.as_ref())
    });
    drop(near_pores);
    Ok(PhaseMaskParts {
        pores,
        particle,
        unseeded_regions,
    })
}
