//! The sample's surface to a fraction of a voxel. The footprint places it to half a
//! voxel (whole slices at the top and bottom), and off the surface where the phase
//! behind it is not the mortar (a column is sample where most slices say so, at
//! half the mortar's step). The mean grey profile across a face is a sum of blurred
//! steps, one per phase behind it, all centred on the face: it is steepest at the
//! face whatever the mix of phases and their levels, as long as the mix does not
//! change within a few blur widths of the face. Each face is moved there (a box's
//! four sides together, by their common profile).

use ndarray::{Array3, Axis};
use rayon::prelude::*;

use super::sample::SampleFit;
use crate::model::{Grid, SampleShape};

/// Profile bins per voxel of depth.
const BINS_PER_VOX: f64 = 5.0;
/// How far, in voxels, the steepest point is looked for on either side of the
/// fitted face.
const SEARCH_VOX: f64 = 3.0;

/// The profile must reach this far, in voxels, on both sides of the fitted face.
const COVERED_VOX: f64 = 1.5;

/// Count and sum of values per bin.
type Sums = [f64; 2];

/// The profiles of one pass: lateral, bottom and top, each over depths of
/// -SEARCH_VOX..SEARCH_VOX voxels from the fitted face.
struct Profiles {
    lateral: Vec<Sums>,
    bottom: Vec<Sums>,
    top: Vec<Sums>,
}

fn bins() -> usize {
    (2.0 * SEARCH_VOX * BINS_PER_VOX) as usize
}

fn bin_of(depth_vox: f64) -> Option<usize> {
    let b = ((depth_vox + SEARCH_VOX) * BINS_PER_VOX).floor();
    (b >= 0.0 && b < bins() as f64).then_some(b as usize)
}

fn add(bins: &mut [Sums], b: Option<usize>, v: f64) {
    if let Some(s) = b.and_then(|b| bins.get_mut(b)) {
        s[0] += 1.0;
        s[1] += v;
    }
}

fn merge(mut a: Profiles, b: Profiles) -> Profiles {
    for (x, y) in [
        (&mut a.lateral, &b.lateral),
        (&mut a.bottom, &b.bottom),
        (&mut a.top, &b.top),
    ] {
        for (s, t) in x.iter_mut().zip(y) {
            s[0] += t[0];
            s[1] += t[1];
        }
    }
    a
}

/// The mean profiles across each face of `shape`: the lateral one over the voxels
/// more than SEARCH_VOX from the top and bottom, the axial ones over those as far
/// from the sides.
fn profiles(values: &Array3<f32>, grid: &Grid, shape: &SampleShape) -> Profiles {
    let (h, hz) = (grid.spacing[0], grid.spacing[2]);
    let (lo, hi) = shape.z_range();
    let empty = || Profiles {
        lateral: vec![[0.0; 2]; bins()],
        bottom: vec![[0.0; 2]; bins()],
        top: vec![[0.0; 2]; bins()],
    };
    values
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(z, slice)| {
            let mut acc = empty();
            for ((y, x), &v) in slice.indexed_iter() {
                let p = grid.world([z, y, x]);
                let v = f64::from(v);
                let lateral = shape.lateral_depth(p) / h;
                let (bottom, top) = ((p[2] - lo) / hz, (hi - p[2]) / hz);
                if bottom.min(top) > SEARCH_VOX {
                    add(&mut acc.lateral, bin_of(lateral), v);
                }
                if lateral > SEARCH_VOX {
                    add(&mut acc.bottom, bin_of(bottom), v);
                    add(&mut acc.top, bin_of(top), v);
                }
            }
            acc
        })
        .collect::<Vec<_>>()
        .into_iter()
        // Summed in slice order: the same profiles for any thread count.
        .fold(empty(), merge)
}

/// The depth in voxels (positive inward) where the mean profile rises fastest:
/// its rise over one voxel, taken at every pair of profile points a voxel apart,
/// peaks there, and a parabola through the logarithms of the peak and its two
/// neighbours (exact for a Gaussian) places it between them. None when the
/// profile does not reach COVERED_VOX to either side of the fitted face (the face
/// is at the volume's edge: a rise inside the sample would be taken for it) or
/// the steepest rise is at an end of the profile (no face within it).
fn steepest(sums: &[Sums]) -> Option<f64> {
    let mean = |b: usize| (sums[b][0] > 0.0).then(|| sums[b][1] / sums[b][0]);
    let populated = |b: &usize| sums[*b][0] > 0.0;
    let first = (0..sums.len()).find(populated)?;
    let last = (0..sums.len()).rev().find(populated)?;
    let depth_of = |b: usize| (b as f64 + 0.5) / BINS_PER_VOX - SEARCH_VOX;
    if depth_of(first) > -COVERED_VOX || depth_of(last) < COVERED_VOX {
        return None;
    }
    let step = BINS_PER_VOX as usize;
    // Rises over one voxel at the midpoints of pairs of populated bins.
    let rises: Vec<(f64, f64)> = (0..sums.len().saturating_sub(step))
        .filter_map(|b| {
            let rise = mean(b + step)? - mean(b)?;
            let depth = (b as f64 + 0.5 * step as f64 + 0.5) / BINS_PER_VOX - SEARCH_VOX;
            Some((depth, rise))
        })
        .collect();
    let peak = (0..rises.len()).max_by(|&i, &j| rises[i].1.total_cmp(&rises[j].1))?;
    if peak == 0 || peak + 1 == rises.len() {
        return None;
    }
    let [(d0, r0), (d1, r1), (d2, r2)] = [rises[peak - 1], rises[peak], rises[peak + 1]];
    // Through the logarithms where the neighbours rise too, else (a neighbour at
    // the foot of the step) through the rises themselves.
    let [y0, y1, y2] = if r0 > 0.0 && r2 > 0.0 {
        [r0.ln(), r1.ln(), r2.ln()]
    } else {
        [r0, r1, r2]
    };
    let curvature = y0 - 2.0 * y1 + y2;
    if curvature >= 0.0 {
        return Some(d1);
    }
    // Neighbours equally spaced about the peak (the populated bins are regular).
    let spacing = 0.5 * (d2 - d0);
    Some(d1 + spacing * (0.5 * (y0 - y2) / curvature).clamp(-0.5, 0.5))
}

/// The fitted sample with each face moved to where the mean grey across it rises
/// fastest. Faces behind a container wall, or where no face lies within
/// SEARCH_VOX of the fitted one (the sample reaches the volume's edge), stay where
/// they are; so does a sample that is the box of its material (a packing of
/// grains, whose surface is not a face).
pub fn refined_to_subvoxel(values: &Array3<f32>, grid: &Grid, fit: &SampleFit) -> SampleShape {
    let shape = fit.shape;
    if fit.spans_the_material {
        return shape;
    }
    let p = profiles(values, grid, &shape);
    let offset = |sums: &[Sums], wall_mm: f64| {
        if wall_mm > 0.0 {
            0.0
        } else {
            steepest(sums).unwrap_or(0.0)
        }
    };
    let lateral = offset(&p.lateral, fit.lateral_wall_mm) * grid.spacing[0];
    let bottom = offset(&p.bottom, fit.bottom_wall_mm) * grid.spacing[2];
    let top = offset(&p.top, fit.top_wall_mm) * grid.spacing[2];
    let (lo, hi) = shape.z_range();
    shape
        .shrunk(lateral, 0.0)
        .filter(|_| lo + bottom < hi - top)
        .map_or(shape, |s| s.with_z_range(lo + bottom, hi - top))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Cylinder;
    use crate::shared::gaussian::gaussian_blur;

    /// A cylinder at a radius and heights between voxel centres, of aggregate (at
    /// half the mortar's level) in about 60 % of it (blobs a few voxels across: the
    /// footprint at half the mortar's step then sits inside), with partial volume
    /// and a blur of one voxel: every face is found within 0.1 voxel.
    #[test]
    fn faces_are_found_between_voxels_whatever_phase_lies_behind_them() {
        let n = 48;
        let grid = Grid::new([n, n, n], [1.0; 3]);
        let truth = Cylinder {
            centre: [23.3, 24.1],
            radius: 17.37,
            z_min: 5.62,
            z_max: 41.21,
        };
        let shape = SampleShape::Cylinder(truth);
        let (air, mortar, aggregate) = (0.05f32, 0.7f32, 0.35f32);
        let sharp = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let p = grid.world([z, y, x]);
            let mut sum = 0.0f32;
            for s in 0..64 {
                let o = [s % 4, s / 4 % 4, s / 16].map(|k| (k as f64 - 1.5) * 0.25);
                let q = [p[0] + o[0], p[1] + o[1], p[2] + o[2]];
                let texture =
                    (1.1 * q[0] + 0.4).sin() * (0.9 * q[1] + 1.3).sin() * (0.7 * q[2] + 2.1).sin();
                sum += if !shape.contains(q) {
                    air
                } else if texture > -0.2 {
                    aggregate
                } else {
                    mortar
                };
            }
            sum / 64.0
        });
        let blurred = gaussian_blur(&sharp, [1.0; 3]);
        let start = Cylinder {
            radius: 16.5,
            z_min: 6.5,
            z_max: 40.5,
            ..truth
        };
        let fit = SampleFit {
            shape: SampleShape::Cylinder(start),
            cylinder_iou: 1.0,
            box_iou: 0.0,
            lateral_wall_mm: 0.0,
            bottom_wall_mm: 0.0,
            top_wall_mm: 0.0,
            ignored_footprint_pieces: 0,
            spans_the_material: false,
        };
        let found = refined_to_subvoxel(&blurred, &grid, &fit);
        let c = found.as_cylinder().expect("a cylinder");
        assert!((c.radius - truth.radius).abs() < 0.1, "{c:?}");
        assert!((c.z_min - truth.z_min).abs() < 0.1, "{c:?}");
        assert!((c.z_max - truth.z_max).abs() < 0.1, "{c:?}");
        // A face behind a container wall stays where the wall's fit put it.
        let walled = SampleFit {
            lateral_wall_mm: 1.0,
            ..fit
        };
        let kept = refined_to_subvoxel(&blurred, &grid, &walled);
        assert_eq!(kept.as_cylinder().map(|c| c.radius), Some(start.radius));
    }

    /// A face at the volume's edge has no profile outside it: a rise of the
    /// sample's own grey just inside (a layer of another phase) is not taken for it.
    #[test]
    fn a_face_at_the_volume_edge_stays() {
        let mut sums = vec![[0.0; 2]; bins()];
        let face = bin_of(0.0).expect("in the profile");
        let layer = bin_of(1.4).expect("in the profile");
        for (b, s) in sums.iter_mut().enumerate().skip(face) {
            *s = [1.0, if b < layer { 1.0 } else { 1.5 }];
        }
        assert_eq!(steepest(&sums), None);
        // With air outside the face, the face is found, not the layer.
        for s in &mut sums[..face] {
            *s = [1.0, 0.0];
        }
        let found = steepest(&sums).expect("a face");
        assert!(found.abs() < 0.6, "{found}");
    }
}
