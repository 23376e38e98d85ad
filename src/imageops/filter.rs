//! Denoising filters: the Gaussian inside the sample (normalised convolution) and the 3D median.

use ndarray::{Array3, Axis, Zip};

use crate::model::{Grid, SampleShape};
use crate::shared::gaussian::blur_in_place;
use rayon::iter::IndexedParallelIterator;
use rayon::prelude::*;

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
    let input = input.as_standard_layout();
    let data = input.as_slice().expect("standard layout");
    out.axis_iter_mut(Axis(0))
        .into_par_iter()
        .enumerate()
        .for_each(|(z, mut slice)| {
            let clamp = |v: i64, n: usize| v.clamp(0, n as i64 - 1) as usize;
            let mut window = Vec::with_capacity(offsets.len());
            // Rows of each offset's (dz, dy) for this output row, edges replicated.
            let mut rows: Vec<&[f32]> = Vec::with_capacity(offsets.len());
            for y in 0..ny {
                rows.clear();
                rows.extend(offsets.iter().map(|d| {
                    let start = (clamp(z as i64 + d[0], nz) * ny + clamp(y as i64 + d[1], ny)) * nx;
                    &data[start..start + nx]
                }));
                if radius == 1 && nx > 2 + LANES {
                    // Lanes of consecutive x away from the x edges; the last group
                    // ends at nx - 2 and may overlap the one before.
                    for x in [0, nx - 1] {
                        median_by_selection(&rows, &offsets, x, nx, &mut window, &mut slice, y);
                    }
                    let last = nx - 1 - LANES;
                    for x in (1..last).step_by(LANES).chain([last]) {
                        let m = median19_lanes(&rows, &offsets, x);
                        for (l, v) in m.iter().enumerate() {
                            slice[[y, x + l]] = *v;
                        }
                    }
                } else {
                    for x in 0..nx {
                        median_by_selection(&rows, &offsets, x, nx, &mut window, &mut slice, y);
                    }
                }
            }
        });
    out
}

const LANES: usize = 8;

/// The median of one voxel's window by selection (any radius), x edges replicated.
fn median_by_selection(
    rows: &[&[f32]],
    offsets: &[[i64; 3]],
    x: usize,
    nx: usize,
    window: &mut Vec<f32>,
    slice: &mut ndarray::ArrayViewMut2<f32>,
    y: usize,
) {
    window.clear();
    for (row, d) in rows.iter().zip(offsets) {
        window.push(row[(x as i64 + d[2]).clamp(0, nx as i64 - 1) as usize]);
    }
    let mid = window.len() / 2;
    let (_, m, _) = window.select_nth_unstable_by(mid, f32::total_cmp);
    slice[[y, x]] = *m;
}

type Lanes = [f32; LANES];

/// The compare-exchanges of forgetful selection of the median of 19 values in
/// slots 0..19, and the slot that ends up holding it: of the first 11 values the
/// smallest and the largest cannot be the median of 19, so both are dropped and the
/// next value joins, until one is left.
const FORGETFUL19: ([(usize, usize); 99], usize) = {
    let mut pairs = [(0, 0); 99];
    let mut set = [0usize; 11];
    let mut k = 0;
    while k < 11 {
        set[k] = k;
        k += 1;
    }
    let (mut len, mut next, mut n) = (11, 11, 0);
    loop {
        // Minimum to set[0], maximum to set[len - 1].
        let mut i = 1;
        while i < len {
            pairs[n] = (set[0], set[i]);
            n += 1;
            i += 1;
        }
        let mut i = 1;
        while i + 1 < len {
            pairs[n] = (set[i], set[len - 1]);
            n += 1;
            i += 1;
        }
        if len == 3 {
            break (pairs, set[1]);
        }
        let mut i = 0;
        while i + 2 < len {
            set[i] = set[i + 1];
            i += 1;
        }
        len -= 2;
        set[len] = next;
        len += 1;
        next += 1;
    }
};

/// Medians of the 19-voxel windows of `LANES` consecutive voxels from `x` (all at
/// least one voxel from the x edges) by the fixed network [`FORGETFUL19`]: lane-wise
/// min and max only, which the compiler vectorises.
fn median19_lanes(rows: &[&[f32]], offsets: &[[i64; 3]], x: usize) -> Lanes {
    let mut v: [Lanes; 19] = std::array::from_fn(|k| {
        let start = (x as i64 + offsets[k][2]) as usize;
        rows[k][start..start + LANES]
            .try_into()
            .expect("LANES values")
    });
    let (pairs, median) = FORGETFUL19;
    for (a, b) in pairs {
        let (p, q) = (v[a], v[b]);
        let mut low = p;
        let mut high = q;
        for l in 0..LANES {
            low[l] = if q[l] < p[l] { q[l] } else { p[l] };
            high[l] = if q[l] < p[l] { p[l] } else { q[l] };
        }
        v[a] = low;
        v[b] = high;
    }
    v[median]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The median of every window, straight from the definition.
    fn reference(input: &Array3<f32>, radius: i64) -> Array3<f32> {
        let (nz, ny, nx) = input.dim();
        Array3::from_shape_fn((nz, ny, nx), |(z, y, x)| {
            let mut w = Vec::new();
            for dz in -radius..=radius {
                for dy in -radius..=radius {
                    for dx in -radius..=radius {
                        if dz * dz + dy * dy + dx * dx > radius * radius + radius.min(1) {
                            continue;
                        }
                        let c = |v: i64, n: usize| v.clamp(0, n as i64 - 1) as usize;
                        w.push(
                            input[[
                                c(z as i64 + dz, nz),
                                c(y as i64 + dy, ny),
                                c(x as i64 + dx, nx),
                            ]],
                        );
                    }
                }
            }
            w.sort_by(f32::total_cmp);
            w[w.len() / 2]
        })
    }

    #[test]
    fn median_equals_the_definition_with_ties_and_edges() {
        let mut state = 12345u64;
        for (shape, levels) in [
            ((5, 7, 29), 1000.0),
            ((4, 3, 40), 4.0),
            ((3, 2, 9), 50.0),
            ((6, 5, 3), 7.0),
        ] {
            let input = Array3::from_shape_fn(shape, |_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 33) as f64 / (1u64 << 31) as f64 * levels).floor() as f32
            });
            for radius in [1, 2] {
                assert_eq!(
                    median_filter(&input, radius),
                    reference(&input, radius as i64),
                    "{shape:?} r {radius}"
                );
            }
        }
    }
}
