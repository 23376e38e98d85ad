//! The three phases inside a sample (pores, mortar, aggregates) as a Gaussian mixture
//! of its grey-value histogram. Unlike Otsu, a mixture does not need two separated
//! peaks: a low-contrast aggregate phase that is only a shoulder of the mortar's peak
//! is still its own component, and a tail of dark pores has a component of its own
//! instead of dragging the aggregate threshold towards it. The histogram should be
//! of voxels inside phases, not on their boundaries (see [`super::segment`]): voxels
//! that straddle two phases widen a component and move its mean.

use serde::Serialize;

use crate::shared::histogram::Histogram;

/// One phase's grey values: a normal distribution and its share of the voxels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GreyClass {
    pub mean: f64,
    pub sigma: f64,
    pub weight: f64,
}

impl GreyClass {
    /// Weighted density at `x`.
    pub(super) fn density(&self, x: f64) -> f64 {
        let z = (x - self.mean) / self.sigma;
        self.weight * (-0.5 * z * z).exp() / (self.sigma * (2.0 * std::f64::consts::PI).sqrt())
    }
}

/// The fitted phases inside the sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PhaseClasses {
    /// Pores (and voids), anchored at the air level of the scan.
    pub pores: GreyClass,
    /// The more populous of the two solid phases.
    pub mortar: GreyClass,
    pub aggregate: GreyClass,
}

impl PhaseClasses {
    /// Density of phase `k` (0 pores, 1 mortar, 2 aggregate) and of all, at `x`.
    fn densities(&self, k: usize, x: f64) -> (f64, f64) {
        let d = [self.pores, self.mortar, self.aggregate].map(|g| g.density(x));
        (d[k], d.iter().sum())
    }

    /// Aggregates brighter than the mortar.
    pub fn aggregate_brighter(&self) -> bool {
        self.aggregate.mean > self.mortar.mean
    }

    /// The level halfway between mortar and aggregate: where a blurred boundary
    /// between them is, whatever the blur.
    pub fn half_level(&self) -> f64 {
        0.5 * (self.mortar.mean + self.aggregate.mean)
    }

    /// The mortar and aggregate means moved together so that their half level is
    /// `half_level`, their contrast kept.
    pub fn centred_on(&self, half_level: f64) -> PhaseClasses {
        let shift = half_level - self.half_level();
        let mut moved = *self;
        moved.mortar.mean += shift;
        moved.aggregate.mean += shift;
        moved
    }

    /// Posterior probability that a voxel of value `x` is aggregate.
    pub fn aggregate_posterior(&self, x: f64) -> f64 {
        let (a, total) = self.densities(2, x);
        if total > 0.0 {
            a / total
        } else {
            // Far in a tail: the nearer mean decides.
            f64::from(u8::from(
                (x - self.aggregate.mean).abs() < (x - self.mortar.mean).abs(),
            ))
        }
    }

    /// Posterior probability that a voxel of value `x` is mortar.
    pub fn mortar_posterior(&self, x: f64) -> f64 {
        let (m, total) = self.densities(1, x);
        if total > 0.0 {
            m / total
        } else {
            0.0
        }
    }

    /// The value between the mortar and aggregate means where a voxel becomes
    /// aggregate with posterior `p` (bisection: the posterior rises monotonically
    /// from the mortar's mean to the aggregate's). `p` = 0.5 is where the two
    /// weighted likelihoods cross.
    pub fn aggregate_level(&self, p: f64) -> f64 {
        let (mut lo, mut hi) = (self.mortar.mean, self.aggregate.mean);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.aggregate_posterior(mid) < p {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Whether mortar and aggregates are two peaks: Ashman's D, the contrast over
    /// the root mean square of their deviations, is 2 or more. A single peak split
    /// in two by the fit has less, as the seed's real x-ray scan read with darker
    /// aggregates has (0.85, against 2.4 read the right way).
    pub fn is_bimodal(&self) -> bool {
        let (m, a) = (self.mortar, self.aggregate);
        let rms = (0.5 * (m.sigma * m.sigma + a.sigma * a.sigma)).sqrt();
        (a.mean - m.mean).abs() >= 2.0 * rms
    }

    /// Aggregate/mortar contrast in units of the mortar's deviation.
    pub fn separation(&self) -> f64 {
        (self.aggregate.mean - self.mortar.mean).abs() / self.mortar.sigma
    }
}

/// Fits pores, mortar and aggregates to a histogram of the values inside the sample
/// by expectation-maximisation. The pore component's mean is held at `air_level`
/// (pores are air), so it cannot wander off to model part of a solid phase. The
/// aggregates are sought on the side of the mortar `brighter` says (true: above
/// it), or on both and the likelier fit kept. Returns None for a histogram with too
/// few voxels or a single value, or no second solid phase on the side asked for.
pub fn fit_phases(h: &Histogram, air_level: f64, brighter: Option<bool>) -> Option<PhaseClasses> {
    fit_phases_from(h, Some(air_level), brighter, None)
}

/// [`fit_phases`] with the aggregates' starting level given, e.g. a refit of the
/// same scan after denoising: its phases are where the first fit found them, and
/// its narrower mortar peak has a tail that the first fit's start rule (the
/// fullest bin beyond three of the mortar's deviations) would take instead of a
/// sparse aggregate phase. Without `air_level` (no air in view) no pore phase is
/// fitted: its weight is 0.
pub(super) fn fit_phases_from(
    h: &Histogram,
    air_level: Option<f64>,
    brighter: Option<bool>,
    aggregate_start: Option<f64>,
) -> Option<PhaseClasses> {
    let n = h.counts.len();
    let total: f64 = h.counts.iter().map(|&c| c as f64).sum();
    let width = (h.hi - h.lo) / n as f64;
    if total < 100.0 || width <= 0.0 {
        return None;
    }
    let x: Vec<f64> = (0..n).map(|i| h.lo + (i as f64 + 0.5) * width).collect();
    let c: Vec<f64> = h.counts.iter().map(|&c| c as f64).collect();
    // The mortar starts at the histogram's mode (smoothed over a few bins).
    let smoothed: Vec<f64> = (0..n)
        .map(|i| c[i.saturating_sub(2)..(i + 3).min(n)].iter().sum())
        .collect();
    let mode = (0..n).max_by(|&a, &b| smoothed[a].total_cmp(&smoothed[b]).then(b.cmp(&a)))?;
    let mode_value = x[mode];
    let half = 0.5 * smoothed[mode];
    let lo_edge = (0..mode).rev().find(|&i| smoothed[i] < half).unwrap_or(0);
    let hi_edge = (mode..n).find(|&i| smoothed[i] < half).unwrap_or(n - 1);
    let sigma0 = ((x[hi_edge] - x[lo_edge]) / 2.355).max(width);
    let floor = width.max(1e-9 * (h.hi - h.lo).abs());
    // Inside pores (their flat voxels) the value is the air's; the component stays
    // narrow so that it cannot take a dark aggregate phase.
    let pore_start = match air_level {
        Some(air) => GreyClass {
            mean: air,
            sigma: (0.1 * (mode_value - air).abs()).max(floor),
            weight: 0.02,
        },
        None => GreyClass {
            mean: h.lo,
            sigma: floor,
            weight: 0.0,
        },
    };
    let mortar_start = GreyClass {
        mean: mode_value,
        sigma: sigma0,
        weight: 0.6,
    };
    let mut best: Option<(f64, [GreyClass; 3])> = None;
    let pore_side = pore_start.mean < mode_value;
    let sides: &[bool] = match brighter {
        Some(true) => &[true],
        Some(false) => &[false],
        None => &[true, false],
    };
    for &brighter in sides {
        // The aggregate starts at the highest bin more than three deviations of the
        // mode away on its side (a second peak, or the shoulder of the first), and
        // when darker, above the midpoint to the pores.
        let mid = 0.5 * (pore_start.mean + mode_value);
        let start = (0..n)
            .filter(|&i| {
                if brighter {
                    x[i] > mode_value + 3.0 * sigma0
                } else {
                    x[i] < mode_value - 3.0 * sigma0
                        && (air_level.is_none() || (x[i] > mid) == pore_side)
                }
            })
            .max_by(|&a, &b| smoothed[a].total_cmp(&smoothed[b]).then(b.cmp(&a)))
            .filter(|&i| smoothed[i] > 0.0)
            .map(|i| x[i]);
        let Some(start) = aggregate_start.or(start) else {
            continue;
        };
        let mut k = [
            pore_start,
            mortar_start,
            GreyClass {
                mean: start,
                sigma: sigma0,
                weight: 0.38,
            },
        ];
        let ll = expectation_maximisation(&x, &c, total, &mut k, floor, pore_start.sigma);
        if ll.is_finite() && best.as_ref().is_none_or(|b| ll > b.0) {
            best = Some((ll, k));
        }
    }
    let (_, [pores, a, b]) = best?;
    // With the side given, the component started there is the aggregate, whatever
    // its share (a granular packing's grains are the majority); else the less
    // populous solid phase.
    let (mortar, aggregate) = match brighter {
        Some(side) if (b.mean > a.mean) != side => return None,
        Some(_) => (a, b),
        None if a.weight >= b.weight => (a, b),
        None => (b, a),
    };
    Some(PhaseClasses {
        pores,
        mortar,
        aggregate,
    })
}

/// EM on binned values; the first component (the pores) keeps its mean and its
/// deviation stays below `pore_sigma_cap`, so that it cannot widen to take a solid
/// phase; started with weight 0, it stays out. Returns the final log likelihood
/// per voxel.
fn expectation_maximisation(
    x: &[f64],
    c: &[f64],
    total: f64,
    k: &mut [GreyClass; 3],
    sigma_floor: f64,
    pore_sigma_cap: f64,
) -> f64 {
    let first = usize::from(k[0].weight == 0.0);
    let mut previous = f64::NEG_INFINITY;
    let mut ll = previous;
    for _ in 0..500 {
        let mut sums = [[0.0f64; 3]; 3]; // per component: weight, first, second moment
        ll = 0.0;
        for (&xi, &ci) in x.iter().zip(c) {
            if ci == 0.0 {
                continue;
            }
            let d = k.map(|g| g.density(xi));
            let s: f64 = d.iter().sum();
            if s <= 0.0 {
                continue;
            }
            ll += ci * s.ln();
            for j in 0..3 {
                let r = ci * d[j] / s;
                sums[j][0] += r;
                sums[j][1] += r * xi;
                sums[j][2] += r * xi * xi;
            }
        }
        ll /= total;
        for j in first..3 {
            let [w, m1, m2] = sums[j];
            if w <= 1e-9 * total {
                k[j].weight = 1e-9;
                continue;
            }
            let mean = if j == 0 { k[0].mean } else { m1 / w };
            let var = (m2 / w - 2.0 * mean * m1 / w + mean * mean).max(0.0);
            let sigma = var.sqrt().max(sigma_floor);
            k[j] = GreyClass {
                mean,
                sigma: if j == 0 {
                    sigma.min(pore_sigma_cap.max(sigma_floor))
                } else {
                    sigma
                },
                weight: w / total,
            };
        }
        if (ll - previous).abs() < 1e-10 {
            break;
        }
        previous = ll;
    }
    ll
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A histogram of the given classes, sampled exactly (expected counts).
    fn mixture(classes: &[GreyClass], lo: f64, hi: f64, bins: usize, voxels: f64) -> Histogram {
        let width = (hi - lo) / bins as f64;
        let counts = (0..bins)
            .map(|i| {
                let x = lo + (i as f64 + 0.5) * width;
                let d: f64 = classes.iter().map(|g| g.density(x)).sum();
                (d * width * voxels).round() as u64
            })
            .collect();
        Histogram { lo, hi, counts }
    }

    fn class(mean: f64, sigma: f64, weight: f64) -> GreyClass {
        GreyClass {
            mean,
            sigma,
            weight,
        }
    }

    #[test]
    fn a_shoulder_is_found_as_its_own_phase_with_pores_apart() {
        // Aggregates 0.045 above the mortar with a deviation of 0.012: one peak with a
        // shoulder; 3 % dark pores.
        let truth = [
            class(0.05, 0.06, 0.03),
            class(0.50, 0.012, 0.60),
            class(0.545, 0.012, 0.37),
        ];
        let h = mixture(&truth, 0.0, 0.7, 1024, 1e7);
        let fit = fit_phases(&h, 0.05, None).unwrap();
        assert!(fit.aggregate_brighter(), "{fit:?}");
        assert!((fit.mortar.mean - 0.50).abs() < 0.002, "{fit:?}");
        assert!((fit.aggregate.mean - 0.545).abs() < 0.002, "{fit:?}");
        assert!((fit.aggregate.weight - 0.37).abs() < 0.02, "{fit:?}");
        assert!((fit.pores.weight - 0.03).abs() < 0.01, "{fit:?}");
        let crossing = fit.aggregate_level(0.5);
        assert!(crossing > 0.50 && crossing < 0.545, "{crossing}");
        assert!((fit.half_level() - 0.5225).abs() < 0.002);
    }

    #[test]
    fn darker_aggregates_between_pores_and_mortar() {
        let truth = [
            class(0.05, 0.05, 0.02),
            class(0.75, 0.02, 0.62),
            class(0.40, 0.02, 0.36),
        ];
        let h = mixture(&truth, 0.0, 0.9, 512, 1e6);
        let fit = fit_phases(&h, 0.05, None).unwrap();
        assert!(!fit.aggregate_brighter(), "{fit:?}");
        assert!((fit.aggregate.mean - 0.40).abs() < 0.005, "{fit:?}");
        assert!((fit.mortar.mean - 0.75).abs() < 0.005, "{fit:?}");
        assert!(fit.separation() > 10.0);
    }

    #[test]
    fn too_few_voxels_fit_nothing() {
        let h = Histogram {
            lo: 0.0,
            hi: 1.0,
            counts: vec![1; 10],
        };
        assert!(fit_phases(&h, 0.0, None).is_none());
    }
}
