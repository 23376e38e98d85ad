use ndarray::{Array3, ArrayViewMut1, Axis, Zip};

use crate::model::{Grid, SampleShape};
use rayon::iter::IndexedParallelIterator;
use rayon::prelude::*;

/// Separable Gaussian blur with standard deviations `[z, y, x]` in voxels; edges are
/// replicated. Parallel over lines; the result does not depend on the thread count.
pub fn gaussian_blur(input: &Array3<f32>, sigma: [f64; 3]) -> Array3<f32> {
    let mut out = input.clone();
    blur_in_place(&mut out, sigma);
    out
}

/// [`gaussian_blur`] without the copy.
pub fn blur_in_place(data: &mut Array3<f32>, sigma: [f64; 3]) {
    for (axis, &s) in sigma.iter().enumerate() {
        if s > 0.0 {
            blur_axis(data, axis, &kernel(s));
        }
    }
}

/// Gaussian blur of the values inside `shape` only (normalised convolution): each
/// voxel is the weighted mean of the sample voxels around it, so the sample's
/// surface is not darkened by the air beyond it. Outside the shape the result is
/// `outside`. Takes the values to save a copy.
pub fn gaussian_blur_within(
    mut values: Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    sigma: [f64; 3],
    outside: f32,
) -> Array3<f32> {
    let (nz, ny, nx) = values.dim();
    let inside = |z: usize, y: usize, x: usize| shape.contains(grid.world([z, y, x]));
    Zip::indexed(&mut values).par_for_each(|(z, y, x), v| {
        if !inside(z, y, x) {
            *v = 0.0;
        }
    });
    blur_in_place(&mut values, sigma);
    // The blurred indicator of a z-extruded shape is the product of its blurred
    // footprint and its blurred z extent.
    let (lo, hi) = shape.z_range();
    let mut along_z = Array3::from_shape_fn((nz, 1, 1), |(z, _, _)| {
        let p = grid.world([z, 0, 0])[2];
        f32::from(u8::from(p >= lo && p <= hi))
    });
    blur_in_place(&mut along_z, [sigma[0], 0.0, 0.0]);
    let mut footprint = Array3::from_shape_fn((1, ny, nx), |(_, y, x)| {
        let mut p = grid.world([0, y, x]);
        p[2] = 0.5 * (lo + hi);
        f32::from(u8::from(shape.contains(p)))
    });
    blur_in_place(&mut footprint, [0.0, sigma[1], sigma[2]]);
    Zip::indexed(&mut values).par_for_each(|(z, y, x), v| {
        let weight = along_z[[z, 0, 0]] * footprint[[0, y, x]];
        *v = if inside(z, y, x) && weight > 1e-6 {
            *v / weight
        } else {
            outside
        };
    });
    values
}

/// 3D median over the ball of `radius` voxels (radius 1: the 3x3x3 cube minus its
/// corners, 19 voxels); edges are replicated. Edge-preserving: unlike a Gaussian it
/// does not move the iso-surface of a curved particle inward. Parallel over slices.
pub fn median_filter(input: &Array3<f32>, radius: usize) -> Array3<f32> {
    if radius == 0 {
        return input.clone();
    }
    let r = radius as i64;
    let offsets: Vec<[i64; 3]> = (-r..=r)
        .flat_map(|dz| (-r..=r).flat_map(move |dy| (-r..=r).map(move |dx| [dz, dy, dx])))
        .filter(|d| d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= r * r + r.min(1))
        .collect();
    let (nz, ny, nx) = input.dim();
    let mut out = Array3::<f32>::zeros((nz, ny, nx));
    out.axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .for_each(|(z, mut slice)| {
            let mut window = Vec::with_capacity(offsets.len());
            let clamp = |v: i64, n: usize| v.clamp(0, n as i64 - 1) as usize;
            for y in 0..ny {
                for x in 0..nx {
                    window.clear();
                    for d in &offsets {
                        let q = [
                            clamp(z as i64 + d[0], nz),
                            clamp(y as i64 + d[1], ny),
                            clamp(x as i64 + d[2], nx),
                        ];
                        window.push(input[q]);
                    }
                    let mid = window.len() / 2;
                    let (_, m, _) = window.select_nth_unstable_by(mid, f32::total_cmp);
                    slice[[y, x]] = *m;
                }
            }
        });
    out
}

fn kernel(sigma: f64) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil() as i64;
    let weights: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i as f64).powi(2) / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f64 = weights.iter().sum();
    weights.iter().map(|w| (w / sum) as f32).collect()
}

fn convolve_lane(mut lane: ArrayViewMut1<f32>, k: &[f32], buf: &mut Vec<f32>) {
    let n = lane.len() as i64;
    let r = (k.len() / 2) as i64;
    buf.clear();
    buf.extend(lane.iter().copied());
    for i in 0..n {
        let mut acc = 0.0f32;
        for (j, w) in k.iter().enumerate() {
            let idx = (i + j as i64 - r).clamp(0, n - 1) as usize;
            acc += w * buf[idx];
        }
        lane[i as usize] = acc;
    }
}

fn blur_axis(data: &mut Array3<f32>, axis: usize, k: &[f32]) {
    // Parallel over an axis other than the one blurred; lanes within each part.
    let outer = if axis == 0 { 1 } else { 0 };
    let inner_axis = if axis > outer { axis - 1 } else { axis };
    data.axis_iter_mut(Axis(outer))
        .into_par_iter()
        .for_each(|mut part| {
            let mut buf = Vec::new();
            for lane in part.lanes_mut(Axis(inner_axis)) {
                convolve_lane(lane, k, &mut buf);
            }
        });
}
