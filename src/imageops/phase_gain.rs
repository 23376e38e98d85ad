//! The gain of a region of the sample read from its phases, not from its mean: a
//! bin richer in aggregates has a mean further from the mortar's without any gain,
//! and a flat-field correction that reads that as a gain moves the whole bin by
//! the composition (near the sample's surface, where grains pack differently than
//! inside, it shrinks or swells the cut particles by several percent). Each bin's
//! histogram is fitted with the deep sample's phases, their means scaled by one
//! gain and their shares free: the gain follows the phases' own levels, whatever
//! their mix.

use rayon::prelude::*;

use super::classes::{fit_phases, PhaseClasses};
use crate::shared::histogram::Histogram;

/// Range and resolution of the histograms, in units of the deep sample's mean
/// level above air: a fifth of a percent per bin resolves the 3.5 % contrast of a
/// low-contrast x-ray scan.
const LO: f64 = -0.25;
const HI: f64 = 2.0;
const BINS: usize = 1125;

/// Phases closer than this (their contrast over the wider one's deviation) cannot
/// tell a gain from a change of their shares: the bins' means are used instead.
const MIN_SEPARATION: f64 = 2.0;
/// Voxels a bin needs for its gain to be fitted.
const MIN_VOXELS: u64 = 200;

/// Per-bin histograms of relative levels.
pub(super) struct BinHistograms {
    counts: Vec<Vec<u64>>,
}

impl BinHistograms {
    pub fn new(bins: usize) -> BinHistograms {
        BinHistograms {
            counts: vec![vec![0; BINS]; bins],
        }
    }

    /// Counts `level` (relative to the deep mean) in bin `b`; out-of-range levels
    /// go to the end bins, where no phase is.
    pub fn add(&mut self, b: usize, level: f64) {
        if let Some(c) = self.counts.get_mut(b) {
            let i = ((level - LO) / (HI - LO) * BINS as f64).clamp(0.0, (BINS - 1) as f64);
            c[i as usize] += 1;
        }
    }

    /// Integer counts: the sum is the same in any order, so any thread count gives
    /// the same histograms.
    pub fn merge(mut self, other: BinHistograms) -> BinHistograms {
        for (a, b) in self.counts.iter_mut().zip(other.counts) {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self
    }

    pub fn histogram(&self, b: usize) -> Histogram {
        Histogram {
            lo: LO,
            hi: HI,
            counts: self.counts[b].clone(),
        }
    }

    pub fn len(&self) -> usize {
        self.counts.len()
    }
}

/// The phases of the deep sample (bin `deep`), in relative levels, when they are
/// apart enough to read gains from.
pub(super) fn reference_phases(h: &BinHistograms, deep: usize) -> Option<PhaseClasses> {
    let c = fit_phases(&h.histogram(deep), 0.0, None)?;
    let contrast = (c.aggregate.mean - c.mortar.mean).abs();
    (contrast >= MIN_SEPARATION * c.mortar.sigma.max(c.aggregate.sigma)).then_some(c)
}

/// Each bin's gain relative to `reference` (None with too few voxels), and its
/// voxel count.
pub(super) fn phase_gains(h: &BinHistograms, reference: &PhaseClasses) -> Vec<(u64, Option<f64>)> {
    (0..h.len())
        .into_par_iter()
        .map(|b| {
            let n: u64 = h.counts[b].iter().sum();
            let gain = (n >= MIN_VOXELS)
                .then(|| gain_of(&h.counts[b], reference))
                .flatten();
            (n, gain)
        })
        .collect()
}

/// Expectation-maximisation of one gain `g` and the phases' shares: the phases'
/// means are `g` times the reference's, their deviations the reference's (the
/// noise does not scale with the gain). With the responsibilities fixed, the
/// likelihood's optimum in `g` is closed-form.
fn gain_of(counts: &[u64], reference: &PhaseClasses) -> Option<f64> {
    let width = (HI - LO) / BINS as f64;
    let x: Vec<f64> = (0..BINS).map(|i| LO + (i as f64 + 0.5) * width).collect();
    let mut classes = [reference.pores, reference.mortar, reference.aggregate];
    let means = classes.map(|c| c.mean);
    let total: f64 = counts.iter().map(|&c| c as f64).sum();
    // Started at the bin's mean level over the reference's.
    let mean = counts
        .iter()
        .zip(&x)
        .map(|(&c, &xi)| c as f64 * xi)
        .sum::<f64>()
        / total;
    let reference_mean: f64 = classes.iter().map(|c| c.weight * c.mean).sum();
    let mut g = mean / reference_mean;
    if !g.is_finite() || g <= 0.0 {
        return None;
    }
    for _ in 0..200 {
        for (c, m) in classes.iter_mut().zip(means) {
            c.mean = g * m;
        }
        let (mut shares, mut numerator, mut denominator) = ([0.0f64; 3], 0.0, 0.0);
        for (&ci, &xi) in counts.iter().zip(&x) {
            if ci == 0 {
                continue;
            }
            let d = classes.map(|c| c.density(xi));
            let s: f64 = d.iter().sum();
            if s <= 0.0 {
                continue;
            }
            for k in 0..3 {
                let r = ci as f64 * d[k] / s;
                shares[k] += r;
                let precision = 1.0 / (classes[k].sigma * classes[k].sigma);
                numerator += r * xi * means[k] * precision;
                denominator += r * means[k] * means[k] * precision;
            }
        }
        if denominator <= 0.0 {
            return None;
        }
        for (c, s) in classes.iter_mut().zip(shares) {
            c.weight = (s / total).max(1e-9);
        }
        let next = numerator / denominator;
        let converged = (next - g).abs() < 1e-7 * g;
        g = next;
        if converged {
            break;
        }
    }
    (g.is_finite() && g > 0.0).then_some(g)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::imageops::classes::GreyClass;

    /// A standard normal deviate per (seed, index): Box-Muller on two splitmix64
    /// uniforms.
    pub(in crate::imageops) fn normal(seed: u64, i: u64) -> f64 {
        let uniform = |k: u64| {
            let mut z = (seed << 32 ^ i << 1 ^ k).wrapping_add(0x9e37_79b9_7f4a_7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (u, v) = (uniform(0).max(1e-300), uniform(1));
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    /// Voxels of mortar (1.0) and aggregate (0.5) at shares `aggregate`, scaled by
    /// `gain`, with noise of 0.05.
    fn bin(h: &mut BinHistograms, b: usize, gain: f64, aggregate: f64, seed: u64) {
        for i in 0..20_000u64 {
            let phase = if (i as f64) < aggregate * 20_000.0 {
                0.5
            } else {
                1.0
            };
            h.add(b, gain * phase + 0.05 * normal(seed, i));
        }
    }

    #[test]
    fn the_gain_follows_the_phases_not_the_mix() {
        let mut h = BinHistograms::new(3);
        bin(&mut h, 0, 1.0, 0.35, 1);
        // Richer in aggregate, no gain: the mean is 7 % lower.
        bin(&mut h, 1, 1.0, 0.5, 2);
        // A gain of 0.9 and poorer in aggregate.
        bin(&mut h, 2, 0.9, 0.2, 3);
        let reference = reference_phases(&h, 0).expect("apart");
        let gains = phase_gains(&h, &reference);
        let g = |b: usize| gains[b].1.unwrap() / gains[0].1.unwrap();
        assert!((g(1) - 1.0).abs() < 0.003, "{gains:?}");
        assert!((g(2) - 0.9).abs() < 0.003, "{gains:?}");
    }

    #[test]
    fn phases_too_close_give_no_reference() {
        let mut h = BinHistograms::new(1);
        for i in 0..20_000u64 {
            let phase = if i % 3 == 0 { 0.97 } else { 1.0 };
            h.add(0, phase + 0.05 * normal(4, i));
        }
        assert!(reference_phases(&h, 0).is_none());
        let one = PhaseClasses {
            pores: GreyClass {
                mean: 0.0,
                sigma: 0.01,
                weight: 0.01,
            },
            mortar: GreyClass {
                mean: 1.0,
                sigma: 0.05,
                weight: 0.6,
            },
            aggregate: GreyClass {
                mean: 0.5,
                sigma: 0.05,
                weight: 0.39,
            },
        };
        // Too few voxels: no gain.
        let mut few = BinHistograms::new(1);
        few.add(0, 1.0);
        assert_eq!(phase_gains(&few, &one)[0], (1, None));
    }
}
