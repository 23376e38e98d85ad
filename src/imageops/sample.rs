use std::collections::VecDeque;

use ndarray::{Array2, Array3, Axis};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::model::{Cylinder, Grid, SampleBox, SampleShape};

/// Which sample shape to fit to a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeKind {
    /// The z-axis cylinder or the axis-aligned box, whichever covers the sample's
    /// footprint better.
    Auto,
    Cylinder,
    Box,
}

/// A fitted sample and how it was found.
#[derive(Debug, Clone, Serialize)]
pub struct SampleFit {
    /// The sample, without any container wall found around it.
    pub shape: SampleShape,
    /// Intersection over union of the footprint (columns that are sample in at least
    /// half of the sample's slices) with the fitted disc and with the fitted rectangle.
    pub cylinder_iou: f64,
    pub box_iou: f64,
    /// Thickness in mm of a homogeneous container wall found on the sides and cut
    /// off the sample (0: none).
    pub lateral_wall_mm: f64,
    /// The same at the bottom and at the top (a container's floor or lid).
    pub bottom_wall_mm: f64,
    pub top_wall_mm: f64,
    /// Pieces of footprint apart from the sample (e.g. a container ring beyond an air
    /// gap, or a sample holder) that were ignored.
    pub ignored_footprint_pieces: usize,
}

/// Columns of a volume that belong to the sample, over the slices that hold it.
struct Footprint {
    z_first: usize,
    z_last: usize,
    columns: Array2<bool>,
}

/// The z extent is the run of slices holding at least half the largest slice area;
/// within it, a column belongs to the sample if it is sample in at least half of
/// those slices, which ignores pores and noise.
fn footprint(
    dim: (usize, usize, usize),
    is_sample: impl Fn(usize, usize, usize) -> bool + Sync,
) -> Option<Footprint> {
    let (nz, ny, nx) = dim;
    let per_slice: Vec<usize> = (0..nz)
        .into_par_iter()
        .map(|z| {
            let mut n = 0;
            for y in 0..ny {
                for x in 0..nx {
                    n += usize::from(is_sample(z, y, x));
                }
            }
            n
        })
        .collect();
    let max = *per_slice.iter().max()?;
    if max == 0 {
        return None;
    }
    let z_first = per_slice.iter().position(|&c| 2 * c >= max)?;
    let z_last = per_slice.iter().rposition(|&c| 2 * c >= max)?;
    let nslices = z_last - z_first + 1;
    // Slice by slice (contiguous), summed over slabs of slices in parallel.
    let counts: Vec<u32> = (z_first..=z_last)
        .into_par_iter()
        .fold(
            || vec![0u32; ny * nx],
            |mut counts, z| {
                for (i, c) in counts.iter_mut().enumerate() {
                    *c += u32::from(is_sample(z, i / nx, i % nx));
                }
                counts
            },
        )
        .reduce(
            || vec![0u32; ny * nx],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        );
    let columns = Array2::from_shape_fn((ny, nx), |(y, x)| {
        2 * counts[y * nx + x] as usize >= nslices
    });
    Some(Footprint {
        z_first,
        z_last,
        columns,
    })
}

/// 4-connected pieces of a 2D mask: ids from 1, 0 for background; and their sizes.
fn pieces(mask: &Array2<bool>) -> (Array2<u32>, Vec<usize>) {
    let (ny, nx) = mask.dim();
    let mut ids = Array2::<u32>::zeros((ny, nx));
    let mut sizes = vec![0];
    let mut queue = VecDeque::new();
    for start in 0..ny * nx {
        let s = (start / nx, start % nx);
        if !mask[s] || ids[s] != 0 {
            continue;
        }
        let id = sizes.len() as u32;
        let mut size = 0;
        ids[s] = id;
        queue.push_back(s);
        while let Some((y, x)) = queue.pop_front() {
            size += 1;
            let mut visit = |q: (usize, usize)| {
                if mask[q] && ids[q] == 0 {
                    ids[q] = id;
                    queue.push_back(q);
                }
            };
            if y > 0 {
                visit((y - 1, x));
            }
            if y + 1 < ny {
                visit((y + 1, x));
            }
            if x > 0 {
                visit((y, x - 1));
            }
            if x + 1 < nx {
                visit((y, x + 1));
            }
        }
        sizes.push(size);
    }
    (ids, sizes)
}

/// The sample's own piece of the footprint with its holes filled, and how many other
/// pieces were left out. A container ring beyond an air gap is a piece whose filled
/// extent holds the sample: the piece under the centre of the largest filled piece
/// is taken, else the largest piece.
fn sample_piece(columns: &Array2<bool>) -> Option<(Array2<bool>, usize)> {
    let (ids, sizes) = pieces(columns);
    let largest = (1..sizes.len()).max_by_key(|&i| (sizes[i], std::cmp::Reverse(i)))?;
    let filled_largest = fill_holes(&ids.mapv(|i| i == largest as u32));
    let (cy, cx) = centroid(&filled_largest)?;
    let at_centre = ids[[cy.round() as usize, cx.round() as usize]] as usize;
    let chosen = if at_centre != 0 { at_centre } else { largest };
    Some((
        fill_holes(&ids.mapv(|i| i == chosen as u32)),
        sizes.len() - 2,
    ))
}

/// The mask with every background piece that does not reach the border filled.
fn fill_holes(mask: &Array2<bool>) -> Array2<bool> {
    let (ny, nx) = mask.dim();
    let (ids, _) = pieces(&mask.mapv(|m| !m));
    let mut outer = vec![false; ny * nx + 1];
    for y in 0..ny {
        for x in 0..nx {
            if y == 0 || x == 0 || y + 1 == ny || x + 1 == nx {
                outer[ids[[y, x]] as usize] = true;
            }
        }
    }
    ndarray::Zip::from(mask)
        .and(&ids)
        .map_collect(|&m, &i| m || !outer[i as usize])
}

fn centroid(mask: &Array2<bool>) -> Option<(f64, f64)> {
    let (mut n, mut sy, mut sx) = (0.0f64, 0.0f64, 0.0f64);
    for ((y, x), &c) in mask.indexed_iter() {
        if c {
            n += 1.0;
            sy += y as f64;
            sx += x as f64;
        }
    }
    (n > 0.0).then(|| (sy / n, sx / n))
}

fn z_limits(grid: &Grid, fp: &Footprint) -> (f64, f64) {
    let half = 0.5 * grid.spacing[2];
    (
        grid.world([fp.z_first, 0, 0])[2] - half,
        grid.world([fp.z_last, 0, 0])[2] + half,
    )
}

/// The disc with the piece's area about its centroid.
fn disc(piece: &Array2<bool>, grid: &Grid, z: (f64, f64)) -> Option<Cylinder> {
    let (cy, cx) = centroid(piece)?;
    let n = piece.iter().filter(|&&c| c).count() as f64;
    let centre = grid.world_f([0.0, cy, cx]);
    Some(Cylinder {
        centre: [centre[0], centre[1]],
        radius: (n * grid.spacing[0] * grid.spacing[1] / std::f64::consts::PI).sqrt(),
        z_min: z.0,
        z_max: z.1,
    })
}

/// The rectangle of rows and columns in which the piece fills at least half of its
/// widest row (column), which ignores chipped edges and rounded corners.
fn rectangle(piece: &Array2<bool>, grid: &Grid, z: (f64, f64)) -> Option<SampleBox> {
    let span = |counts: Vec<usize>| -> Option<(usize, usize)> {
        let max = *counts.iter().max()?;
        if max == 0 {
            return None;
        }
        let first = counts.iter().position(|&c| 2 * c >= max)?;
        let last = counts.iter().rposition(|&c| 2 * c >= max)?;
        Some((first, last))
    };
    let per_x: Vec<usize> = piece
        .axis_iter(Axis(1))
        .map(|c| c.iter().filter(|&&v| v).count())
        .collect();
    let per_y: Vec<usize> = piece
        .axis_iter(Axis(0))
        .map(|r| r.iter().filter(|&&v| v).count())
        .collect();
    let (x0, x1) = span(per_x)?;
    let (y0, y1) = span(per_y)?;
    let lo = grid.world([0, y0, x0]);
    let hi = grid.world([0, y1, x1]);
    let (hx, hy) = (0.5 * grid.spacing[0], 0.5 * grid.spacing[1]);
    Some(SampleBox {
        min: [lo[0] - hx, lo[1] - hy, z.0],
        max: [hi[0] + hx, hi[1] + hy, z.1],
    })
}

fn footprint_iou(piece: &Array2<bool>, grid: &Grid, shape: &SampleShape) -> f64 {
    let (mut both, mut either) = (0usize, 0usize);
    let (lo, hi) = shape.z_range();
    let z = 0.5 * (lo + hi);
    for ((y, x), &c) in piece.indexed_iter() {
        let mut p = grid.world([0, y, x]);
        p[2] = z;
        let s = shape.contains(p);
        both += usize::from(c && s);
        either += usize::from(c || s);
    }
    both as f64 / either.max(1) as f64
}

/// Fits a z-axis cylinder to a mask of sample voxels (anything denser than air): the
/// disc with the area of the sample's footprint, about its centroid. Returns None for
/// an empty mask.
pub fn fit_cylinder(sample: &Array3<bool>, grid: &Grid) -> Option<Cylinder> {
    let fp = footprint(sample.dim(), |z, y, x| sample[[z, y, x]])?;
    let (piece, _) = sample_piece(&fp.columns)?;
    disc(&piece, grid, z_limits(grid, &fp))
}

/// Fits the sample to a grey scan: voxels above `edge_threshold` are sample, the
/// footprint gives a cylinder or a box (see [`ShapeKind`]), and a container wall is
/// recognised by its homogeneity (see [`wall_depth`]) and cut off if `find_wall`.
/// Returns None when no voxel is above the threshold.
pub fn fit_sample(
    values: &Array3<f32>,
    edge_threshold: f64,
    grid: &Grid,
    kind: ShapeKind,
    find_wall: bool,
) -> Option<SampleFit> {
    let threshold = edge_threshold as f32;
    let fp = footprint(values.dim(), |z, y, x| values[[z, y, x]] > threshold)?;
    let (piece, ignored) = sample_piece(&fp.columns)?;
    let z = z_limits(grid, &fp);
    let cylinder = SampleShape::Cylinder(disc(&piece, grid, z)?);
    let rect = SampleShape::Box(rectangle(&piece, grid, z)?);
    let cylinder_iou = footprint_iou(&piece, grid, &cylinder);
    let box_iou = footprint_iou(&piece, grid, &rect);
    let outer = match kind {
        ShapeKind::Cylinder => cylinder,
        ShapeKind::Box => rect,
        ShapeKind::Auto if box_iou > cylinder_iou => rect,
        ShapeKind::Auto => cylinder,
    };
    let [lateral_wall_mm, bottom_wall_mm, top_wall_mm] = if find_wall {
        container_wall(values, grid, &outer)
    } else {
        [0.0; 3]
    };
    let (lo, hi) = outer.z_range();
    let shape = outer
        .shrunk(lateral_wall_mm, 0.0)
        .filter(|_| lo + bottom_wall_mm < hi - top_wall_mm)
        .map_or(outer, |s| {
            s.with_z_range(lo + bottom_wall_mm, hi - top_wall_mm)
        });
    Some(SampleFit {
        shape,
        cylinder_iou,
        box_iou,
        lateral_wall_mm,
        bottom_wall_mm,
        top_wall_mm,
        ignored_footprint_pieces: ignored,
    })
}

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
fn container_wall(values: &Array3<f32>, grid: &Grid, outer: &SampleShape) -> [f64; 3] {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Grid {
        Grid::new([n, n, n], [0.5; 3])
    }

    /// A textured solid (two phases in cubes of 4 voxels) where `inside` holds, air
    /// elsewhere, and a homogeneous wall where `wall` holds.
    fn scan(
        n: usize,
        inside: impl Fn([f64; 3]) -> bool,
        wall: impl Fn([f64; 3]) -> bool,
    ) -> Array3<f32> {
        let g = grid(n);
        Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let p = g.world([z, y, x]);
            if wall(p) {
                0.6
            } else if inside(p) {
                let cell = (z / 4 * 7 + y / 4 * 3 + x / 4 * 5) % 3;
                if cell == 0 {
                    0.9
                } else {
                    0.4
                }
            } else {
                0.05
            }
        })
    }

    #[test]
    fn a_box_is_fitted_as_a_box_and_a_cylinder_as_a_cylinder() {
        let n = 64;
        let b = SampleBox {
            min: [6.0, 8.0, 4.0],
            max: [26.0, 22.0, 28.0],
        };
        let fit = fit_sample(
            &scan(n, |p| b.contains(p), |_| false),
            0.2,
            &grid(n),
            ShapeKind::Auto,
            true,
        )
        .unwrap();
        let SampleShape::Box(found) = fit.shape else {
            panic!("a box was fitted as {:?}", fit.shape)
        };
        for k in 0..3 {
            assert!((found.min[k] - b.min[k]).abs() < 0.26, "{found:?}");
            assert!((found.max[k] - b.max[k]).abs() < 0.26, "{found:?}");
        }
        assert!(fit.box_iou > 0.98 && fit.cylinder_iou < 0.9, "{fit:?}");
        let c = Cylinder {
            centre: [15.3, 16.7],
            radius: 11.0,
            z_min: 3.0,
            z_max: 29.0,
        };
        let fit = fit_sample(
            &scan(n, |p| c.contains(p), |_| false),
            0.2,
            &grid(n),
            ShapeKind::Auto,
            true,
        )
        .unwrap();
        let SampleShape::Cylinder(found) = fit.shape else {
            panic!("a cylinder was fitted as {:?}", fit.shape)
        };
        assert!((found.radius - c.radius).abs() < 0.1, "{found:?}");
        assert!(
            (found.centre[0] - c.centre[0]).abs() < 0.1
                && (found.centre[1] - c.centre[1]).abs() < 0.1
        );
        assert_eq!(fit.lateral_wall_mm, 0.0);
        assert_eq!((fit.bottom_wall_mm, fit.top_wall_mm), (0.0, 0.0));
    }

    #[test]
    fn a_container_wall_is_cut_off_touching_or_beyond_a_gap() {
        let n = 80;
        let c = Cylinder {
            centre: [20.0, 20.0],
            radius: 14.0,
            z_min: 4.0,
            z_max: 36.0,
        };
        let radial = |p: [f64; 3]| ((p[0] - 20.0).powi(2) + (p[1] - 20.0).powi(2)).sqrt();
        // Wall touching the sample: 2 mm (4 voxels) thick, longer than the sample.
        let touching = |p: [f64; 3]| {
            let r = radial(p);
            r > 14.0 && r <= 16.0 && p[2] > 2.0 && p[2] < 38.0
        };
        let inside = |p: [f64; 3]| c.contains(p);
        let fit = fit_sample(
            &scan(n, inside, touching),
            0.2,
            &grid(n),
            ShapeKind::Auto,
            true,
        )
        .unwrap();
        let SampleShape::Cylinder(found) = fit.shape else {
            panic!("{:?}", fit.shape)
        };
        assert!((found.radius - 14.0).abs() < 0.5, "{fit:?}");
        assert!((fit.lateral_wall_mm - 2.0).abs() < 0.5, "{fit:?}");
        // A ring beyond an air gap of 1 mm.
        let detached = |p: [f64; 3]| {
            let r = radial(p);
            r > 15.0 && r <= 17.0
        };
        let fit = fit_sample(
            &scan(n, inside, detached),
            0.2,
            &grid(n),
            ShapeKind::Auto,
            true,
        )
        .unwrap();
        let SampleShape::Cylinder(found) = fit.shape else {
            panic!("{:?}", fit.shape)
        };
        assert!((found.radius - 14.0).abs() < 0.5, "{fit:?}");
        assert_eq!(fit.ignored_footprint_pieces, 1);
        assert_eq!(fit.lateral_wall_mm, 0.0);
        // A container floor under the sample: 3 mm thick.
        let floor = |p: [f64; 3]| radial(p) <= 14.0 && p[2] > 1.0 && p[2] <= 4.0;
        let fit = fit_sample(
            &scan(n, inside, floor),
            0.2,
            &grid(n),
            ShapeKind::Cylinder,
            true,
        )
        .unwrap();
        let (lo, hi) = fit.shape.z_range();
        assert!((fit.bottom_wall_mm - 3.0).abs() < 0.6, "{fit:?}");
        assert_eq!(fit.top_wall_mm, 0.0);
        assert!((lo - 4.0).abs() < 0.6 && (hi - 36.0).abs() < 0.3, "{fit:?}");
    }
}
