//! The report's three orthogonal mid-slices: the scan with the fitted sample's
//! outline, and the labels over it.

use ndarray::{Array2, Axis};
use serde::{Deserialize, Serialize};

use super::picture::{mix, shade, Palette, Picture, Rgb};
use crate::error::Result;
use crate::model::{Grid, LabelVolume, SampleShape, Volume, MATRIX_LABEL, OUTSIDE_LABEL};

/// Pixels along the longer side of a slice picture: small scans are enlarged so
/// that a voxel shows, large ones reduced so that the page stays light.
const SLICE_PIXELS: f64 = 420.0;
const OUTLINE: Rgb = [255, 215, 0];

/// The scan's mid-slices, kept before the imaging frees the scan.
#[derive(Debug, Clone)]
pub struct GreySlices {
    grid: Grid,
    /// Normal to z (`[y, x]`), to y (`[z, x]`) and to x (`[z, y]`).
    planes: [Array2<f32>; 3],
}

impl GreySlices {
    pub fn of(scan: &Volume<f32>) -> GreySlices {
        let mid = scan.grid.shape.map(|n| n / 2);
        let plane = |axis: usize| scan.data.index_axis(Axis(axis), mid[axis]).to_owned();
        GreySlices {
            grid: scan.grid,
            planes: [plane(0), plane(1), plane(2)],
        }
    }

    /// The grey values mapped to 0..255 between the 0.5th and 99.5th percentiles
    /// of the three slices, so that neither offset nor gain changes the picture.
    fn window(&self) -> (f32, f32) {
        let mut values: Vec<f32> = self
            .planes
            .iter()
            .flat_map(|p| p.iter().copied())
            .filter(|v| v.is_finite())
            .collect();
        if values.is_empty() {
            return (0.0, 1.0);
        }
        values.sort_by(f32::total_cmp);
        let at = |q: f64| values[((values.len() - 1) as f64 * q).round() as usize];
        let (lo, hi) = (at(0.005), at(0.995));
        (lo, if hi > lo { hi } else { lo + 1.0 })
    }
}

/// One slice: where it is, and its two pictures (PNG, base64).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SliceFigure {
    pub title: String,
    pub width: usize,
    pub height: usize,
    pub scan_png: String,
    pub labels_png: String,
}

/// A slice's geometry: which world axes run across and up the picture, and where
/// the slice lies on the third. World axes are 0 x, 1 y, 2 z.
struct SliceFrame {
    across: usize,
    up: usize,
    normal: usize,
    at_mm: f64,
    width: usize,
    height: usize,
    /// Rows run down the world axis (z-normal: y down, as the scan's rows) or up it.
    rows_down: bool,
}

impl SliceFrame {
    fn new(grid: &Grid, normal_index_axis: usize) -> SliceFrame {
        // Index axes are [z, y, x]; world axis of index axis a is 2 - a.
        let normal = 2 - normal_index_axis;
        let (across, up, rows_down) = match normal {
            2 => (0, 1, true),
            1 => (0, 2, false),
            _ => (1, 2, false),
        };
        let extent = |w: usize| grid.shape[2 - w] as f64 * grid.spacing[w];
        let scale = SLICE_PIXELS / extent(across).max(extent(up)).max(f64::MIN_POSITIVE);
        let mid = grid.shape[normal_index_axis] / 2;
        SliceFrame {
            across,
            up,
            normal,
            at_mm: grid.origin[normal] + mid as f64 * grid.spacing[normal],
            width: ((extent(across) * scale).round() as usize).max(1),
            height: ((extent(up) * scale).round() as usize).max(1),
            rows_down,
        }
    }

    /// The world point at the centre of pixel (i, j).
    fn world(&self, grid: &Grid, i: usize, j: usize) -> [f64; 3] {
        let along = |w: usize, t: f64| {
            let n = grid.shape[2 - w] as f64;
            grid.origin[w] + (t * n - 0.5) * grid.spacing[w]
        };
        let v = (j as f64 + 0.5) / self.height as f64;
        let mut p = [0.0; 3];
        p[self.across] = along(self.across, (i as f64 + 0.5) / self.width as f64);
        p[self.up] = along(self.up, if self.rows_down { v } else { 1.0 - v });
        p[self.normal] = self.at_mm;
        p
    }
}

/// The voxel of `grid` nearest to world point `p`, as `[z, y, x]` (clamped).
fn voxel(grid: &Grid, p: [f64; 3]) -> [usize; 3] {
    let index = |w: usize| {
        ((p[w] - grid.origin[w]) / grid.spacing[w])
            .round()
            .clamp(0.0, (grid.shape[2 - w] - 1) as f64) as usize
    };
    [index(2), index(1), index(0)]
}

/// The three slices' pictures. `labels` may be on another grid than the scan
/// (each picture samples both at the same world points).
pub fn slice_figures(
    grey: &GreySlices,
    labels: &LabelVolume,
    sample: Option<&SampleShape>,
    palette: &Palette,
) -> Result<Vec<SliceFigure>> {
    let (lo, hi) = grey.window();
    let names = ["z", "y", "x"];
    let planes = ["xy", "xz", "yz"];
    (0..3)
        .map(|axis| {
            let frame = SliceFrame::new(&grey.grid, axis);
            let (w, h) = (frame.width, frame.height);
            let mut inside = vec![true; w * h];
            let mut label = vec![OUTSIDE_LABEL; w * h];
            let mut scan = Picture::new(w, h, [0, 0, 0]);
            for j in 0..h {
                for i in 0..w {
                    let p = frame.world(&grey.grid, i, j);
                    let [z, y, x] = voxel(&grey.grid, p);
                    let (r, c) = match axis {
                        0 => (y, x),
                        1 => (z, x),
                        _ => (z, y),
                    };
                    let g = ((grey.planes[axis][[r, c]] - lo) / (hi - lo) * 255.0).clamp(0.0, 255.0)
                        as u8;
                    scan.set(i, j, [g; 3]);
                    let [lz, ly, lx] = voxel(&labels.grid, p);
                    label[j * w + i] = labels.data[[lz, ly, lx]];
                    inside[j * w + i] = sample.is_none_or(|s| s.contains(p));
                }
            }
            let mut overlay = scan.clone();
            for j in 0..h {
                for i in 0..w {
                    let l = label[j * w + i];
                    let g = scan.get(i, j);
                    let c = match l {
                        OUTSIDE_LABEL => shade(g, 0.35),
                        MATRIX_LABEL => mix(g, palette.colour(l), 0.25),
                        _ => mix(g, palette.colour(l), 0.6),
                    };
                    overlay.set(i, j, c);
                }
            }
            draw_edges(&mut overlay, &label, |a, b| a != b, |c| shade(c, 0.3));
            draw_edges(&mut scan, &inside, |a, b| a != b, |_| OUTLINE);
            draw_edges(&mut overlay, &inside, |a, b| a != b, |_| OUTLINE);
            let at = frame.at_mm;
            Ok(SliceFigure {
                title: format!(
                    "{} = {at:.2} mm ({} plane, slice {} of {})",
                    names[axis],
                    planes[axis],
                    grey.grid.shape[axis] / 2 + 1,
                    grey.grid.shape[axis]
                ),
                width: w,
                height: h,
                scan_png: scan.to_png_base64()?,
                labels_png: overlay.to_png_base64()?,
            })
        })
        .collect()
}

/// Recolours (with `paint`) every pixel whose value `differs` from its right or
/// lower neighbour's.
fn draw_edges<T: Copy>(
    picture: &mut Picture,
    values: &[T],
    differs: impl Fn(T, T) -> bool,
    paint: impl Fn(Rgb) -> Rgb,
) {
    let (w, h) = (picture.width, picture.height);
    for j in 0..h {
        for i in 0..w {
            let v = values[j * w + i];
            let edge = (i + 1 < w && differs(v, values[j * w + i + 1]))
                || (j + 1 < h && differs(v, values[(j + 1) * w + i]));
            if edge {
                let c = paint(picture.get(i, j));
                picture.set(i, j, c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Cylinder;
    use ndarray::Array3;

    #[test]
    fn the_slices_show_the_labels_and_the_sample_where_they_are() {
        // 40 x 20 x 10 voxels (x, y, z) of 0.5 mm: a particle in one half of x.
        let grid = Grid::new([10, 20, 40], [0.5, 0.5, 0.5]);
        let grey = Volume::new(
            grid,
            Array3::from_shape_fn((10, 20, 40), |(_, _, x)| x as f32),
        );
        let labels = Volume::new(
            grid,
            Array3::from_shape_fn((10, 20, 40), |(_, _, x)| if x < 20 { 2 } else { 1 }),
        );
        let sample = SampleShape::Cylinder(Cylinder {
            centre: [9.75, 4.75],
            radius: 4.0,
            z_min: 0.0,
            z_max: 4.5,
        });
        let figures = slice_figures(
            &GreySlices::of(&grey),
            &labels,
            Some(&sample),
            &Palette::default(),
        )
        .unwrap();
        assert_eq!(figures.len(), 3);
        // The xy slice is twice as wide as high, the world's proportions.
        assert_eq!((figures[0].width, figures[0].height), (420, 210));
        // The yz slice (normal x) is 20 by 10 voxels: 420 by 210 pixels.
        assert_eq!((figures[2].width, figures[2].height), (420, 210));
        assert!(figures[0]
            .title
            .starts_with("z = 2.50 mm (xy plane, slice 6 of 10)"));
    }

    #[test]
    fn a_pixel_maps_to_the_voxel_under_it() {
        let grid = Grid::new([10, 20, 40], [0.5, 0.5, 0.5]);
        let frame = SliceFrame::new(&grid, 0);
        // The top-left pixel is voxel (y 0, x 0), the bottom-right (y 19, x 39).
        assert_eq!(voxel(&grid, frame.world(&grid, 0, 0)), [5, 0, 0]);
        assert_eq!(
            voxel(&grid, frame.world(&grid, frame.width - 1, frame.height - 1)),
            [5, 19, 39]
        );
        // Across z (the xz slice), the top row is the highest z.
        let frame = SliceFrame::new(&grid, 1);
        assert_eq!(voxel(&grid, frame.world(&grid, 0, 0))[0], 9);
    }
}
