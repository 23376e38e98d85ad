//! Fitting the sample: its footprint, and the cylinder or box that covers it better,
//! less a container wall.

use std::collections::VecDeque;

use ndarray::{Array2, Array3, Axis};
use rayon::prelude::*;
use serde::Serialize;

use super::container::container_wall;
use super::options::ShapeKind;
use crate::model::{Cylinder, Grid, SampleBox, SampleShape};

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
    /// The footprint's shape held under half of the material above the edge
    /// threshold, as in a packing of grains with air between them (the columns are
    /// air in most slices): the sample is then the box the material spans, filling
    /// the view where it reaches the volume's faces.
    pub spans_the_material: bool,
}

/// Below this share of the material inside it, the footprint's shape is not the sample.
const MIN_MATERIAL_SHARE: f64 = 0.5;
/// An index along an axis belongs to the material's box when its plane holds at least
/// this share of the fullest plane's material (which ignores noise in the air).
const MATERIAL_PLANE_SHARE: f64 = 0.1;

/// The box spanned by the planes (along each axis) that hold material.
fn material_box(values: &Array3<f32>, threshold: f32, grid: &Grid) -> Option<SampleBox> {
    let dim = values.dim();
    let mut counts = [vec![0u64; dim.0], vec![0u64; dim.1], vec![0u64; dim.2]];
    for ((z, y, x), &v) in values.indexed_iter() {
        if v > threshold {
            counts[0][z] += 1;
            counts[1][y] += 1;
            counts[2][x] += 1;
        }
    }
    let mut lo = [0usize; 3];
    let mut hi = [0usize; 3];
    for (k, c) in counts.iter().enumerate() {
        let max = *c.iter().max()?;
        if max == 0 {
            return None;
        }
        let enough = |n: &u64| *n as f64 >= MATERIAL_PLANE_SHARE * max as f64;
        lo[k] = c.iter().position(enough)?;
        hi[k] = c.iter().rposition(enough)?;
    }
    Some(SampleBox {
        min: grid.world_f(lo.map(|i| i as f64 - 0.5)),
        max: grid.world_f(hi.map(|i| i as f64 + 0.5)),
    })
}

/// The share of the material above `threshold` that lies in `shape`.
fn material_share(values: &Array3<f32>, threshold: f32, grid: &Grid, shape: &SampleShape) -> f64 {
    let (mut inside, mut all) = (0u64, 0u64);
    for ((z, y, x), &v) in values.indexed_iter() {
        if v > threshold {
            all += 1;
            inside += u64::from(shape.contains(grid.world([z, y, x])));
        }
    }
    inside as f64 / all.max(1) as f64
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

/// The box spanned by the voxels of a mask (their outer faces). Returns None for
/// an empty mask.
pub fn bounding_box(mask: &Array3<bool>, grid: &Grid) -> Option<SampleBox> {
    let mut lo = [usize::MAX; 3];
    let mut hi = [0usize; 3];
    for ((z, y, x), &inside) in mask.indexed_iter() {
        if inside {
            for (k, i) in [z, y, x].into_iter().enumerate() {
                lo[k] = lo[k].min(i);
                hi[k] = hi[k].max(i);
            }
        }
    }
    if lo[0] == usize::MAX {
        return None;
    }
    Some(SampleBox {
        min: grid.world_f(lo.map(|i| i as f64 - 0.5)),
        max: grid.world_f(hi.map(|i| i as f64 + 0.5)),
    })
}

/// Fits the sample to a grey scan: voxels above `edge_threshold` are sample, the
/// footprint gives a cylinder or a box (see [`ShapeKind`]), and a container wall is
/// recognised by its homogeneity (see [`super::container`]) and cut off if `find_wall`.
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
    let spans_the_material = kind != ShapeKind::Cylinder
        && material_share(values, threshold, grid, &outer) < MIN_MATERIAL_SHARE;
    let outer = if spans_the_material {
        SampleShape::Box(material_box(values, threshold, grid)?)
    } else {
        outer
    };
    let [lateral_wall_mm, bottom_wall_mm, top_wall_mm] = if find_wall && !spans_the_material {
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
        spans_the_material,
    })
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

    /// Balls of solid in air filling the whole volume (a packing): every column is
    /// air in most slices, so the footprint finds next to nothing; the sample is the
    /// box the material spans, the whole volume.
    #[test]
    fn a_packing_that_fills_the_view_is_the_whole_volume() {
        let n = 48;
        // Balls of 2.2 mm radius 6 mm apart, those at the faces cut by them.
        let packing = scan(
            n,
            |p| {
                let near = |c: f64| c - 6.0 * (c / 6.0).round();
                let d = [near(p[0]), near(p[1]), near(p[2])];
                d.iter().map(|e| e * e).sum::<f64>() < 2.2 * 2.2
            },
            |_| false,
        );
        let fit = fit_sample(&packing, 0.2, &grid(n), ShapeKind::Auto, true).unwrap();
        assert!(fit.spans_the_material, "{fit:?}");
        let SampleShape::Box(found) = fit.shape else {
            panic!("a box was fitted as {:?}", fit.shape)
        };
        for k in 0..3 {
            assert!(found.min[k] < 0.0 && found.max[k] > 23.5, "{found:?}");
        }
        assert_eq!(fit.lateral_wall_mm, 0.0);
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
        assert!(!fit.spans_the_material);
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
