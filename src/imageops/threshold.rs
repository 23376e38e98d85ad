//! Thresholds on histograms: Otsu, three-class Otsu, and the mean and count of each class.

use crate::shared::histogram::Histogram;

/// Otsu's threshold: the bin edge maximising the between-class variance.
pub fn otsu(h: &Histogram) -> f64 {
    let (w, m) = prefix_sums(h);
    let n = h.counts.len();
    let (total_w, total_m) = (w[n], m[n]);
    let mut best = (f64::NEG_INFINITY, 0);
    for t in 1..n {
        let (w0, w1) = (w[t], total_w - w[t]);
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (mu0, mu1) = (m[t] / w0, (total_m - m[t]) / w1);
        let between = w0 * w1 * (mu0 - mu1).powi(2);
        if between > best.0 {
            best = (between, t);
        }
    }
    h.bin_upper(best.1.max(1) - 1)
}

/// Three-class Otsu: the two thresholds `t1 < t2` maximising the between-class variance.
pub fn multi_otsu3(h: &Histogram) -> (f64, f64) {
    let (w, m) = prefix_sums(h);
    let n = h.counts.len();
    let (total_w, total_m) = (w[n], m[n]);
    let mut best = (f64::NEG_INFINITY, 1, 2);
    for t1 in 1..n - 1 {
        for t2 in t1 + 1..n {
            let ws = [w[t1], w[t2] - w[t1], total_w - w[t2]];
            let ms = [m[t1], m[t2] - m[t1], total_m - m[t2]];
            if ws.contains(&0.0) {
                continue;
            }
            let score: f64 = ws.iter().zip(&ms).map(|(w, m)| m * m / w).sum();
            if score > best.0 {
                best = (score, t1, t2);
            }
        }
    }
    (h.bin_upper(best.1 - 1), h.bin_upper(best.2 - 1))
}

/// Mean value and count of each class split by the ascending `thresholds`.
pub fn class_stats(h: &Histogram, thresholds: &[f64]) -> Vec<(f64, u64)> {
    let mut stats = vec![(0.0f64, 0u64); thresholds.len() + 1];
    let width = (h.hi - h.lo) / h.counts.len() as f64;
    for (i, &c) in h.counts.iter().enumerate() {
        let centre = h.lo + (i as f64 + 0.5) * width;
        let class = thresholds.iter().filter(|&&t| centre > t).count();
        stats[class].0 += centre * c as f64;
        stats[class].1 += c;
    }
    stats
        .iter()
        .map(|&(s, n)| (if n > 0 { s / n as f64 } else { f64::NAN }, n))
        .collect()
}

/// Cumulative weights and first moments (bin index as value) for bins `0..t`.
fn prefix_sums(h: &Histogram) -> (Vec<f64>, Vec<f64>) {
    let mut w = vec![0.0; h.counts.len() + 1];
    let mut m = vec![0.0; h.counts.len() + 1];
    for (i, &c) in h.counts.iter().enumerate() {
        w[i + 1] = w[i] + c as f64;
        m[i + 1] = m[i] + c as f64 * (i as f64 + 0.5);
    }
    (w, m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hist(counts: Vec<u64>) -> Histogram {
        Histogram {
            lo: 0.0,
            hi: counts.len() as f64,
            counts,
        }
    }

    #[test]
    fn otsu_splits_two_separated_modes() {
        let mut c = vec![0u64; 100];
        c[10..20].fill(50);
        c[70..80].fill(50);
        let t = otsu(&hist(c));
        assert!((20.0..=70.0).contains(&t), "{t}");
    }

    #[test]
    fn otsu_matches_brute_force_reference() {
        // Reference: exhaustive search of the within-class variance on raw values.
        let c: Vec<u64> = (0..64u64)
            .map(|i| (i * 37 % 11) + if (20..30).contains(&i) { 40 } else { 0 })
            .collect();
        let h = hist(c.clone());
        let t = otsu(&h);
        let values: Vec<(f64, f64)> = c
            .iter()
            .enumerate()
            .map(|(i, &n)| (i as f64 + 0.5, n as f64))
            .collect();
        let mut best = (f64::INFINITY, 0.0);
        for k in 1..64 {
            let (a, b) = values.split_at(k);
            let var = |s: &[(f64, f64)]| {
                let w: f64 = s.iter().map(|x| x.1).sum();
                if w == 0.0 {
                    return 0.0;
                }
                let mu = s.iter().map(|x| x.0 * x.1).sum::<f64>() / w;
                s.iter().map(|x| x.1 * (x.0 - mu).powi(2)).sum::<f64>()
            };
            let within = var(a) + var(b);
            if within < best.0 - 1e-9 {
                best = (within, k as f64);
            }
        }
        assert_eq!(t, best.1);
    }

    #[test]
    fn multi_otsu_finds_three_modes() {
        let mut c = vec![0u64; 120];
        for (lo, n) in [(5, 80), (50, 30), (95, 60)] {
            c[lo..lo + 10].fill(n);
        }
        let (t1, t2) = multi_otsu3(&hist(c));
        assert!((15.0..=50.0).contains(&t1), "{t1}");
        assert!((60.0..=95.0).contains(&t2), "{t2}");
    }
}
