//! Separable Gaussian convolution of f32 volumes: the scanner's blur in the phantom,
//! the denoising in imaging. Deterministic whatever the thread count.

use ndarray::{Array3, ArrayViewMut1, Axis};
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
