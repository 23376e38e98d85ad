//! Which depth or radial bin of the sample a voxel counts in, and the sums and
//! histograms of grey levels per bin the flat-field gains are read from.

use ndarray::{Array3, ArrayView2, Axis};
use rayon::prelude::*;

use super::phase_gain::BinHistograms;
use crate::model::{Grid, SampleShape};

/// Depth below a surface, in voxels, beyond which the rim gain is taken as 1, at
/// most: a real x-ray scan's rim darkens over six voxels. At most a fifth of the
/// sample's half width, which leaves the cupping fit the rest.
const BAND_VOX: f64 = 8.0;
const BAND_SHARE: f64 = 0.2;
/// Lateral depth bins per voxel: the blurred edge changes fast within a voxel, and
/// voxel centres lie at every depth below a curved surface.
pub(super) const LATERAL_BINS_PER_VOX: f64 = 5.0;

/// Sums per bin: count, and sum of the values above air.
pub(super) type Sums = [f64; 2];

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

/// Calls `visit(b, value(v, p))` for every bin `b` that `bin(p)` names, for each
/// voxel of the sample in slice `z`.
fn visit_slice(
    slice: ArrayView2<'_, f32>,
    z: usize,
    grid: &Grid,
    shape: &SampleShape,
    bin: &impl Fn([f64; 3]) -> [Option<usize>; 3],
    value: &impl Fn(f64, [f64; 3]) -> f64,
    mut visit: impl FnMut(usize, f64),
) {
    for ((y, x), &v) in slice.indexed_iter() {
        let p = grid.world([z, y, x]);
        if shape.contains(p) {
            let targets = bin(p);
            if targets.iter().any(Option::is_some) {
                let v = value(f64::from(v), p);
                for b in targets.into_iter().flatten() {
                    visit(b, v);
                }
            }
        }
    }
}

/// Sums over the sample's voxels, binned by `bin` (the bins, below `n`, a voxel
/// counts in: up to three, one pass for several profiles), of `value(v, p)`.
pub(super) fn binned(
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
            visit_slice(slice, z, grid, shape, &bin, &value, |b, v| {
                accumulate(&mut bins, b, v)
            });
            bins
        })
        .collect::<Vec<_>>()
        .into_iter()
        // Summed in slice order: the same sums for any thread count.
        .fold(vec![[0.0; 2]; n], merge)
}

/// Histograms of `level(v, p)` over the sample's voxels, binned by `bin` as in
/// [`binned`].
pub(super) fn binned_histograms(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    n: usize,
    bin: impl Fn([f64; 3]) -> [Option<usize>; 3] + Sync,
    level: impl Fn(f64, [f64; 3]) -> f64 + Sync,
) -> BinHistograms {
    values
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .fold(
            || BinHistograms::new(n),
            |mut h, (z, slice)| {
                visit_slice(slice, z, grid, shape, &bin, &level, |b, l| h.add(b, l));
                h
            },
        )
        .reduce(|| BinHistograms::new(n), BinHistograms::merge)
}

/// The depth bands the gains are measured in, and which bins a point counts in.
pub(super) struct Bands {
    /// Lateral and axial depth below which the rim gains are measured, in mm.
    pub band: f64,
    pub band_z: f64,
    pub lateral_bins: usize,
    pub axial_bins: usize,
    pub radial_bins: usize,
    /// Voxel edge across and along the axis.
    pub h: f64,
    pub hz: f64,
    pub z_range: (f64, f64),
}

impl Bands {
    pub fn of(grid: &Grid, shape: &SampleShape) -> Bands {
        let (h, hz) = (grid.spacing[0], grid.spacing[2]);
        let band_vox = BAND_VOX
            .min(BAND_SHARE * shape.lateral_half_width() / h)
            .max(1.0);
        Bands {
            band: band_vox * h,
            band_z: band_vox * hz,
            lateral_bins: (LATERAL_BINS_PER_VOX * band_vox) as usize,
            axial_bins: band_vox as usize,
            radial_bins: (shape.lateral_half_width() * std::f64::consts::SQRT_2 / h) as usize + 2,
            h,
            hz,
            z_range: shape.z_range(),
        }
    }

    /// The one-voxel radial bin of a point of the sample away from its surfaces.
    pub fn radial(&self, shape: &SampleShape, p: [f64; 3]) -> Option<usize> {
        (shape.lateral_depth(p) > self.band && shape.axial_depth(p) > self.band_z)
            .then(|| (shape.axis_distance(p) / self.h) as usize)
    }

    /// Bin 0 the deep sample, then the lateral, bottom and top depth profiles.
    pub fn first_bottom(&self) -> usize {
        1 + self.lateral_bins
    }

    pub fn first_top(&self) -> usize {
        self.first_bottom() + self.axial_bins
    }

    pub fn rim_bin_count(&self) -> usize {
        self.first_top() + self.axial_bins
    }

    pub fn rim(&self, shape: &SampleShape, p: [f64; 3]) -> [Option<usize>; 3] {
        let (dl, da) = (shape.lateral_depth(p), shape.axial_depth(p));
        let lateral = if da > self.band_z {
            if dl > self.band {
                Some(0)
            } else {
                Some(1 + ((LATERAL_BINS_PER_VOX * dl / self.h) as usize).min(self.lateral_bins - 1))
            }
        } else {
            None
        };
        let (lo, hi) = self.z_range;
        let axial = |depth: f64, first: usize| {
            let b = (depth / self.hz) as usize;
            (dl > self.band && b < self.axial_bins).then_some(first + b)
        };
        [
            lateral,
            axial(p[2] - lo, self.first_bottom()),
            axial(hi - p[2], self.first_top()),
        ]
    }
}
