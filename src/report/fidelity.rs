//! Fidelity of labels to a reference (the phantom's truth): 1:1 matches by IoU,
//! merges, splits and misses.

use std::collections::HashMap;

use ndarray::{Array3, Zip};
use serde::Serialize;

/// How well predicted particle labels reproduce reference (truth) particles.
#[derive(Debug, Clone, Serialize)]
pub struct LabelMatch {
    /// Reference particles considered.
    pub reference: usize,
    /// Matched 1:1: IoU >= 0.6 with a label whose best reference is this particle.
    pub matched: usize,
    /// Covered, with at least half their volume, by a label that also covers at least
    /// half of another scored reference particle.
    pub merged: usize,
    /// Split: at least two labels each hold at least 20 % of the particle.
    pub split: usize,
    /// No label holds half of the particle.
    pub missed: usize,
    pub median_iou: f64,
    /// Of the 1:1 matches, the median of (label volume - reference volume) /
    /// reference volume (positive: particles come out too large), and the median of
    /// its absolute value.
    pub median_volume_error: f64,
    pub median_abs_volume_error: f64,
}

/// The predicted particle label (>= 2) holding most of reference particle `label`.
pub fn dominant_label(reference: &Array3<u32>, predicted: &Array3<u32>, label: u32) -> Option<u32> {
    let mut counts: HashMap<u32, u64> = HashMap::new();
    Zip::from(reference).and(predicted).for_each(|&r, &p| {
        if r == label && p >= 2 {
            *counts.entry(p).or_insert(0) += 1;
        }
    });
    counts
        .into_iter()
        .max_by_key(|&(l, c)| (c, std::cmp::Reverse(l)))
        .map(|(l, _)| l)
}

/// Compares particle labels (>= 2 in both volumes); `include` selects the reference
/// particles to score (e.g. those above the sieve size).
pub fn match_labels(
    reference: &Array3<u32>,
    predicted: &Array3<u32>,
    include: impl Fn(u32) -> bool,
) -> LabelMatch {
    let mut overlap: HashMap<(u32, u32), u64> = HashMap::new();
    let mut ref_size: HashMap<u32, u64> = HashMap::new();
    let mut pred_size: HashMap<u32, u64> = HashMap::new();
    Zip::from(reference).and(predicted).for_each(|&r, &p| {
        if r >= 2 {
            *ref_size.entry(r).or_insert(0) += 1;
        }
        if p >= 2 {
            *pred_size.entry(p).or_insert(0) += 1;
        }
        if r >= 2 && p >= 2 {
            *overlap.entry((r, p)).or_insert(0) += 1;
        }
    });
    let mut by_ref: HashMap<u32, Vec<(u32, u64)>> = HashMap::new();
    let mut by_pred: HashMap<u32, Vec<(u32, u64)>> = HashMap::new();
    for (&(r, p), &o) in &overlap {
        by_ref.entry(r).or_default().push((p, o));
        by_pred.entry(p).or_default().push((r, o));
    }
    let best = |list: Option<&Vec<(u32, u64)>>| {
        list.and_then(|l| {
            l.iter()
                .max_by_key(|&&(id, o)| (o, std::cmp::Reverse(id)))
                .copied()
        })
    };
    let mut refs: Vec<u32> = ref_size.keys().copied().filter(|&r| include(r)).collect();
    refs.sort_unstable();
    let (mut matched, mut merged, mut split, mut missed) = (0, 0, 0, 0);
    let mut ious = Vec::with_capacity(refs.len());
    let mut volume_errors = Vec::new();
    for &r in &refs {
        let size = ref_size[&r];
        let Some((p, o)) = best(by_ref.get(&r)) else {
            missed += 1;
            ious.push(0.0);
            continue;
        };
        let iou = o as f64 / (size + pred_size[&p] - o) as f64;
        ious.push(iou);
        if 2 * o < size {
            missed += 1;
        }
        if iou >= 0.6 && best(by_pred.get(&p)).map(|b| b.0) == Some(r) {
            matched += 1;
            volume_errors.push((pred_size[&p] as f64 - size as f64) / size as f64);
        }
        if 2 * o >= size
            && by_pred[&p]
                .iter()
                .any(|&(other, oo)| other != r && include(other) && 2 * oo >= ref_size[&other])
        {
            merged += 1;
        }
        if by_ref[&r].iter().filter(|&&(_, oo)| 5 * oo >= size).count() >= 2 {
            split += 1;
        }
    }
    ious.sort_by(f64::total_cmp);
    let median_iou = if ious.is_empty() {
        0.0
    } else {
        ious[ious.len() / 2]
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let median_abs_volume_error = median(volume_errors.iter().map(|e| e.abs()).collect());
    LabelMatch {
        reference: refs.len(),
        matched,
        merged,
        split,
        missed,
        median_iou,
        median_volume_error: median(volume_errors),
        median_abs_volume_error,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_matches_merges_splits_and_misses() {
        let mut reference = Array3::<u32>::from_elem((1, 4, 12), 1);
        let mut predicted = reference.clone();
        for x in 0..3 {
            for y in 0..4 {
                reference[[0, y, x]] = 2; // matched
                predicted[[0, y, x]] = 5;
                reference[[0, y, x + 3]] = 3; // merged with 4 into one label
                reference[[0, y, x + 6]] = 4;
                predicted[[0, y, x + 3]] = 6;
                predicted[[0, y, x + 6]] = 6;
                reference[[0, y, x + 9]] = 7; // split in two
                predicted[[0, y, x + 9]] = if y < 2 { 8 } else { 9 };
            }
        }
        let m = match_labels(&reference, &predicted, |_| true);
        assert_eq!(
            (m.reference, m.matched, m.merged, m.split, m.missed),
            (4, 1, 2, 1, 0)
        );
        let m = match_labels(&reference, &predicted, |r| r != 4);
        assert_eq!(
            m.merged, 0,
            "a merge with an unscored particle is not counted"
        );
    }
}
