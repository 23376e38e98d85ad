//! Where a blurred boundary between mortar and aggregate is: the blur measured from
//! the edges' gradients, and the level corrected for the boundary's curvature.

use ndarray::{Array3, Zip};

use super::classes::PhaseClasses;
use super::diffusion::quantile_of;
use super::filter::gaussian_blur_within;
use super::hysteresis::aggregate_mask;
use super::options::Polarity;
use crate::model::{Grid, SampleShape};
use crate::shared::gaussian::blur_in_place;

/// Voxels of `solid` on the aggregate side of their boundary, placed by the level
/// a blurred curved boundary has. Blurring a particle of principal curvatures k1,
/// k2 (1/voxel) by a Gaussian of `blur_vox` leaves its true surface not at half
/// contrast but at about 0.5 - 0.2 blur (k1 + k2) of the way from mortar to
/// aggregate (0.44 for a sphere of five voxels' radius at 0.85 voxels of blur): a
/// half-contrast boundary shrinks convex particles and loses the small ones' volume.
/// The curvature is that of the guide's isosurface at the voxel; the level stays
/// within 0.25..0.75, and is 0.5 where the guide's gradient is too weak to say.
pub(super) fn curvature_corrected_extent(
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
pub(super) fn edge_blur_vox(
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
/// The images a particle extent can be placed on.
pub(super) struct ExtentSource<'a> {
    /// The flattened scan.
    pub flat: &'a Array3<f32>,
    pub denoised: Option<&'a Array3<f32>>,
    /// The Gaussian guide, whose isophotes give the boundaries' curvature.
    pub guide: &'a Array3<f32>,
    pub solid: &'a Array3<bool>,
    pub sample: &'a SampleShape,
    pub air_level: f64,
    pub flatten: bool,
}

impl ExtentSource<'_> {
    /// The extent mask (see [`ImagingOptions::refine_sigma_vox`]) and the boundary
    /// blur it was placed with, when measured.
    pub fn extent(
        &self,
        sigma: f64,
        mixture: Option<PhaseClasses>,
        on_denoised: bool,
        (threshold, polarity): (f64, Polarity),
        grid: &Grid,
    ) -> (Array3<bool>, Option<f64>) {
        // With the mixture, boundaries are placed on the raw scan when its noise
        // allows, else on the edge-preserving denoised image (which loses some volume
        // of small particles: 7 % at four voxels' radius), at a level corrected for
        // the shrinkage the blur gives curved particles.
        let mixture_extent = mixture.filter(|_| sigma == 0.0).and_then(|c| {
            let source = if on_denoised {
                self.denoised?
            } else {
                self.flat
            };
            let blur = edge_blur_vox(source, self.solid, &c)?;
            Some((
                curvature_corrected_extent(source, self.guide, self.solid, &c, blur),
                blur,
            ))
        });
        if let Some((extent, blur)) = mixture_extent {
            (extent, Some(blur))
        } else if sigma > 0.0 {
            let smoothed = if self.flatten {
                let air = self.air_level as f32;
                gaussian_blur_within(self.flat.clone(), grid, self.sample, [sigma; 3], air)
            } else {
                let mut v = self.flat.clone();
                blur_in_place(&mut v, [sigma; 3]);
                v
            };
            (
                aggregate_mask(&smoothed, self.solid, polarity, threshold),
                None,
            )
        } else {
            (
                aggregate_mask(self.flat, self.solid, polarity, threshold),
                None,
            )
        }
    }
}
