//! Matching particles by their largest overlaps on the common grid: 1:1, merged,
//! split or unmatched.

use super::*;

/// Best partner and the overlap counts of each particle with the other side's.
pub(super) struct Overlaps {
    /// Cells of each particle on each side.
    pub(super) size_a: Vec<u64>,
    pub(super) size_b: Vec<u64>,
    /// (particle of A, particle of B) -> shared cells.
    pub(super) shared: HashMap<(u32, u32), u64>,
}

impl Overlaps {
    pub(super) fn new(grid_a: &[u32], grid_b: &[u32], na: usize, nb: usize) -> Self {
        let mut size_a = vec![0u64; na];
        let mut size_b = vec![0u64; nb];
        let mut shared = HashMap::new();
        for (&a, &b) in grid_a.iter().zip(grid_b) {
            if a >= 2 {
                size_a[(a - 2) as usize] += 1;
            }
            if b >= 2 {
                size_b[(b - 2) as usize] += 1;
            }
            if a >= 2 && b >= 2 {
                *shared.entry((a - 2, b - 2)).or_insert(0) += 1;
            }
        }
        Overlaps {
            size_a,
            size_b,
            shared,
        }
    }

    /// Per particle of one side, the partner with the largest overlap (ties: the
    /// smaller index) and that overlap.
    pub(super) fn best(&self, a_side: bool) -> Vec<Option<(u32, u64)>> {
        let n = if a_side {
            self.size_a.len()
        } else {
            self.size_b.len()
        };
        let mut best: Vec<Option<(u32, u64)>> = vec![None; n];
        let mut entries: Vec<(&(u32, u32), &u64)> = self.shared.iter().collect();
        entries.sort_unstable();
        for (&(a, b), &count) in entries {
            let (me, other) = if a_side { (a, b) } else { (b, a) };
            let slot = &mut best[me as usize];
            if slot.is_none_or(|(o, c)| count > c || (count == c && other < o)) {
                *slot = Some((other, count));
            }
        }
        best
    }

    pub(super) fn iou(&self, a: u32, b: u32) -> f64 {
        let shared = self.shared.get(&(a, b)).copied().unwrap_or(0) as f64;
        let union = (self.size_a[a as usize] + self.size_b[b as usize]) as f64 - shared;
        if union > 0.0 {
            shared / union
        } else {
            0.0
        }
    }
}

/// Counts matched, merged, split and unmatched particles of one side, given the
/// mutual matches.
pub(super) fn classify(
    best_here: &[Option<(u32, u64)>],
    best_there: &[Option<(u32, u64)>],
    size_here: &[u64],
    size_there: &[u64],
    matched: &[bool],
) -> MatchCounts {
    // Particles of the other side holding the larger part of each of ours.
    let majority_here: Vec<Option<u32>> = best_here
        .iter()
        .zip(size_here)
        .map(|(b, &s)| b.filter(|(_, c)| 2 * c > s).map(|(o, _)| o))
        .collect();
    let mut holders: HashMap<u32, usize> = HashMap::new();
    for o in majority_here.iter().flatten() {
        *holders.entry(*o).or_default() += 1;
    }
    // Ours that hold the larger part of two or more of theirs.
    let mut held: HashMap<u32, usize> = HashMap::new();
    for (b, &s) in best_there.iter().zip(size_there) {
        if let Some((me, c)) = b {
            if 2 * c > s {
                *held.entry(*me).or_default() += 1;
            }
        }
    }
    let mut counts = MatchCounts::default();
    for (i, m) in majority_here.iter().enumerate() {
        if matched[i] {
            counts.matched += 1;
        } else if held.get(&(i as u32)).is_some_and(|&n| n >= 2) {
            counts.split += 1;
        } else if m.is_some_and(|o| holders[&o] >= 2) {
            counts.merged += 1;
        } else {
            counts.unmatched += 1;
        }
    }
    counts
}

/// The 1:1 matches: particles that are each other's best overlap with an IoU of
/// at least `min_iou`, and which particles of each side are matched.
pub(super) fn matched_pairs(
    overlaps: &Overlaps,
    best_a: &[Option<(u32, u64)>],
    best_b: &[Option<(u32, u64)>],
    (pa, pb): (&Particles, &Particles),
    min_iou: f64,
) -> (Vec<ParticlePair>, Vec<bool>, Vec<bool>) {
    let mut matched_a = vec![false; pa.keys.len()];
    let mut matched_b = vec![false; pb.keys.len()];
    let mut pairs = Vec::new();
    for (i, best) in best_a.iter().enumerate() {
        let Some((j, _)) = *best else { continue };
        if best_b[j as usize].map(|(k, _)| k) != Some(i as u32) {
            continue;
        }
        let iou = overlaps.iou(i as u32, j);
        if iou < min_iou {
            continue;
        }
        matched_a[i] = true;
        matched_b[j as usize] = true;
        let (va, vb) = (pa.volume[i], pb.volume[j as usize]);
        let d = sub(pb.centroid[j as usize], pa.centroid[i]);
        pairs.push(ParticlePair {
            region_a: pa.keys[i].0,
            piece_a: pa.keys[i].1,
            region_b: pb.keys[j as usize].0,
            piece_b: pb.keys[j as usize].1,
            volume_a_mm3: va,
            volume_b_mm3: vb,
            volume_difference: if va > 0.0 { (vb - va) / va } else { 0.0 },
            centroid_distance_mm: dot(d, d).sqrt(),
            iou,
        });
    }
    (pairs, matched_a, matched_b)
}
