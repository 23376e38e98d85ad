//! The phases inside the sample and the noise: a mixture fitted to the flattest
//! voxels, the polarity, the edge-preserving diffusion whose edge scale comes from
//! the noise in the mortar, and the noise and contrast before and after it.

use ndarray::{Array3, Zip};
use serde::Serialize;

use super::classes::{fit_phases_from, PhaseClasses};
use super::diffusion::{
    anisotropic_diffusion, diffusion_steps, quantile_of, robust_sigma, robust_step_sigma,
};
use super::options::{Denoise, Polarity};
use super::polarity::{infer_polarity, PolarityEvidence};
use crate::shared::histogram::histogram;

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

/// Where `within` holds and the sample is surely mortar, by the classes fitted to
/// `values`.
pub(super) fn surely_mortar<'a>(
    classes: PhaseClasses,
    values: &'a Array3<f32>,
    within: &'a Array3<bool>,
) -> impl Fn(usize, usize, usize) -> bool + Sync + 'a {
    move |z, y, x| {
        within[[z, y, x]] && classes.mortar_posterior(f64::from(values[[z, y, x]])) > 0.99
    }
}

/// Share of the inner voxels, the flattest, that the phases are fitted to.
pub(super) const FLAT_FRACTION: f64 = 0.4;

/// The `fraction` of `inside` voxels where `values` has the smallest gradient
/// (central differences; the cut is found on a strided sample of voxels).
pub(super) fn flattest(values: &Array3<f32>, inside: &Array3<bool>, fraction: f64) -> Array3<bool> {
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
pub(super) const MIXTURE_BINS: usize = 1024;

/// Noise in the surest mortar (by the final phases `c`, within `within`) before
/// and after denoising, over the same voxels: so the two are comparable and
/// denoising cannot seem to add noise by measuring it elsewhere.
pub(super) fn noise_report(
    c: &PhaseClasses,
    flat: &Array3<f32>,
    values: &Array3<f32>,
    within: &Array3<bool>,
    min_cnr: f64,
    diffusion_sigma: f64,
) -> Option<NoiseReport> {
    let raw = robust_sigma(flat, surely_mortar(*c, values, within))?;
    let denoised_sigma = robust_sigma(values, surely_mortar(*c, values, within))?;
    let step = (c.aggregate.mean - c.mortar.mean).abs();
    let (cnr_raw, cnr_denoised) = (step / raw.max(1e-12), step / denoised_sigma.max(1e-12));
    let warning = (cnr_denoised < min_cnr).then(|| {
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
}

/// The images and masks the phases are fitted on.
pub(super) struct PhaseInputs<'a> {
    /// The flattened scan, which the diffusion denoises.
    pub flat: &'a Array3<f32>,
    /// The Gaussian guide.
    pub guide: &'a Array3<f32>,
    /// Inside the sample's rim.
    pub inner: &'a Array3<bool>,
    /// Of those, the flattest voxels (None: no mixture model).
    pub flat_inner: Option<&'a Array3<bool>>,
    pub zones: &'a Array3<u8>,
    /// None: no air in view, so no pore phase is fitted.
    pub air_level: Option<f64>,
}

/// What the phase fit gives.
pub(super) struct Phases {
    /// The diffused values (None with Gaussian denoising, or no edge scale).
    pub denoised: Option<Array3<f32>>,
    pub classes: Option<PhaseClasses>,
    pub polarity_evidence: Option<PolarityEvidence>,
}

/// The phases fitted to the flattest inner voxels of the guide, the polarity (given,
/// or the reading whose aggregates are separate bodies), the diffusion with its edge
/// scale from the noise in the mortar, and the phases refitted on the diffused
/// values.
pub(super) fn fit_phases_and_denoise(
    inputs: PhaseInputs,
    given_polarity: Option<Polarity>,
    denoise: Denoise,
    diffusion_sigma: f64,
    smallest_particle_vox: Option<f64>,
) -> Phases {
    let PhaseInputs {
        flat,
        guide: smooth,
        inner,
        flat_inner,
        zones,
        air_level,
    } = inputs;
    let phase_fit_from = |values: &Array3<f32>, brighter: Option<bool>, start: Option<f64>| {
        flat_inner.and_then(|m| {
            fit_phases_from(
                &histogram(values, Some(m), MIXTURE_BINS),
                air_level,
                brighter,
                start,
            )
        })
    };
    let phase_fit =
        |values: &Array3<f32>, brighter: Option<bool>| phase_fit_from(values, brighter, None);
    // The noise is measured in the flattest mortar, away from boundaries.
    let mortar_where =
        |c: &PhaseClasses, values| surely_mortar(*c, values, flat_inner.unwrap_or(inner));
    // The polarity: given, or the reading of the guide's phases whose aggregates are
    // separate bodies.
    let (guide_classes, polarity_evidence) = match given_polarity {
        Some(p) => (phase_fit(smooth, Some(p == Polarity::Bright)), None),
        None => {
            let readings = [false, true].map(|bright| phase_fit(smooth, Some(bright)));
            infer_polarity(readings, smooth, inner, smallest_particle_vox)
        }
    };
    let denoised = match denoise {
        Denoise::Gaussian => None,
        Denoise::Diffusion => {
            // The edge scale: three deviations of the guide's voxel-to-voxel steps in
            // the mortar, so that noise diffuses and boundaries do not. Without a fit,
            // the guide's steps everywhere inside.
            let steps = match &guide_classes {
                Some(c) => robust_step_sigma(smooth, mortar_where(c, smooth)),
                None => robust_step_sigma(smooth, |z, y, x| inner[[z, y, x]]),
            };
            steps.filter(|s| *s > 0.0).map(|s| {
                anisotropic_diffusion(
                    flat.clone(),
                    smooth,
                    zones,
                    (3.0 * s) as f32,
                    diffusion_steps(diffusion_sigma),
                )
            })
        }
    };
    let classes = match (&denoised, guide_classes) {
        // Refitted where the first fit's start rule finds them; where that splits
        // the narrower mortar peak of the denoised values instead (a sparse
        // aggregate phase is smaller than its tail), from the guide's aggregates.
        (Some(d), Some(g)) => {
            let brighter = Some(g.aggregate_brighter());
            phase_fit(d, brighter)
                .filter(|c| c.is_bimodal() || !g.is_bimodal())
                .or_else(|| phase_fit_from(d, brighter, Some(g.aggregate.mean)))
                .or(Some(g))
        }
        (_, c) => c,
    };
    Phases {
        denoised,
        classes,
        polarity_evidence,
    }
}
