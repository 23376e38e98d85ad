//! Pores (air voids) inside the sample as a phase of their own: where the denoised
//! scan is at the air level, and how far such a void extends.
//!
//! Air is the darkest phase in both contrasts, but the level that bounds a pore
//! depends on what surrounds it. Towards the mortar the boundary is at half the
//! air/mortar step. In neutron contrast the aggregates are darker than the mortar
//! and that half level is near the aggregates' own grey value, so a pore found by it
//! alone would run into any aggregate it touches. So a pore is first its core, the
//! voxels below half the step to the darker solid phase (holding a voxel within a
//! quarter of that step of the air: hysteresis, as for particles). The core is
//! then grown by at most [`PORE_GROWTH_VOX`] layers up to the pore's boundary with
//! the mortar; where the aggregates are darker than the mortar, only into voxels
//! with mortar within two voxels: the ramp towards the mortar, not an aggregate's
//! skin.

use ndarray::{Array3, Zip};

use super::boundary::isophote_curvature;
use super::classes::PhaseClasses;
use super::hysteresis::keep_seeded;
use super::options::Polarity;
use crate::model::zone;

/// Layers a pore's core grows by to reach its boundary: the levels are about one
/// blur length apart, a voxel or so in a reconstructed scan.
pub const PORE_GROWTH_VOX: usize = 2;

/// Voxels of the sample's inner zone that are pore, from the denoised `values`, the
/// Gaussian `guide` (for the curvature of the boundaries), the fitted `classes`,
/// the scan's air level and the measured edge blur in voxels.
///
/// The boundary towards the mortar is placed as the particles' is: a blurred convex
/// body's true surface is not at half contrast but at 0.5 - 0.2 blur (k1 + k2) of
/// the way into it (see `curvature_corrected_extent`), so a pore of three voxels'
/// radius found at half contrast would lose a quarter of its volume.
pub fn pore_mask(
    values: &Array3<f32>,
    guide: &Array3<f32>,
    zones: &Array3<u8>,
    classes: &PhaseClasses,
    air_level: f64,
    blur_vox: Option<f64>,
) -> Array3<bool> {
    let mortar = classes.mortar.mean;
    let darker_solid = mortar.min(classes.aggregate.mean);
    let core_level = air_level + 0.5 * (darker_solid - air_level);
    let seed_level = air_level + 0.25 * (darker_solid - air_level);
    let mut pores = Zip::from(values)
        .and(zones)
        .par_map_collect(|&v, &z| z == zone::INNER && f64::from(v) < core_level);
    keep_seeded(&mut pores, values, Polarity::Dark, seed_level, None, None);
    let step = mortar - air_level;
    let blur = blur_vox.unwrap_or(0.0);
    let mortar_level = classes.half_level() as f32;
    let aggregates_darker = darker_solid < mortar;
    let (nz, ny, nx) = values.dim();
    let allowed = Zip::indexed(values)
        .and(zones)
        .par_map_collect(|(z, y, x), &v, &zn| {
            if zn != zone::INNER {
                return false;
            }
            // How far the voxel is from the mortar towards the air.
            let f = (mortar - f64::from(v)) / step;
            if f < 0.25 {
                return false;
            }
            let level = isophote_curvature(guide, None, [z, y, x], [nz, ny, nx], 0.1 * step)
                .map_or(0.5, |k| (0.5 - 0.2 * blur * k).clamp(0.25, 0.5));
            if f < level {
                return false;
            }
            // Where the aggregates are darker than the mortar, only the ramp towards
            // the mortar: mortar within two voxels, not an aggregate's skin.
            !aggregates_darker || {
                let brighter = |d: [isize; 3]| {
                    let q = [z as isize + d[0], y as isize + d[1], x as isize + d[2]];
                    let inside = q
                        .iter()
                        .zip([nz, ny, nx])
                        .all(|(&i, n)| i >= 0 && (i as usize) < n);
                    inside && values[[q[0] as usize, q[1] as usize, q[2] as usize]] > mortar_level
                };
                (1..=2).any(|k| {
                    [
                        [k, 0, 0],
                        [-k, 0, 0],
                        [0, k, 0],
                        [0, -k, 0],
                        [0, 0, k],
                        [0, 0, -k],
                    ]
                    .into_iter()
                    .any(brighter)
                })
            }
        });
    grow_within(&mut pores, |q| allowed[q], PORE_GROWTH_VOX);
    pores
}

/// Grows `mask` by up to `steps` 6-neighbour layers into voxels where `allowed`.
fn grow_within(mask: &mut Array3<bool>, allowed: impl Fn([usize; 3]) -> bool + Sync, steps: usize) {
    let (nz, ny, nx) = mask.dim();
    for _ in 0..steps {
        let layer = Zip::indexed(&*mask).par_map_collect(|(z, y, x), &m| {
            !m && allowed([z, y, x]) && {
                let at = |dz: isize, dy: isize, dx: isize| {
                    let (zz, yy, xx) = (z as isize + dz, y as isize + dy, x as isize + dx);
                    zz >= 0
                        && yy >= 0
                        && xx >= 0
                        && (zz as usize) < nz
                        && (yy as usize) < ny
                        && (xx as usize) < nx
                        && mask[[zz as usize, yy as usize, xx as usize]]
                };
                at(-1, 0, 0)
                    || at(1, 0, 0)
                    || at(0, -1, 0)
                    || at(0, 1, 0)
                    || at(0, 0, -1)
                    || at(0, 0, 1)
            }
        });
        if !layer.iter().any(|&g| g) {
            break;
        }
        Zip::from(&mut *mask)
            .and(&layer)
            .par_for_each(|m, &g| *m |= g);
    }
}

/// Voxels within `steps` 6-neighbour layers of `mask` (the mask included).
pub fn near(mask: &Array3<bool>, steps: usize) -> Array3<bool> {
    let mut out = mask.clone();
    grow_within(&mut out, |_| true, steps);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imageops::classes::GreyClass;

    fn classes(aggregate: f64) -> PhaseClasses {
        let g = |mean| GreyClass {
            mean,
            sigma: 0.02,
            weight: 0.3,
        };
        PhaseClasses {
            pores: g(0.05),
            mortar: g(0.75),
            aggregate: g(aggregate),
        }
    }

    fn radius(z: usize, y: usize, x: usize) -> f32 {
        ((z as f32 - 12.0).powi(2) + (y as f32 - 12.0).powi(2) + (x as f32 - 9.0).powi(2)).sqrt()
    }

    /// A dark ball of radius 4 (blurred over two voxels) in mortar, cut by an
    /// aggregate slab from x = 12 on.
    fn scene(aggregate: f32) -> (Array3<f32>, Array3<u8>) {
        let n = 24;
        let values = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let r = radius(z, y, x);
            if x >= 12 {
                aggregate
            } else {
                // air inside, a two-voxel ramp to the mortar at r = 4 +- 1
                let f = ((r - 3.0) / 2.0).clamp(0.0, 1.0);
                0.05 + f * 0.70
            }
        });
        let zones = Array3::from_elem((n, n, n), zone::INNER);
        (values, zones)
    }

    #[test]
    fn a_pore_reaches_half_the_step_to_the_mortar_and_stops_at_a_dark_aggregate() {
        // Neutron contrast (aggregate 0.38, just below half the air/mortar step) and
        // x-ray contrast (aggregate brighter than the mortar).
        for aggregate in [0.38f32, 1.1] {
            let (values, zones) = scene(aggregate);
            let pores = pore_mask(
                &values,
                &values,
                &zones,
                &classes(f64::from(aggregate)),
                0.05,
                None,
            );
            // The ramp crosses half the air/mortar step at r = 4.
            let count = pores.iter().filter(|&&p| p).count();
            let ball =
                Array3::from_shape_fn(pores.dim(), |(z, y, x)| x < 12 && radius(z, y, x) < 4.0)
                    .iter()
                    .filter(|&&b| b)
                    .count();
            assert!(
                count.abs_diff(ball) * 10 <= ball,
                "aggregate {aggregate}: {count} pore voxels for a half ball of {ball}"
            );
            // The aggregate slab is never pore, even where it is darker than half the
            // air/mortar step.
            assert!(pores.slice(ndarray::s![.., .., 12..]).iter().all(|&p| !p));
        }
    }

    #[test]
    fn a_dark_aggregate_without_air_is_no_pore() {
        let values = Array3::from_elem((8, 8, 8), 0.40f32);
        let zones = Array3::from_elem((8, 8, 8), zone::INNER);
        let pores = pore_mask(&values, &values, &zones, &classes(0.40), 0.05, None);
        assert!(pores.iter().all(|&p| !p));
    }
}
