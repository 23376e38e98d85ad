//! Histograms of grey values and their quantiles: thresholds are chosen on them,
//! `info` and the reports print and plot them.

use ndarray::{Array3, Zip};

/// A histogram of values with equal-width bins over `[lo, hi]`.
#[derive(Debug, Clone)]
pub struct Histogram {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u64>,
}

impl Histogram {
    /// The value at the upper edge of bin `i`.
    pub fn bin_upper(&self, i: usize) -> f64 {
        self.lo + (self.hi - self.lo) * (i as f64 + 1.0) / self.counts.len() as f64
    }

    /// The value below which a fraction `q` of the counts lie, at bin resolution:
    /// the lower edge of the bin holding that count.
    pub fn quantile(&self, q: f64) -> f64 {
        let total: u64 = self.counts.iter().sum();
        let target = (q * total as f64).ceil() as u64;
        let mut acc = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            acc += c;
            if acc >= target.max(1) {
                return self.lo + (self.hi - self.lo) * i as f64 / self.counts.len() as f64;
            }
        }
        self.hi
    }
}

/// The `quantiles` of a volume: exact for 8- and 16-bit data (counted per value,
/// in one pass), at the resolution of `fine` (a histogram of the same values) for
/// floats.
pub fn percentiles(
    volume: &crate::model::AnyVolume,
    fine: &Histogram,
    quantiles: &[f64],
) -> Vec<String> {
    use crate::model::AnyVolume;
    let exact = |counts: &[u64]| -> Vec<String> {
        let total: u64 = counts.iter().sum();
        quantiles
            .iter()
            .map(|&q| {
                let target = ((q * total as f64).ceil() as u64).max(1);
                let mut acc = 0;
                counts
                    .iter()
                    .position(|&c| {
                        acc += c;
                        acc >= target
                    })
                    .unwrap_or(0)
                    .to_string()
            })
            .collect()
    };
    match volume {
        AnyVolume::U8(a) => {
            let mut counts = vec![0u64; 256];
            a.iter().for_each(|&v| counts[v as usize] += 1);
            exact(&counts)
        }
        AnyVolume::U16(a) => {
            let mut counts = vec![0u64; 65536];
            a.iter().for_each(|&v| counts[v as usize] += 1);
            exact(&counts)
        }
        AnyVolume::U32(_) | AnyVolume::F32(_) => quantiles
            .iter()
            .map(|&q| format!("{:.6}", fine.quantile(q)))
            .collect(),
    }
}

/// Histogram of `values` where `mask` is true (all values when `mask` is None).
pub fn histogram(values: &Array3<f32>, mask: Option<&Array3<bool>>, bins: usize) -> Histogram {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    let mut visit = |v: f32| {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    };
    match mask {
        Some(m) => Zip::from(values).and(m).for_each(|&v, &keep| {
            if keep {
                visit(v)
            }
        }),
        None => values.iter().for_each(|&v| visit(v)),
    }
    if lo > hi {
        return Histogram {
            lo: 0.0,
            hi: 1.0,
            counts: vec![0; bins],
        };
    }
    if hi <= lo {
        hi = lo + 1.0;
    }
    let mut counts = vec![0u64; bins];
    let scale = bins as f64 / (f64::from(hi) - f64::from(lo));
    let mut add = |v: f32| {
        if v.is_finite() {
            let b = ((f64::from(v) - f64::from(lo)) * scale) as usize;
            counts[b.min(bins - 1)] += 1;
        }
    };
    match mask {
        Some(m) => Zip::from(values).and(m).for_each(|&v, &keep| {
            if keep {
                add(v)
            }
        }),
        None => values.iter().for_each(|&v| add(v)),
    }
    Histogram {
        lo: f64::from(lo),
        hi: f64::from(hi),
        counts,
    }
}
