//! Exact Euclidean distance transform (separable, Felzenszwalb-Huttenlocher), in mm.

use ndarray::{Array3, ArrayViewMut1, Axis};
use rayon::prelude::*;

/// Exact Euclidean distance transform: for every `true` voxel, the distance in mm
/// to the nearest `false` voxel centre, with anisotropic `spacing` `(x, y, z)`.
/// `false` voxels get 0. Beyond the array there is no background (as in
/// scipy.ndimage.distance_transform_edt). A mask with no `false` voxel gives
/// `f32::INFINITY` everywhere.
///
/// Felzenszwalb and Huttenlocher's separable algorithm: one lower envelope of
/// parabolas per line and axis (a two-scan pass along x first), lines in parallel;
/// each line is computed in f64, squared distances are stored as f32.
pub fn distance_transform(mask: &Array3<bool>, spacing: [f64; 3]) -> Array3<f32> {
    let (nz, ny, nx) = mask.dim();
    // Squared distances in mm^2, f32 to halve the memory; each line is computed in f64.
    let mut sq = Array3::<f32>::zeros((nz, ny, nx));
    // Along x: distance to the nearest background voxel of the row, by two scans.
    let wx = spacing[0];
    sq.axis_iter_mut(Axis(0))
        .into_par_iter()
        .zip(mask.axis_iter(Axis(0)))
        .for_each(|(mut out, m)| {
            for (mut row, mrow) in out.rows_mut().into_iter().zip(m.rows()) {
                let mut last: Option<usize> = None;
                for x in 0..nx {
                    if !mrow[x] {
                        last = Some(x);
                    }
                    row[x] = last.map_or(f32::INFINITY, |l| (((x - l) as f64 * wx).powi(2)) as f32);
                }
                let mut next: Option<usize> = None;
                for x in (0..nx).rev() {
                    if !mrow[x] {
                        next = Some(x);
                    }
                    if let Some(n) = next {
                        let d = (((n - x) as f64 * wx).powi(2)) as f32;
                        if d < row[x] {
                            row[x] = d;
                        }
                    }
                }
            }
        });
    // Along y and z: lower envelopes of parabolas.
    for axis in [1usize, 0] {
        let w = spacing[2 - axis];
        transform_axis(&mut sq, axis, w * w);
    }
    sq.par_mapv_inplace(f32::sqrt);
    sq
}

fn transform_axis(data: &mut Array3<f32>, axis: usize, w2: f64) {
    let outer = if axis == 0 { 1 } else { 0 };
    let inner_axis = if axis > outer { axis - 1 } else { axis };
    data.axis_iter_mut(Axis(outer))
        .into_par_iter()
        .for_each(|mut part| {
            let mut scratch = Scratch::default();
            for lane in part.lanes_mut(Axis(inner_axis)) {
                envelope(lane, w2, &mut scratch);
            }
        });
}

#[derive(Default)]
struct Scratch {
    f: Vec<f64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

/// d(p) = min_q w2 (p - q)^2 + f(q) over one line.
fn envelope(mut lane: ArrayViewMut1<f32>, w2: f64, s: &mut Scratch) {
    let n = lane.len();
    s.f.clear();
    s.f.extend(lane.iter().map(|&v| f64::from(v)));
    if s.f.iter().all(|v| v.is_infinite()) {
        return;
    }
    s.v.clear();
    s.z.clear();
    // Parabola q: w2 (p - q)^2 + f(q); only finite ones take part.
    let intersect = |f: &[f64], q: usize, r: usize| -> f64 {
        ((f[q] + w2 * (q * q) as f64) - (f[r] + w2 * (r * r) as f64))
            / (2.0 * w2 * (q as f64 - r as f64))
    };
    for q in 0..n {
        if s.f[q].is_infinite() {
            continue;
        }
        while let Some(&r) = s.v.last() {
            let x = intersect(&s.f, q, r);
            if x <= *s.z.last().unwrap() {
                s.v.pop();
                s.z.pop();
            } else {
                break;
            }
        }
        let start = match s.v.last() {
            Some(&r) => intersect(&s.f, q, r),
            None => f64::NEG_INFINITY,
        };
        s.v.push(q);
        s.z.push(start);
    }
    let mut k = 0;
    for p in 0..n {
        while k + 1 < s.v.len() && s.z[k + 1] < p as f64 {
            k += 1;
        }
        let q = s.v[k];
        let d = p as f64 - q as f64;
        lane[p] = (w2 * d * d + s.f[q]) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_force(mask: &Array3<bool>, spacing: [f64; 3]) -> Array3<f32> {
        let bg: Vec<(usize, usize, usize)> = mask
            .indexed_iter()
            .filter(|(_, &m)| !m)
            .map(|(i, _)| i)
            .collect();
        Array3::from_shape_fn(mask.dim(), |(z, y, x)| {
            if !mask[[z, y, x]] {
                return 0.0;
            }
            bg.iter()
                .map(|&(bz, by, bx)| {
                    let dz = (z as f64 - bz as f64) * spacing[2];
                    let dy = (y as f64 - by as f64) * spacing[1];
                    let dx = (x as f64 - bx as f64) * spacing[0];
                    dz * dz + dy * dy + dx * dx
                })
                .fold(f64::INFINITY, f64::min)
                .sqrt() as f32
        })
    }

    #[test]
    fn equals_brute_force_on_random_anisotropic_volumes() {
        let mut state = 12345u64;
        for trial in 0..20 {
            let shape = (3 + trial % 5, 4 + trial % 7, 5 + trial % 3);
            let density = 0.05 + 0.04 * (trial % 10) as f64;
            let mask = Array3::from_shape_fn(shape, |_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 33) as f64 / (1u64 << 31) as f64) > density
            });
            let spacing = [0.7, 1.3, 2.1];
            let fast = distance_transform(&mask, spacing);
            let slow = brute_force(&mask, spacing);
            if mask.iter().all(|&m| m) {
                assert!(fast.iter().all(|v| v.is_infinite()));
                continue;
            }
            for (a, b) in fast.iter().zip(slow.iter()) {
                assert!(
                    (a - b).abs() <= 1e-5 * b.max(1.0),
                    "trial {trial}: {a} vs {b}"
                );
            }
        }
    }
}
