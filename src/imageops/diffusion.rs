//! Edge-preserving denoising by anisotropic diffusion, and the noise statistics that
//! set its strength.
//!
//! The conductance across each voxel face falls with the difference of a
//! Gaussian-smoothed guide image across it (Catté, Lions, Morel and Coll's
//! regularised Perona-Malik diffusion). At low contrast the voxel-to-voxel steps at
//! a particle boundary are no larger than the noise's, so a filter that judges edges
//! on the raw values (Perona-Malik itself, a bilateral filter) cannot tell them
//! apart; on the guide they stand out, and the diffusion then averages along
//! boundaries rather than across them. Non-local means would also work, but by its
//! operation count (a 3^3 patch over a 5^3 search window against 8 steps of 6
//! neighbours) it costs about 70 times more per voxel, which matters at 512^3.

use ndarray::{Array3, Axis};
use rayon::prelude::*;

use crate::model::zone;

/// Time step of the explicit scheme: below the 1/6 stability limit of the 3D
/// six-neighbour Laplacian for conductances up to 1.
const DT: f32 = 1.0 / 7.0;

/// Steps of diffusion that smooth a flat region like a Gaussian of `sigma` voxels
/// (diffusion for time t equals a Gaussian of sigma sqrt(2 t)).
pub fn diffusion_steps(sigma: f64) -> usize {
    (sigma * sigma / (2.0 * f64::from(DT))).ceil().max(0.0) as usize
}

/// Diffuses `values` for `steps` steps inside the sample (`zones` other than
/// OUTSIDE; nothing flows across the sample's surface). The conductance of a face
/// is `1 / (1 + (dg / edge)^2)` where `dg` is the difference of `guide` across it.
/// Deterministic: every step reads only the previous one.
pub fn anisotropic_diffusion(
    values: Array3<f32>,
    guide: &Array3<f32>,
    zones: &Array3<u8>,
    edge: f32,
    steps: usize,
) -> Array3<f32> {
    let (nz, ny, nx) = values.dim();
    let mut current = values.as_standard_layout().into_owned();
    if steps == 0 || nz * ny * nx == 0 {
        return current;
    }
    let guide = guide.as_standard_layout();
    let zones = zones.as_standard_layout();
    let g = guide.as_slice().expect("standard layout");
    let inside_zone = zones.as_slice().expect("standard layout");
    let inv_edge2 = 1.0 / (edge * edge).max(f32::MIN_POSITIVE);
    let conductance = |a: usize, b: usize| {
        let d = g[a] - g[b];
        1.0 / (1.0 + d * d * inv_edge2)
    };
    let plane = ny * nx;
    let mut next = current.clone();
    for _ in 0..steps {
        let previous = current.as_slice().expect("standard layout");
        next.axis_iter_mut(Axis(0))
            .into_par_iter()
            .enumerate()
            .for_each(|(z, mut slice)| {
                let out = slice.as_slice_mut().expect("standard layout");
                for y in 0..ny {
                    for x in 0..nx {
                        let i = z * plane + y * nx + x;
                        let v = previous[i];
                        if inside_zone[i] == zone::OUTSIDE {
                            out[y * nx + x] = v;
                            continue;
                        }
                        let mut flux = 0.0f32;
                        let mut add = |j: usize| {
                            if inside_zone[j] != zone::OUTSIDE {
                                flux += conductance(i, j) * (previous[j] - v);
                            }
                        };
                        if x > 0 {
                            add(i - 1);
                        }
                        if x + 1 < nx {
                            add(i + 1);
                        }
                        if y > 0 {
                            add(i - nx);
                        }
                        if y + 1 < ny {
                            add(i + nx);
                        }
                        if z > 0 {
                            add(i - plane);
                        }
                        if z + 1 < nz {
                            add(i + plane);
                        }
                        out[y * nx + x] = v + DT * flux;
                    }
                }
            });
        std::mem::swap(&mut current, &mut next);
    }
    current
}

/// Robust deviation (1.4826 times the median absolute deviation) of `values` where
/// `select` holds, from at most about two million voxels taken at a fixed stride.
/// None if fewer than 50 voxels are selected. Deterministic for any thread count.
pub fn robust_sigma(
    values: &Array3<f32>,
    select: impl Fn(usize, usize, usize) -> bool + Sync,
) -> Option<f64> {
    robust_deviation(values.dim(), |z, y, x| {
        select(z, y, x).then(|| values[[z, y, x]])
    })
}

/// Robust deviation of the differences of `values` across x-faces where `select`
/// holds on both sides: the noise of a smoothed image as the diffusion sees it.
pub fn robust_step_sigma(
    values: &Array3<f32>,
    select: impl Fn(usize, usize, usize) -> bool + Sync,
) -> Option<f64> {
    let nx = values.dim().2;
    robust_deviation(values.dim(), |z, y, x| {
        (x + 1 < nx && select(z, y, x) && select(z, y, x + 1))
            .then(|| values[[z, y, x + 1]] - values[[z, y, x]])
    })
}

fn robust_deviation(
    dim: (usize, usize, usize),
    sample: impl Fn(usize, usize, usize) -> Option<f32> + Sync,
) -> Option<f64> {
    let mut picked = strided_sample(dim, sample)?;
    let median = median_of(&mut picked);
    let mut deviations: Vec<f32> = picked.iter().map(|&v| (v - median).abs()).collect();
    Some(1.4826 * f64::from(median_of(&mut deviations)))
}

/// The `q` quantile of the values `sample` gives, from a strided sample of voxels.
pub(super) fn quantile_of(
    dim: (usize, usize, usize),
    q: f64,
    sample: impl Fn(usize, usize, usize) -> Option<f32> + Sync,
) -> Option<f32> {
    let mut picked = strided_sample(dim, sample)?;
    let k = ((q * picked.len() as f64) as usize).min(picked.len() - 1);
    Some(*picked.select_nth_unstable_by(k, f32::total_cmp).1)
}

/// The values `sample` gives at about two million voxels of a fixed stride, in
/// raster order; None if fewer than 50.
fn strided_sample(
    (nz, ny, nx): (usize, usize, usize),
    sample: impl Fn(usize, usize, usize) -> Option<f32> + Sync,
) -> Option<Vec<f32>> {
    let stride = (nz * ny * nx / 2_000_000).max(1);
    let picked: Vec<f32> = (0..nz)
        .into_par_iter()
        .map(|z| {
            let mut out = Vec::new();
            let first = z * ny * nx;
            // The voxels of this slice whose raster index is a multiple of the stride.
            let mut i = first.div_ceil(stride) * stride;
            while i < first + ny * nx {
                let (y, x) = ((i - first) / nx, (i - first) % nx);
                out.extend(sample(z, y, x));
                i += stride;
            }
            out
        })
        .flatten()
        .collect();
    (picked.len() >= 50).then_some(picked)
}

fn median_of(v: &mut [f32]) -> f32 {
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f32::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shared::gaussian::gaussian_blur;

    /// A noisy step (left half 0, right half 1) in a cube.
    fn noisy_step(n: usize, noise: f32) -> Array3<f32> {
        let mut state = 12345u64;
        Array3::from_shape_fn((n, n, n), |(_, _, x)| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
            f32::from(u8::from(x >= n / 2)) + noise * u * 12f32.sqrt()
        })
    }

    #[test]
    fn diffusion_smooths_flat_regions_and_keeps_the_step() {
        let n = 32;
        let v = noisy_step(n, 0.2);
        let zones = Array3::from_elem((n, n, n), zone::INNER);
        let guide = gaussian_blur(&v, [1.0; 3]);
        let sigma_in = robust_sigma(&v, |_, _, x| x < n / 2 - 3).unwrap();
        let steps = robust_step_sigma(&guide, |_, _, x| x < n / 2 - 3).unwrap();
        let d = anisotropic_diffusion(v.clone(), &guide, &zones, (3.0 * steps) as f32, 8);
        let sigma_out = robust_sigma(&d, |_, _, x| x < n / 2 - 3).unwrap();
        assert!(sigma_out < 0.35 * sigma_in, "{sigma_in} -> {sigma_out}");
        // The step stays sharp: the voxels next to it keep most of the contrast,
        // where a Gaussian of the same strength loses a third of it.
        let mean_at = |a: &Array3<f32>, x: usize| {
            a.index_axis(Axis(2), x)
                .iter()
                .map(|&v| f64::from(v))
                .sum::<f64>()
                / (n * n) as f64
        };
        let kept = mean_at(&d, n / 2) - mean_at(&d, n / 2 - 1);
        let blurred = gaussian_blur(&v, [1.5; 3]);
        let gauss = mean_at(&blurred, n / 2) - mean_at(&blurred, n / 2 - 1);
        assert!(
            kept > 0.8 && kept > gauss + 0.15,
            "{kept} vs Gaussian {gauss}"
        );
        // Nothing flows out of the sample.
        let mut zones = zones;
        zones.index_axis_mut(Axis(0), 0).fill(zone::OUTSIDE);
        let d = anisotropic_diffusion(v.clone(), &guide, &zones, 0.1, 4);
        assert_eq!(d.index_axis(Axis(0), 0), v.index_axis(Axis(0), 0));
    }

    #[test]
    fn diffusion_time_matches_a_gaussian() {
        assert_eq!(diffusion_steps(0.0), 0);
        assert_eq!(diffusion_steps(1.5), 8);
    }
}
