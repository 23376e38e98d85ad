//! Flat-field correction inside the sample: cupping (beam hardening makes the
//! centre of a sample darker) and the partial-volume rim where the sample's surface
//! is blurred with the air. Both are gains on the attenuation above air, measured
//! from the scan's own mean profiles, so one threshold fits the whole sample.

use ndarray::{Array3, Axis, Zip};
use rayon::prelude::*;
use serde::Serialize;

use crate::model::{Grid, SampleShape};

/// Depth below a surface, in voxels, beyond which the rim gain is taken as 1, at
/// most: a real x-ray scan's rim darkens over six voxels. At most a fifth of the
/// sample's half width, which leaves the cupping fit the rest.
const BAND_VOX: f64 = 8.0;
const BAND_SHARE: f64 = 0.2;
/// Rim gains above this are noise or composition, not blur: taken as 1.
const FLAT_ENOUGH: f64 = 0.98;
/// The smallest gain applied: a voxel centre barely inside the sample.
const MIN_GAIN: f64 = 0.2;
/// Lateral depth bins per voxel: the blurred edge changes fast within a voxel, and
/// voxel centres lie at every depth below a curved surface.
const LATERAL_BINS_PER_VOX: f64 = 5.0;

/// The gains measured on one scan; `apply` corrects a value at a position.
#[derive(Debug, Clone, Serialize)]
pub struct Flattening {
    /// Grey value of air: the level gains are relative to.
    pub air: f64,
    /// Cupping: the level is `a + b r^2` (r from the sample axis in mm), normalised
    /// to 1 on average over the sample.
    pub cupping: [f64; 2],
    /// Level at the axis relative to the level at the lateral surface, in percent
    /// (negative: darker centre, the usual cupping).
    pub cupping_percent: f64,
    /// Gains per fifth of a voxel of depth below the lateral surface, outermost
    /// first (interpolated between bin centres).
    pub lateral: Vec<f64>,
    /// Gains per voxel of depth above the bottom and below the top.
    pub bottom: Vec<f64>,
    pub top: Vec<f64>,
    #[serde(skip)]
    shape: SampleShape,
    #[serde(skip)]
    spacing: [f64; 3],
}

impl Flattening {
    /// No correction.
    pub fn none(shape: SampleShape, grid: &Grid) -> Flattening {
        Flattening {
            air: 0.0,
            cupping: [1.0, 0.0],
            cupping_percent: 0.0,
            lateral: Vec::new(),
            bottom: Vec::new(),
            top: Vec::new(),
            shape,
            spacing: grid.spacing,
        }
    }

    /// The rim gain at a world point: how much of the sample's attenuation the
    /// blurred surface leaves there (1 away from the surface).
    pub fn rim_gain(&self, p: [f64; 3]) -> f64 {
        let at = |gains: &[f64], bin: usize| gains.get(bin).copied().unwrap_or(1.0);
        let (lo, hi) = self.shape.z_range();
        // Linear between bin centres, extrapolated half way over the outermost half
        // bin (the edge profile flattens towards the surface).
        let t =
            (LATERAL_BINS_PER_VOX * self.shape.lateral_depth(p) / self.spacing[0] - 0.5).max(-0.25);
        let b = t.max(0.0) as usize;
        let f = t - b as f64;
        let lateral = ((1.0 - f) * at(&self.lateral, b) + f * at(&self.lateral, b + 1)).min(1.0);
        let axial = |depth: f64| (depth / self.spacing[2]).max(0.0) as usize;
        lateral * at(&self.bottom, axial(p[2] - lo)) * at(&self.top, axial(hi - p[2]))
    }

    fn cupping_gain(&self, p: [f64; 3]) -> f64 {
        let r = self.shape.axis_distance(p);
        (self.cupping[0] + self.cupping[1] * r * r).clamp(0.5, 2.0)
    }

    /// The corrected value at world point `p`.
    pub fn apply(&self, v: f32, p: [f64; 3]) -> f32 {
        let gain = self.cupping_gain(p) * self.rim_gain(p).max(MIN_GAIN);
        (self.air + (f64::from(v) - self.air) / gain) as f32
    }
}

/// Sums per bin: count, and sum of the values above air.
type Sums = [f64; 2];

fn accumulate(bins: &mut [Sums], b: usize, v: f64) {
    if let Some(s) = bins.get_mut(b) {
        s[0] += 1.0;
        s[1] += v;
    }
}

fn merge(mut a: Vec<Sums>, b: Vec<Sums>) -> Vec<Sums> {
    for (x, y) in a.iter_mut().zip(&b) {
        x[0] += y[0];
        x[1] += y[1];
    }
    a
}

/// Sums over the sample's voxels, binned by `bin` (the bins, below `n`, a voxel
/// counts in: up to three, one pass for several profiles), of `value(v, p)`.
fn binned(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    n: usize,
    bin: impl Fn([f64; 3]) -> [Option<usize>; 3] + Sync,
    value: impl Fn(f64, [f64; 3]) -> f64 + Sync,
) -> Vec<Sums> {
    values
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(z, slice)| {
            let mut bins = vec![[0.0; 2]; n];
            for ((y, x), &v) in slice.indexed_iter() {
                let p = grid.world([z, y, x]);
                if shape.contains(p) {
                    let targets = bin(p);
                    if targets.iter().any(Option::is_some) {
                        let v = value(f64::from(v), p);
                        for b in targets.into_iter().flatten() {
                            accumulate(&mut bins, b, v);
                        }
                    }
                }
            }
            bins
        })
        .collect::<Vec<_>>()
        .into_iter()
        // Summed in slice order: the same sums for any thread count.
        .fold(vec![[0.0; 2]; n], merge)
}

/// Gains from the mean levels of the bins, outermost first, relative to `level`:
/// at most 1, never rising towards the surface, 1 from the first bin that is flat
/// enough inward.
fn rim_gains(sums: &[Sums], level: f64) -> Vec<f64> {
    let mut gains: Vec<f64> = sums
        .iter()
        .map(|s| {
            if s[0] < 16.0 {
                1.0
            } else {
                (s[1] / s[0] / level).clamp(MIN_GAIN, 1.0)
            }
        })
        .collect();
    if let Some(flat) = gains.iter().position(|&g| g >= FLAT_ENOUGH) {
        gains.truncate(flat);
    }
    for b in (0..gains.len().saturating_sub(1)).rev() {
        gains[b] = gains[b].min(gains[b + 1]);
    }
    gains
}

/// Measures cupping and the rim gains of `values` inside `shape`; `air` is the grey
/// value of air.
pub fn measure_flattening(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    air: f64,
) -> Flattening {
    let h = grid.spacing[0];
    let hz = grid.spacing[2];
    let band_vox = BAND_VOX
        .min(BAND_SHARE * shape.lateral_half_width() / h)
        .max(1.0);
    let band = band_vox * h;
    let band_z = band_vox * hz;
    let deep = |p: [f64; 3]| shape.lateral_depth(p) > band && shape.axial_depth(p) > band_z;
    // Cupping: least squares of the level against r^2 over one-voxel radial bins of
    // the sample away from its surfaces.
    let radial_bins = (shape.lateral_half_width() * std::f64::consts::SQRT_2 / h) as usize + 2;
    let radial = binned(
        values,
        grid,
        shape,
        radial_bins,
        |p| {
            [
                deep(p).then(|| (shape.axis_distance(p) / h) as usize),
                None,
                None,
            ]
        },
        |v, _| v - air,
    );
    let mut none = Flattening::none(*shape, grid);
    none.air = air;
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (b, s) in radial.iter().enumerate() {
        if s[0] == 0.0 {
            continue;
        }
        let r = (b as f64 + 0.5) * h;
        let (x, y, w) = (r * r, s[1] / s[0], s[0]);
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let det = sw * sxx - sx * sx;
    if sw == 0.0 || sy <= 0.0 || det.abs() < 1e-12 * sw * sxx {
        return none;
    }
    let b = (sw * sxy - sx * sy) / det;
    let a = (sy - b * sx) / sw;
    let mean = sy / sw;
    if mean <= 0.0 || a <= 0.0 {
        return none;
    }
    let cupping = [a / mean, b / mean];
    let edge = shape.lateral_half_width();
    let cupping_percent = 100.0 * (a / (a + b * edge * edge) - 1.0);
    let levelled = Flattening {
        cupping,
        cupping_percent,
        ..none
    };
    // Rim: levels after cupping per depth bin, relative to the deep level.
    let lateral_bins = (LATERAL_BINS_PER_VOX * band_vox) as usize;
    let axial_bins = band_vox as usize;
    let (lo, hi) = shape.z_range();
    let level = |v: f64, p: [f64; 3]| (v - air) / levelled.cupping_gain(p);
    // One pass: bin 0 the deep sample, then the lateral, bottom and top profiles.
    let (first_bottom, first_top) = (1 + lateral_bins, 1 + lateral_bins + axial_bins);
    let sums = binned(
        values,
        grid,
        shape,
        first_top + axial_bins,
        |p| {
            let (dl, da) = (shape.lateral_depth(p), shape.axial_depth(p));
            let lateral = if da > band_z {
                if dl > band {
                    Some(0)
                } else {
                    Some(1 + ((LATERAL_BINS_PER_VOX * dl / h) as usize).min(lateral_bins - 1))
                }
            } else {
                None
            };
            let axial = |depth: f64, first: usize| {
                let b = (depth / hz) as usize;
                (dl > band && b < axial_bins).then_some(first + b)
            };
            [
                lateral,
                axial(p[2] - lo, first_bottom),
                axial(hi - p[2], first_top),
            ]
        },
        level,
    );
    let reference = sums[0];
    if reference[0] == 0.0 || reference[1] <= 0.0 {
        return levelled;
    }
    let deep_level = reference[1] / reference[0];
    let (lateral, bottom, top) = (
        &sums[1..first_bottom],
        &sums[first_bottom..first_top],
        &sums[first_top..],
    );
    Flattening {
        lateral: rim_gains(lateral, deep_level),
        bottom: rim_gains(bottom, deep_level),
        top: rim_gains(top, deep_level),
        ..levelled
    }
}

/// Corrects `values` in place inside `shape` and sets the outside to air.
pub fn apply_flattening(values: &mut Array3<f32>, grid: &Grid, flattening: &Flattening) {
    let air = flattening.air as f32;
    Zip::indexed(values).par_for_each(|(z, y, x), v| {
        let p = grid.world([z, y, x]);
        *v = if flattening.shape.contains(p) {
            flattening.apply(*v, p)
        } else {
            air
        };
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Cylinder;
    use crate::shared::gaussian::gaussian_blur;

    #[test]
    fn cupping_and_a_blurred_rim_are_levelled() {
        let n = 64;
        let grid = Grid::new([n, n, n], [0.5; 3]);
        let c = Cylinder {
            centre: [16.0, 16.0],
            radius: 13.0,
            z_min: 4.0,
            z_max: 28.0,
        };
        let shape = SampleShape::Cylinder(c);
        let (air, solid) = (0.05f32, 0.7f32);
        // 10 % cupping (darker centre) on the sample's partial-volume fraction (4^3
        // subsamples per voxel), then a blur of 0.8 voxel.
        let sharp = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let p = grid.world([z, y, x]);
            let mut inside = 0.0f32;
            for s in 0..64 {
                let o = [s % 4, s / 4 % 4, s / 16].map(|k| (k as f64 - 1.5) * 0.125);
                inside += f32::from(u8::from(c.contains([
                    p[0] + o[0],
                    p[1] + o[1],
                    p[2] + o[2],
                ])));
            }
            let r2 = shape.axis_distance(p).powi(2) / (c.radius * c.radius);
            air + (solid - air) * (0.9 + 0.1 * r2 as f32) * inside / 64.0
        });
        let blurred = gaussian_blur(&sharp, [0.8; 3]);
        let f = measure_flattening(&blurred, &grid, &shape, f64::from(air));
        assert!((f.cupping_percent + 10.0).abs() < 1.0, "{f:?}");
        assert!(!f.lateral.is_empty() && f.lateral[0] < 0.9, "{f:?}");
        let mut corrected = blurred.clone();
        apply_flattening(&mut corrected, &grid, &f);
        // Every voxel of the sample, up to its outermost ones, is now within 6 % of
        // one level; before, blur and cupping left some more than 25 % off it.
        let inside: Vec<f32> =
            Zip::indexed(&corrected).fold(Vec::new(), |mut acc, (z, y, x), &v| {
                if c.contains(grid.world([z, y, x])) {
                    acc.push(v);
                }
                acc
            });
        let mean = inside.iter().map(|&v| f64::from(v)).sum::<f64>() / inside.len() as f64;
        let worst = inside
            .iter()
            .map(|&v| (f64::from(v) - mean).abs())
            .fold(0.0, f64::max);
        let before = Zip::indexed(&blurred).fold(0.0f64, |w, (z, y, x), &v| {
            if c.contains(grid.world([z, y, x])) {
                w.max((f64::from(v) - mean).abs())
            } else {
                w
            }
        });
        assert!(
            worst < 0.06 * (mean - f64::from(air)),
            "worst {worst}, mean {mean}"
        );
        assert!(before > 0.25 * (mean - f64::from(air)), "before {before}");
    }
}
