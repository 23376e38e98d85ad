//! Phase masks at a level and hysteresis: pieces of a mask kept only where a
//! confident voxel, or a confident mean, seeds them.

use ndarray::{Array3, Zip};

use super::classes::PhaseClasses;
use super::container::normal_cdf;
use super::options::Polarity;
use crate::shared::components::{connected_components, Connectivity};

/// A second way for a piece to be a seed: its mean is beyond the mortar's level by
/// `z` standard errors of the mean of its voxels. A voxel of a low-contrast scan is
/// never a confident aggregate on its own, a piece of a hundred voxels is.
#[derive(Debug, Clone, Copy)]
pub(super) struct MeanSeed {
    pub mortar: f64,
    /// Deviation of the mortar's values (texture and noise).
    pub sigma: f64,
    /// Voxels per independent sample of that deviation (its correlation volume).
    pub voxels_per_sample: f64,
    pub z: f64,
}

/// Hysteresis: keeps the 6-connected pieces of `mask` that hold a voxel beyond
/// `seed_level` (a confident aggregate, or pore with [`Polarity::Dark`]) outside
/// `not_seeds`, or whose mean passes `mean_seed`; returns how many pieces were
/// dropped.
pub(super) fn keep_seeded(
    mask: &mut Array3<bool>,
    values: &Array3<f32>,
    polarity: Polarity,
    seed_level: f64,
    not_seeds: Option<&Array3<bool>>,
    mean_seed: Option<MeanSeed>,
) -> usize {
    let pieces = connected_components(mask, Connectivity::Six);
    let n = pieces.count as usize + 1;
    let mut seeded = vec![false; n];
    // Sum and count of each piece's values outside `not_seeds`.
    let mut sums = vec![(0.0f64, 0u64); n];
    Zip::indexed(&pieces.ids)
        .and(values)
        .for_each(|q, &id, &v| {
            let excluded = not_seeds.is_some_and(|n| n[q]);
            if id != 0 && !excluded {
                seeded[id as usize] |= is_aggregate(v, polarity, seed_level);
                let s = &mut sums[id as usize];
                s.0 += f64::from(v);
                s.1 += 1;
            }
        });
    if let Some(m) = mean_seed {
        for (seed, &(sum, count)) in seeded.iter_mut().zip(&sums).skip(1) {
            if count > 0 {
                let error = m.sigma / (count as f64 / m.voxels_per_sample).max(1.0).sqrt();
                let level = match polarity {
                    Polarity::Dark => m.mortar - m.z * error,
                    Polarity::Bright => m.mortar + m.z * error,
                };
                *seed |= is_aggregate((sum / count as f64) as f32, polarity, level);
            }
        }
    }
    Zip::from(mask).and(&pieces.ids).par_for_each(|m, &id| {
        if id != 0 && !seeded[id as usize] {
            *m = false;
        }
    });
    seeded[1..].iter().filter(|&&s| !s).count()
}

/// The standard normal quantile of `p` in (0, 1), by bisection of its distribution.
pub(super) fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-10.0f64, 10.0f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Clears `mask` where `other` holds.
pub(super) fn remove_from(mask: &mut Array3<bool>, other: &Array3<bool>) {
    Zip::from(mask).and(other).par_for_each(|m, &o| *m &= !o);
}

/// Voxels of `solid` on the aggregate side of `threshold`.
pub(super) fn aggregate_mask(
    values: &Array3<f32>,
    solid: &Array3<bool>,
    polarity: Polarity,
    threshold: f64,
) -> Array3<bool> {
    Zip::from(values)
        .and(solid)
        .par_map_collect(|&v, &s| s && is_aggregate(v, polarity, threshold))
}

pub(super) fn is_aggregate(v: f32, polarity: Polarity, threshold: f64) -> bool {
    match polarity {
        Polarity::Dark => f64::from(v) < threshold,
        Polarity::Bright => f64::from(v) > threshold,
    }
}
/// Hysteresis of the particle mask from confident seeds: a voxel that is aggregate
/// with posterior `confidence`, or a piece whose mean is confidently not mortar.
pub(super) struct Seeding {
    pub classes: PhaseClasses,
    pub confidence: f64,
    /// Sigma in voxels of the smoothing the values had.
    pub smoothing: f64,
    pub polarity: Polarity,
}

impl Seeding {
    /// Keeps the seeded pieces of `particle`; returns how many were dropped.
    pub fn keep_seeded(
        &self,
        particle: &mut Array3<bool>,
        values: &Array3<f32>,
        not_seeds: Option<&Array3<bool>>,
    ) -> usize {
        let c = self.classes;
        // The values' correlation volume: that of a Gaussian of the smoothing they
        // had, (2 sqrt(pi) s)^3 voxels.
        let mean_seed = MeanSeed {
            mortar: c.mortar.mean,
            sigma: c.mortar.sigma,
            voxels_per_sample: (2.0 * std::f64::consts::PI.sqrt() * self.smoothing)
                .powi(3)
                .max(1.0),
            z: normal_quantile(self.confidence),
        };
        keep_seeded(
            particle,
            values,
            self.polarity,
            c.aggregate_level(self.confidence),
            not_seeds,
            Some(mean_seed),
        )
    }
}
