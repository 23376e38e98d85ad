//! Container walls (a tube, its floor or lid) inside a fitted sample shape, found by
//! their homogeneity: concrete's grey values vary across a ring of voxels, a
//! container's do not.

use ndarray::{Array3, Axis};
use rayon::prelude::*;

use crate::model::{Grid, SampleShape};

/// Count, sum and sum of squares of the values in one bin.
type Moments = [f64; 3];

fn add(a: &mut [Moments], b: &[Moments]) {
    for (x, y) in a.iter_mut().zip(b) {
        for k in 0..3 {
            x[k] += y[k];
        }
    }
}

fn variance(m: &Moments) -> Option<f64> {
    (m[0] >= 16.0).then(|| (m[2] / m[0] - (m[1] / m[0]).powi(2)).max(0.0))
}

/// Half-voxel bins of depth below the lateral surface (slices away from top and
/// bottom), and one-voxel bins of depth above the bottom and below the top (inside
/// the lateral walls), with the moments of the values in each.
fn depth_profiles(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    lateral_bins: usize,
    axial_bins: usize,
    lateral_skip_mm: f64,
) -> (Vec<Moments>, Vec<Moments>, Vec<Moments>) {
    let h = grid.spacing[0];
    let hz = grid.spacing[2];
    let (lo, hi) = shape.z_range();
    values
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(z, slice)| {
            let mut lateral = vec![[0.0; 3]; lateral_bins];
            let mut bottom = vec![[0.0; 3]; axial_bins];
            let mut top = vec![[0.0; 3]; axial_bins];
            for ((y, x), &v) in slice.indexed_iter() {
                let p = grid.world([z, y, x]);
                if !shape.contains(p) {
                    continue;
                }
                let v = f64::from(v);
                let m = [1.0, v, v * v];
                let dl = shape.lateral_depth(p);
                let da = shape.axial_depth(p);
                if da > 4.0 * hz {
                    let b = (2.0 * dl / h) as usize;
                    if b < lateral_bins {
                        add(&mut lateral[b..=b], &[m]);
                    }
                }
                if dl > lateral_skip_mm {
                    let b = ((p[2] - lo) / hz) as usize;
                    if b < axial_bins {
                        add(&mut bottom[b..=b], &[m]);
                    }
                    let b = ((hi - p[2]) / hz) as usize;
                    if b < axial_bins {
                        add(&mut top[b..=b], &[m]);
                    }
                }
            }
            (lateral, bottom, top)
        })
        .collect::<Vec<_>>()
        .into_iter()
        // Summed in slice order: the same sums for any thread count.
        .fold(
            (
                vec![[0.0; 3]; lateral_bins],
                vec![[0.0; 3]; axial_bins],
                vec![[0.0; 3]; axial_bins],
            ),
            |mut a, b| {
                add(&mut a.0, &b.0);
                add(&mut a.1, &b.1);
                add(&mut a.2, &b.2);
                a
            },
        )
}

/// Thickness in mm of a container wall inside the fitted shape: lateral, bottom, top.
pub(super) fn container_wall(values: &Array3<f32>, grid: &Grid, outer: &SampleShape) -> [f64; 3] {
    let h = grid.spacing[0];
    let hz = grid.spacing[2];
    let half_width_vox = outer.lateral_half_width() / h;
    let (lo, hi) = outer.z_range();
    let height_vox = (hi - lo) / hz;
    let lateral_bins = (2.0 * half_width_vox) as usize;
    let axial_bins = (0.5 * height_vox) as usize;
    let (lateral, _, _) = depth_profiles(values, grid, outer, lateral_bins, 0, 0.0);
    // The concrete's own variance: the middle of the lateral profile.
    let reference: Vec<f64> = (lateral_bins * 3 / 10..lateral_bins * 6 / 10)
        .filter_map(|b| variance(&lateral[b]))
        .collect();
    let Some(reference) = median(reference) else {
        return [0.0; 3];
    };
    let max_wall = (0.3 * lateral_bins as f64) as usize;
    let lateral_wall = wall_depth(&lateral[..max_wall], reference).map_or(0.0, |b| 0.5 * b * h);
    // The axial profile is taken inside the lateral wall, two voxels clear of it.
    let (_, bottom, top) =
        depth_profiles(values, grid, outer, 0, axial_bins, lateral_wall + 2.0 * h);
    let max_wall = (0.6 * axial_bins as f64) as usize;
    let axial =
        |profile: &[Moments]| wall_depth(&profile[..max_wall], reference).map_or(0.0, |b| b * hz);
    [lateral_wall, axial(&bottom), axial(&top)]
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Depth (in bins) of a container wall at the start of a depth profile: a run of at
/// least three bins whose variance is below 0.35^2 of the sample's `reference`
/// variance (a wall is homogeneous, concrete is not), starting within the first six
/// bins (the outer ones mix with air). The wall ends where the variance climbs
/// halfway from the wall's to the sample's, interpolated between bin centres.
fn wall_depth(profile: &[Moments], reference: f64) -> Option<f64> {
    let homogeneous = |b: usize| variance(&profile[b]).is_some_and(|v| v < 0.35 * 0.35 * reference);
    let start = (0..profile.len().min(6)).find(|&b| homogeneous(b))?;
    let end = (start..profile.len()).find(|&b| !homogeneous(b))?;
    if end - start < 3 {
        return None;
    }
    let wall = (start..end)
        .filter_map(|b| variance(&profile[b]))
        .sum::<f64>()
        / (end - start) as f64;
    let target = 0.5 * (wall + reference);
    let mut previous = (end as f64 - 0.5, wall);
    for (b, m) in profile.iter().enumerate().skip(end) {
        let Some(v) = variance(m) else { continue };
        let centre = b as f64 + 0.5;
        if v >= target {
            let t = (target - previous.1) / (v - previous.1).max(f64::MIN_POSITIVE);
            return Some(previous.0 + t.clamp(0.0, 1.0) * (centre - previous.0));
        }
        previous = (centre, v);
    }
    None
}
