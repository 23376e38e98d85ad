//! Flat-field correction inside the sample: cupping (beam hardening makes the
//! centre of a sample darker) and the partial-volume rim where the sample's surface
//! is blurred with the air. Both are gains on the attenuation above air, measured
//! from the scan's own profiles, so one threshold fits the whole sample: from the
//! phases' levels per bin where the phases are apart enough, so that a rim richer
//! or poorer in aggregates is not read as a gain; else from the mean levels.

use ndarray::{Array3, Zip};
use serde::Serialize;

use super::depth_bins::{binned, binned_histograms, Bands, LATERAL_BINS_PER_VOX};
use super::phase_gain::{phase_gains, reference_phases};
use crate::model::{Grid, SampleShape};

/// Rim gains above this are noise or composition, not blur: taken as 1.
const FLAT_ENOUGH: f64 = 0.98;
/// The smallest gain applied: a voxel centre barely inside the sample.
const MIN_GAIN: f64 = 0.2;
/// The most cupping read from the mean levels, in percent (the seed's real scans
/// have 8). The means move with the phases' shares too: beyond this, aggregates
/// gathered at the axis or the surface (one large particle in the middle) are read,
/// not beam hardening, and no cupping is corrected.
const MAX_MEAN_CUPPING_PERCENT: f64 = 25.0;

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
    /// Read from the phases' own levels (else from the mean levels, which the
    /// phases' shares move too).
    pub from_phases: bool,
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
            from_phases: false,
            shape,
            spacing: grid.spacing,
        }
    }

    /// This flattening with the cupping `[a, b]` (see [`Flattening::cupping`]) and no
    /// rim gains.
    fn with_cupping(&self, cupping: [f64; 2]) -> Flattening {
        let edge = self.shape.lateral_half_width();
        Flattening {
            cupping,
            cupping_percent: 100.0 * (cupping[0] / (cupping[0] + cupping[1] * edge * edge) - 1.0),
            lateral: Vec::new(),
            bottom: Vec::new(),
            top: Vec::new(),
            ..self.clone()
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
        self.cupping_profile(self.shape.axis_distance(p))
    }

    /// The cupping gain at `r` mm from the axis.
    fn cupping_profile(&self, r: f64) -> f64 {
        (self.cupping[0] + self.cupping[1] * r * r).clamp(0.5, 2.0)
    }

    /// The corrected value at world point `p`.
    pub fn apply(&self, v: f32, p: [f64; 3]) -> f32 {
        let gain = self.cupping_gain(p) * self.rim_gain(p).max(MIN_GAIN);
        (self.air + (f64::from(v) - self.air) / gain) as f32
    }
}

/// Rim gains from per-bin `(voxels, level relative to the deep sample)`, outermost
/// first: at most 1, never rising towards the surface, 1 from the first bin that is
/// flat enough inward.
fn rim_gains(bins: &[(f64, Option<f64>)]) -> Vec<f64> {
    let mut gains: Vec<f64> = bins
        .iter()
        .map(|&(n, level)| match level {
            Some(g) if n >= 16.0 => g.clamp(MIN_GAIN, 1.0),
            _ => 1.0,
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

/// Least squares of `level = a + b r^2` over radial bins `(weight, r, level)`,
/// normalised to 1 on average; None where the bins cannot say.
fn cupping_fit(bins: &[(f64, f64, f64)]) -> Option<[f64; 2]> {
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(w, r, y) in bins {
        let x = r * r;
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let det = sw * sxx - sx * sx;
    if sw == 0.0 || sy <= 0.0 || det.abs() < 1e-12 * sw * sxx {
        return None;
    }
    let b = (sw * sxy - sx * sy) / det;
    let a = (sy - b * sx) / sw;
    let mean = sy / sw;
    (mean > 0.0 && a > 0.0).then(|| [a / mean, b / mean])
}

/// Measures cupping and the rim gains of `values` inside `shape`; `air` is the grey
/// value of air. Both are read from the phases' own levels where the deep sample's
/// phases are apart enough (see [`super::phase_gain`]), else from the mean levels.
pub fn measure_flattening(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    air: f64,
) -> Flattening {
    let bands = Bands::of(grid, shape);
    let (by_means, deep_level) = mean_flattening(values, grid, shape, air, &bands);
    deep_level
        .and_then(|unit| phase_flattening(values, grid, shape, &bands, (&by_means, unit)))
        .unwrap_or(by_means)
}

/// Cupping and rim gains from the mean level of each bin, and the deep sample's
/// mean level above air after that cupping (None where it could not be measured).
fn mean_flattening(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    air: f64,
    bands: &Bands,
) -> (Flattening, Option<f64>) {
    // Cupping: least squares of the level against r^2 over one-voxel radial bins of
    // the sample away from its surfaces.
    let radial = binned(
        values,
        grid,
        shape,
        bands.radial_bins,
        |p| [bands.radial(shape, p), None, None],
        |v, _| v - air,
    );
    let mut none = Flattening::none(*shape, grid);
    none.air = air;
    let levels: Vec<(f64, f64, f64)> = radial
        .iter()
        .enumerate()
        .filter(|(_, s)| s[0] > 0.0)
        .map(|(b, s)| (s[0], (b as f64 + 0.5) * bands.h, s[1] / s[0]))
        .collect();
    let Some(cupping) = cupping_fit(&levels) else {
        return (none, None);
    };
    let mut levelled = none.with_cupping(cupping);
    if levelled.cupping_percent.abs() > MAX_MEAN_CUPPING_PERCENT {
        levelled = none.with_cupping([1.0, 0.0]);
    }
    // Rim: levels after cupping per depth bin, relative to the deep level.
    let sums = binned(
        values,
        grid,
        shape,
        bands.rim_bin_count(),
        |p| bands.rim(shape, p),
        |v, p| (v - air) / levelled.cupping_gain(p),
    );
    let reference = sums[0];
    if reference[0] == 0.0 || reference[1] <= 0.0 {
        return (levelled, None);
    }
    let deep_level = reference[1] / reference[0];
    let gains = |range: std::ops::Range<usize>| {
        let per_bin: Vec<(f64, Option<f64>)> = sums[range]
            .iter()
            .map(|s| (s[0], (s[0] > 0.0).then(|| s[1] / s[0] / deep_level)))
            .collect();
        rim_gains(&per_bin)
    };
    let by_means = Flattening {
        lateral: gains(1..bands.first_bottom()),
        bottom: gains(bands.first_bottom()..bands.first_top()),
        top: gains(bands.first_top()..bands.rim_bin_count()),
        ..levelled
    };
    (by_means, Some(deep_level))
}

/// Cupping and rim gains read from the phases' levels, starting from the means'
/// cupping `by_means` and the deep sample's mean level `unit` after it (the unit of
/// the histograms); None where the deep sample's phases are too close to tell a
/// gain from a change of their shares.
fn phase_flattening(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    bands: &Bands,
    (by_means, unit): (&Flattening, f64),
) -> Option<Flattening> {
    let air = by_means.air;
    let deep = bands.radial_bins;
    let radial = binned_histograms(
        values,
        grid,
        shape,
        deep + 1,
        |p| {
            let b = bands.radial(shape, p);
            [b, b.map(|_| deep), None]
        },
        |v, p| (v - air) / by_means.cupping_gain(p) / unit,
    );
    let reference = reference_phases(&radial, deep)?;
    // The radial bins' gains on top of the means' cupping give the phases' cupping.
    let levels: Vec<(f64, f64, f64)> = phase_gains(&radial, &reference)
        .into_iter()
        .take(deep)
        .enumerate()
        .filter_map(|(b, (n, g))| {
            let r = (b as f64 + 0.5) * bands.h;
            let g = g?;
            Some((n as f64, r, g * by_means.cupping_profile(r)))
        })
        .collect();
    let levelled = by_means.with_cupping(cupping_fit(&levels)?);
    let rim = binned_histograms(
        values,
        grid,
        shape,
        bands.rim_bin_count(),
        |p| bands.rim(shape, p),
        |v, p| (v - air) / levelled.cupping_gain(p) / unit,
    );
    let reference = reference_phases(&rim, 0).unwrap_or(reference);
    let per_bin = phase_gains(&rim, &reference);
    let deep_gain = per_bin[0].1?;
    let gains = |range: std::ops::Range<usize>| {
        let relative: Vec<(f64, Option<f64>)> = per_bin[range]
            .iter()
            .map(|&(n, g)| (n as f64, g.map(|g| g / deep_gain)))
            .collect();
        rim_gains(&relative)
    };
    Some(Flattening {
        lateral: gains(1..bands.first_bottom()),
        bottom: gains(bands.first_bottom()..bands.first_top()),
        top: gains(bands.first_top()..bands.rim_bin_count()),
        from_phases: true,
        ..levelled
    })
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

    /// A 64^3 grid of 0.5 mm voxels and the cylinder of the sample in it.
    fn test_sample() -> (usize, Grid, Cylinder) {
        let n = 64;
        let cylinder = Cylinder {
            centre: [16.0, 16.0],
            radius: 13.0,
            z_min: 4.0,
            z_max: 28.0,
        };
        (n, Grid::new([n, n, n], [0.5; 3]), cylinder)
    }

    /// Dark aggregate blocks (grey 0.4, of 4 voxels) in a mortar (0.75), a quarter
    /// of the sample deep inside and 60 % within 3 mm of its side, blurred: the
    /// mortar's level below the side, where only the composition changes, stays
    /// within 3 % of the deep mortar's (the blocks' blurred boundaries, denser where
    /// the aggregates are, move the phases' fit a little), where gains read from
    /// the means move it by more than 10 %.
    #[test]
    fn a_rim_richer_in_aggregates_is_not_read_as_a_gain() {
        use super::super::phase_gain::tests::normal;
        let (n, grid, c) = test_sample();
        let shape = SampleShape::Cylinder(c);
        let block = |z: usize, y: usize, x: usize| ((z / 4) * 64 + y / 4) * 64 + x / 4;
        let aggregate = |z: usize, y: usize, x: usize| {
            let p = grid.world([4 * (z / 4) + 2, 4 * (y / 4) + 2, 4 * (x / 4) + 2]);
            // The normal quantiles of shares 0.6 and 0.25.
            let quantile = if shape.lateral_depth(p) < 3.0 {
                0.2533
            } else {
                -0.6745
            };
            normal(7, block(z, y, x) as u64) < quantile
        };
        let sharp = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            if !shape.contains(grid.world([z, y, x])) {
                return 0.05f32;
            }
            if aggregate(z, y, x) {
                0.40
            } else {
                0.75
            }
        });
        let mut blurred = gaussian_blur(&sharp, [0.8; 3]);
        Zip::indexed(&mut blurred).for_each(|(z, y, x), v| {
            *v += (0.01 * normal(8, ((z * n + y) * n + x) as u64)) as f32;
        });
        let bands = Bands::of(&grid, &shape);
        let (by_means, _) = mean_flattening(&blurred, &grid, &shape, 0.05, &bands);
        let by_phases = measure_flattening(&blurred, &grid, &shape, 0.05);
        assert!(by_phases.from_phases, "{by_phases:?}");
        // The mortar voxels (mortar two voxels around, beyond the blur's reach) at
        // 1.5..2.5 mm below the side and deep inside, corrected.
        let mortar_level = |f: &Flattening, deep: bool| {
            let (mut sum, mut count) = (0.0, 0.0);
            for ((z, y, x), &v) in blurred.indexed_iter() {
                let p = grid.world([z, y, x]);
                let depth = shape.lateral_depth(p);
                let wanted = if deep {
                    depth > 4.0 && shape.axial_depth(p) > 4.0
                } else {
                    (1.5..2.5).contains(&depth) && shape.axial_depth(p) > 4.0
                };
                let all_mortar = (0..125).all(|i| {
                    let q = [z + i / 25, y + i / 5 % 5, x + i % 5].map(|k| k.saturating_sub(2));
                    !aggregate(q[0], q[1], q[2])
                });
                if wanted && all_mortar {
                    sum += f64::from(f.apply(v, p));
                    count += 1.0;
                }
            }
            sum / count
        };
        let error = |f: &Flattening| mortar_level(f, false) / mortar_level(f, true) - 1.0;
        assert!(error(&by_phases).abs() < 0.03, "{}", error(&by_phases));
        assert!(error(&by_means).abs() > 0.1, "{}", error(&by_means));
    }

    #[test]
    fn cupping_and_a_blurred_rim_are_levelled() {
        let (n, grid, c) = test_sample();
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
