//! Where a blurred boundary between mortar and aggregate is: the blur measured from
//! the edges' gradients, the half level at the gradient's ridges, and the level
//! corrected for the boundary's curvature.

use ndarray::{Array3, Zip};
use rayon::prelude::*;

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
/// `sample` holds the sample's voxels: off its surface the curvature's stencil is
/// mirrored.
pub(super) fn curvature_corrected_extent(
    values: &Array3<f32>,
    guide: &Array3<f32>,
    (solid, sample): (&Array3<bool>, &Array3<bool>),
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
            // At the sample's surface the guide's step to the air would bend the
            // isophotes: the stencil is mirrored off it there, which keeps a cut
            // face flat and the particle's curvature along it.
            let level = isophote_curvature(
                guide,
                Some(sample),
                [z, y, x],
                [nz, ny, nx],
                0.1 * contrast.abs(),
            )
            .map_or(0.5, |k| {
                (0.5 - 0.2 * blur_vox * orientation * k).clamp(0.25, 0.75)
            });
            f >= level
        })
}

/// Where the particles' boundaries were placed.
#[derive(Debug, Clone, Copy)]
pub(super) struct BoundaryFit {
    pub blur_vox: f64,
    /// The grey level halfway across a boundary.
    pub half_level: f64,
}

/// The median grey at the ridges of the gradient magnitude (Canny's edge points)
/// between mortar and aggregate, within 0.2..0.8 of the way from one to the other.
/// A blurred particle's steepest grey is at half contrast whatever its size (0.49 of
/// the way at four blur widths' radius, 0.5 beyond; its half-contrast surface, by
/// contrast, shrinks with the curvature), so this is the half level of the
/// boundaries themselves, not of the phases' means. Ridges weaker than three
/// quarters of a straight edge's are left out: noise, and grains under about two
/// blur widths' radius (sand), whose steepest grey lies off the half (0.41 of the
/// way at 0.8 of a straight edge's gradient). None with fewer than a hundred ridge
/// voxels.
pub(super) fn ridge_half_level(
    values: &Array3<f32>,
    solid: &Array3<bool>,
    classes: &PhaseClasses,
    blur_vox: f64,
) -> Option<f64> {
    let (mortar, contrast) = (
        classes.mortar.mean,
        classes.aggregate.mean - classes.mortar.mean,
    );
    let (nz, ny, nx) = values.dim();
    let interior = |z: usize, y: usize, x: usize| {
        z > 0 && y > 0 && x > 0 && z + 1 < nz && y + 1 < ny && x + 1 < nx
    };
    let gradient = |z: usize, y: usize, x: usize| {
        let d = |a: f32, b: f32| 0.5 * f64::from(a - b);
        [
            d(values[[z, y, x + 1]], values[[z, y, x - 1]]),
            d(values[[z, y + 1, x]], values[[z, y - 1, x]]),
            d(values[[z + 1, y, x]], values[[z - 1, y, x]]),
        ]
    };
    let mut magnitude = Array3::<f32>::zeros((nz, ny, nx));
    Zip::indexed(&mut magnitude).par_for_each(|(z, y, x), m| {
        if interior(z, y, x) {
            let [gx, gy, gz] = gradient(z, y, x);
            *m = (gx * gx + gy * gy + gz * gz).sqrt() as f32;
        }
    });
    let straight_edge = contrast.abs() / ((2.0 * std::f64::consts::PI).sqrt() * blur_vox);
    // The level at a ridge voxel, None elsewhere.
    let ridge_level = |(z, y, x): (usize, usize, usize)| -> Option<f64> {
        let (v, m) = (values[[z, y, x]], f64::from(magnitude[[z, y, x]]));
        if !solid[[z, y, x]] || m < 0.75 * straight_edge {
            return None;
        }
        // A ridge across the boundary: no steeper along the gradient one voxel
        // either way; its sub-voxel peak from the parabola through the three.
        let [gx, gy, gz] = gradient(z, y, x);
        let along = |t: f64| {
            let p = [
                x as f64 + t * gx / m,
                y as f64 + t * gy / m,
                z as f64 + t * gz / m,
            ];
            trilinear(&magnitude, p)
        };
        let (ahead, behind) = (along(1.0)?, along(-1.0)?);
        if m < ahead || m <= behind {
            return None;
        }
        let bend = ahead - 2.0 * m + behind;
        let peak = if bend < 0.0 {
            (0.5 * (behind - ahead) / bend).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        let level = f64::from(v) + peak * m;
        (0.2..0.8)
            .contains(&((level - mortar) / contrast))
            .then_some(level)
    };
    // Only the ridge voxels' levels are kept: an option per voxel would be 16 B.
    let mut levels: Vec<f64> = (0..nz)
        .into_par_iter()
        .flat_map_iter(|z| {
            (0..ny)
                .flat_map(move |y| (0..nx).map(move |x| (z, y, x)))
                .filter_map(ridge_level)
        })
        .collect();
    if levels.len() < 100 {
        return None;
    }
    let middle = levels.len() / 2;
    let (_, median, _) = levels.select_nth_unstable_by(middle, f64::total_cmp);
    Some(*median)
}

/// `values` at the point `(x, y, z)` (voxel units), trilinear; None outside.
fn trilinear(values: &Array3<f32>, [x, y, z]: [f64; 3]) -> Option<f64> {
    let (nz, ny, nx) = values.dim();
    if x < 0.0 || y < 0.0 || z < 0.0 {
        return None;
    }
    let (x0, y0, z0) = (x as usize, y as usize, z as usize);
    if x0 + 1 >= nx || y0 + 1 >= ny || z0 + 1 >= nz {
        return None;
    }
    let (fx, fy, fz) = (x - x0 as f64, y - y0 as f64, z - z0 as f64);
    let mut sum = 0.0;
    for (dz, wz) in [(0, 1.0 - fz), (1, fz)] {
        for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
            for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
                sum += wz * wy * wx * f64::from(values[[z0 + dz, y0 + dy, x0 + dx]]);
            }
        }
    }
    Some(sum)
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
/// With `within`, a neighbour outside it is replaced by its mirror image across
/// the voxel along each axis that leads out (a zero normal derivative there); None
/// where the mirror image is outside too.
pub(super) fn isophote_curvature(
    g: &Array3<f32>,
    within: Option<&Array3<bool>>,
    [z, y, x]: [usize; 3],
    [nz, ny, nx]: [usize; 3],
    min_gradient: f64,
) -> Option<f64> {
    let c = |i: usize, d: i64, n: usize| (i as i64 + d).clamp(0, n as i64 - 1) as usize;
    let index = |[dz, dy, dx]: [i64; 3]| [c(z, dz, nz), c(y, dy, ny), c(x, dx, nx)];
    let inside = |d: [i64; 3]| within.is_none_or(|m| m[index(d)]);
    // Per axis (z, y, x): whether the step -1 and +1 along it leaves `within`.
    let leaves = |axis: usize, step: i64| {
        let mut d = [0; 3];
        d[axis] = step;
        !inside(d)
    };
    let out = [0, 1, 2].map(|a| [leaves(a, -1), leaves(a, 1)]);
    let bounded = std::cell::Cell::new(true);
    let at = |d: [i64; 3]| {
        let mut m = d;
        for (a, o) in m.iter_mut().enumerate() {
            if (*o == -1 && out[a][0]) || (*o == 1 && out[a][1]) {
                *o = -*o;
            }
        }
        if !inside(m) {
            bounded.set(false);
        }
        f64::from(g[index(m)])
    };
    let at = |dz: i64, dy: i64, dx: i64| at([dz, dy, dx]);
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
    bounded.get().then(|| numerator / norm2.powf(1.5))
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
    /// Whether each voxel is inside the sample.
    fn sample_voxels(&self, grid: &Grid) -> Array3<bool> {
        Zip::indexed(self.solid)
            .par_map_collect(|(z, y, x), _| self.sample.contains(grid.world([z, y, x])))
    }

    /// The extent mask (see [`ImagingOptions::refine_sigma_vox`]) and the boundary
    /// it was placed at, when measured.
    pub fn extent(
        &self,
        sigma: f64,
        mixture: Option<PhaseClasses>,
        on_denoised: bool,
        (threshold, polarity): (f64, Polarity),
        grid: &Grid,
    ) -> (Array3<bool>, Option<BoundaryFit>) {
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
            let blur_vox = edge_blur_vox(source, self.solid, &c)?;
            // The mixture's means are those of whole phases, which the blur between
            // close grains and the sub-sieve sand drags towards each other (unevenly);
            // the boundaries' own half level is measured where they are.
            let half_level = ridge_half_level(source, self.solid, &c, blur_vox)
                .unwrap_or_else(|| c.half_level());
            let c = c.centred_on(half_level);
            Some((
                curvature_corrected_extent(
                    source,
                    self.guide,
                    (self.solid, &self.sample_voxels(grid)),
                    &c,
                    blur_vox,
                ),
                BoundaryFit {
                    blur_vox,
                    half_level,
                },
            ))
        });
        if let Some((extent, fit)) = mixture_extent {
            (extent, Some(fit))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imageops::classes::GreyClass;

    fn class(mean: f64) -> GreyClass {
        GreyClass {
            mean,
            sigma: 0.05,
            weight: 0.5,
        }
    }

    /// A bright ball of radius 6 cut through its centre by the sample's face (air,
    /// 0, below it): at the ball's edge on the face the step to the air would take
    /// the curvature; mirrored off the face (the ball is symmetric about it), it is
    /// the whole ball's.
    #[test]
    fn a_cut_face_keeps_the_particles_curvature() {
        let n = 32;
        let face = 16;
        let ball = |z: usize, y: usize, x: usize| {
            let d =
                ((z as f64 - 16.0).powi(2) + (y as f64 - 16.0).powi(2) + (x as f64 - 16.0).powi(2))
                    .sqrt();
            0.5 * (1.0 - ((d - 6.0) / 1.2).tanh())
        };
        let guide = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            if z < face {
                0.0
            } else {
                0.2 + ball(z, y, x) as f32
            }
        });
        let whole = Array3::from_shape_fn((n, n, n), |(z, y, x)| 0.2 + ball(z, y, x) as f32);
        let within = Array3::from_shape_fn((n, n, n), |(z, _, _)| z >= face);
        let at = [face, 16, 22];
        let own = isophote_curvature(&whole, None, at, [n; 3], 0.01).unwrap();
        assert!(own < -0.25, "a convex bright ball: {own}");
        let mirrored = isophote_curvature(&guide, Some(&within), at, [n; 3], 0.01).unwrap();
        assert!((mirrored - own).abs() < 1e-6, "{mirrored} against {own}");
        let stepped = isophote_curvature(&guide, None, at, [n; 3], 0.01).unwrap();
        assert!((stepped - own).abs() > 0.1, "{stepped} against {own}");
        // A voxel with the air on both sides along an axis has no curvature.
        let sliver = Array3::from_shape_fn((n, n, n), |(z, _, _)| z == face);
        assert_eq!(
            isophote_curvature(&guide, Some(&sliver), at, [n; 3], 0.01),
            None
        );
    }

    /// Dark balls of radius 3, 5 and 8 voxels in a mortar of grey 1, blurred by
    /// 1.5 voxels: the steepest grey is at half contrast, 0.5 within 0.03, although
    /// the phases' means handed in (mortar dragged to 0.8) put the half at 0.4, and
    /// the half-contrast surface of the smallest ball is a voxel inside it.
    #[test]
    fn the_half_level_is_found_at_the_boundaries_whatever_their_curvature() {
        let n = 64;
        let balls = [
            ([16.0, 16.0, 16.0], 3.0),
            ([40.0, 20.0, 30.0], 5.0),
            ([30.0, 44.0, 40.0], 8.0),
        ];
        let mut values = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let inside = balls.iter().any(|&(c, r): &([f64; 3], f64)| {
                let d2 = (z as f64 - c[0]).powi(2)
                    + (y as f64 - c[1]).powi(2)
                    + (x as f64 - c[2]).powi(2);
                d2 <= r * r
            });
            if inside {
                0.0_f32
            } else {
                1.0
            }
        });
        blur_in_place(&mut values, [1.5; 3]);
        let solid = Array3::from_elem((n, n, n), true);
        let classes = PhaseClasses {
            pores: class(-1.0),
            mortar: class(0.8),
            aggregate: class(0.0),
        };
        let level = ridge_half_level(&values, &solid, &classes, 1.5).expect("ridges");
        assert!((level - 0.5).abs() < 0.03, "{level}");
        assert!((classes.centred_on(level).half_level() - level).abs() < 1e-12);
    }
}
