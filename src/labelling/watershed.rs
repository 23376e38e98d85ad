//! Watershed of the distance map by flooding from its maxima, with the h rule (the
//! markers of the h-maxima transform) and the neck rule.

use ndarray::Array3;
use rayon::prelude::*;

use crate::shared::components::Components;

/// Separates touching particles: flooding of the distance map from its maxima
/// (voxels in decreasing distance, 6-connected). Where two basins meet, they stay
/// apart only if both peaks rise at least `h_mm` above the meeting level (the
/// saddle); otherwise the lower one joins the higher. This keeps exactly the maxima
/// whose dynamic is at least `h`, i.e. the markers of the h-maxima transform, and it
/// is the merge rule "saddle within h of the smaller peak" applied during flooding.
///
/// `neck_ratio` adds the shape's word: two basins also stay apart where the saddle
/// is below `neck_ratio` times the smaller peak, i.e. where the neck between them is
/// narrower than that fraction of the smaller grain's inscribed radius (two grains
/// touching at a small contact), however little the peak rises above it. 0 turns
/// it off; a noisy maximum on one grain has a saddle close to its peak (ratio near 1)
/// and still merges.
///
/// Deterministic: a level floods breadth first from the basins above it (a voxel
/// where basins meet joins the one with the higher peak, then the older one), and
/// what none reaches starts a basin per plateau.
///
/// The particle voxels are those with a positive distance (the distance map of
/// the particle mask is 0 exactly off it), so the mask itself need not be kept.
pub fn watershed(distance: &Array3<f32>, h_mm: f32, neck_ratio: f32) -> Components {
    let (nz, ny, nx) = distance.dim();
    let n = nz * ny * nx;
    assert!(
        n < u32::MAX as usize,
        "volume too large for 32-bit voxel indices"
    );
    let dist = distance.as_slice().expect("standard layout");
    let order = flooding_order(dist);
    let mut flood = Flood {
        dist,
        basin_of: vec![UNSEEN; n],
        parent: Vec::new(),
        peak: Vec::new(),
        neighbours: Neighbours6 { nz, ny, nx },
        h_mm,
        neck_ratio,
        queue: std::collections::VecDeque::new(),
    };
    let mut start = 0;
    while start < order.len() {
        let level = dist[order[start] as usize];
        let end = start
            + order[start..]
                .iter()
                .take_while(|&&i| dist[i as usize].to_bits() == level.to_bits())
                .count();
        flood.flood_from_basins(&order[start..end], level);
        flood.new_maxima(&order[start..end], level);
        start = end;
    }
    let (ids, count) = flood.numbered();
    let ids = Array3::from_shape_vec((nz, ny, nx), ids).expect("one id per voxel");
    Components { ids, count }
}

const UNSEEN: u32 = u32::MAX;
/// In the queue of its level's flooding, not yet in a basin.
const QUEUED: u32 = u32::MAX - 1;

/// The flooding's state: each voxel's basin, the basins' merges and peaks.
struct Flood<'a> {
    dist: &'a [f32],
    basin_of: Vec<u32>,
    parent: Vec<u32>,
    peak: Vec<f32>,
    neighbours: Neighbours6,
    h_mm: f32,
    neck_ratio: f32,
    queue: std::collections::VecDeque<usize>,
}

fn find(parent: &mut [u32], mut b: u32) -> u32 {
    while parent[b as usize] != b {
        let up = parent[parent[b as usize] as usize];
        parent[b as usize] = up;
        b = up;
    }
    b
}

fn flooded(b: u32) -> bool {
    b != UNSEEN && b != QUEUED
}

impl Flood<'_> {
    fn same_level(&self, j: usize, level: f32) -> bool {
        self.dist[j].to_bits() == level.to_bits()
    }

    /// Floods the voxels of one `level` breadth first from the basins above it, so
    /// that a plateau is shared by the fronts that reach it at the same pace,
    /// whatever the volume's orientation (in raster order the first basin would
    /// take it). Where basins meet, the shallow ones with a wide neck merge into
    /// the one with the highest peak.
    fn flood_from_basins(&mut self, voxels: &[u32], level: f32) {
        for &i in voxels {
            let i = i as usize;
            if self.neighbours.any(i, |j| flooded(self.basin_of[j])) {
                self.basin_of[i] = QUEUED;
                self.queue.push_back(i);
            }
        }
        let mut roots: Vec<u32> = Vec::with_capacity(6);
        while let Some(i) = self.queue.pop_front() {
            roots.clear();
            let (basin_of, parent) = (&self.basin_of, &mut self.parent);
            self.neighbours.each(i, |j| {
                let b = basin_of[j];
                if flooded(b) {
                    let r = find(parent, b);
                    if !roots.contains(&r) {
                        roots.push(r);
                    }
                }
            });
            let peak = &self.peak;
            let dominant = *roots
                .iter()
                .max_by(|&&a, &&b| {
                    peak[a as usize]
                        .total_cmp(&peak[b as usize])
                        .then(b.cmp(&a))
                })
                .expect("a queued voxel touches a basin");
            for &r in &roots {
                let shallow = self.peak[r as usize] - level < self.h_mm;
                let wide_neck = level >= self.neck_ratio * self.peak[r as usize];
                if r != dominant && shallow && wide_neck {
                    self.parent[r as usize] = dominant;
                }
            }
            self.basin_of[i] = dominant;
            self.enqueue_level(i, level, QUEUED);
        }
    }

    /// Marks the unseen neighbours of `i` at `level` as `mark` and queues them.
    fn enqueue_level(&mut self, i: usize, level: f32, mark: u32) {
        let (mut found, mut count) = ([0usize; 6], 0);
        self.neighbours.each(i, |j| {
            if self.basin_of[j] == UNSEEN && self.same_level(j, level) {
                found[count] = j;
                count += 1;
            }
        });
        for &j in &found[..count] {
            self.basin_of[j] = mark;
            self.queue.push_back(j);
        }
    }

    /// What no front reached at `level` is a new maximum: each plateau of it one
    /// basin.
    fn new_maxima(&mut self, voxels: &[u32], level: f32) {
        for &i in voxels {
            let i = i as usize;
            if self.basin_of[i] != UNSEEN {
                continue;
            }
            let b = self.parent.len() as u32;
            self.parent.push(b);
            self.peak.push(level);
            self.basin_of[i] = b;
            self.queue.push_back(i);
            while let Some(k) = self.queue.pop_front() {
                self.enqueue_level(k, level, b);
            }
        }
    }

    /// Final ids 1.. in raster order of each grain's first voxel, written over the
    /// basin indices (one volume less at the peak), and their count.
    fn numbered(mut self) -> (Vec<u32>, u32) {
        let mut id_of_root = vec![0u32; self.parent.len()];
        let mut count = 0u32;
        for b in self.basin_of.iter_mut() {
            if *b == UNSEEN {
                *b = 0;
                continue;
            }
            let r = find(&mut self.parent, *b) as usize;
            if id_of_root[r] == 0 {
                count += 1;
                id_of_root[r] = count;
            }
            *b = id_of_root[r];
        }
        (self.basin_of, count)
    }
}

/// The 6-neighbours of a voxel index in a `(nz, ny, nx)` raster.
struct Neighbours6 {
    nz: usize,
    ny: usize,
    nx: usize,
}

impl Neighbours6 {
    fn each(&self, i: usize, mut f: impl FnMut(usize)) {
        let (sz, sy) = (self.ny * self.nx, self.nx);
        let (z, y, x) = (i / sz, i % sz / sy, i % sy);
        if z > 0 {
            f(i - sz);
        }
        if z + 1 < self.nz {
            f(i + sz);
        }
        if y > 0 {
            f(i - sy);
        }
        if y + 1 < self.ny {
            f(i + sy);
        }
        if x > 0 {
            f(i - 1);
        }
        if x + 1 < self.nx {
            f(i + 1);
        }
    }

    fn any(&self, i: usize, mut f: impl FnMut(usize) -> bool) -> bool {
        let mut found = false;
        self.each(i, |j| found = found || f(j));
        found
    }
}

/// Distance levels beyond which the flooding order falls back to a sort of keys.
const MAX_LEVELS: usize = 1 << 20;

/// Particle voxels (positive distance) in decreasing distance, ties in raster
/// order, as 32-bit indices. Distance maps take few distinct values (square roots of
/// sums of squared voxel steps), so a counting sort by level gives the order in
/// 4 bytes per particle voxel; a map with too many levels is sorted by key.
fn flooding_order(dist: &[f32]) -> Vec<u32> {
    use std::collections::HashMap;
    let level = |d: f32| if d.is_finite() { d } else { f32::MAX }.to_bits();
    let counts: HashMap<u32, u32> = dist
        .par_chunks(1 << 16)
        .fold(HashMap::new, |mut m: HashMap<u32, u32>, chunk| {
            for &d in chunk.iter().filter(|&&d| d > 0.0) {
                *m.entry(level(d)).or_insert(0) += 1;
            }
            m
        })
        .reduce(HashMap::new, |mut a, b| {
            for (k, v) in b {
                *a.entry(k).or_insert(0) += v;
            }
            a
        });
    if counts.len() > MAX_LEVELS {
        let mut keys: Vec<u64> = (0..dist.len())
            .into_par_iter()
            .filter(|&i| dist[i] > 0.0)
            .map(|i| (u64::from(u32::MAX - level(dist[i])) << 32) | i as u64)
            .collect();
        keys.par_sort_unstable();
        return keys.into_iter().map(|k| k as u32).collect();
    }
    // Positive floats order as their bits do.
    let mut levels: Vec<(u32, u32)> = counts.into_iter().collect();
    levels.sort_unstable_by_key(|l| std::cmp::Reverse(l.0));
    let total = levels.iter().map(|l| l.1 as usize).sum();
    let mut next: HashMap<u32, usize> = HashMap::with_capacity(levels.len());
    let mut start = 0usize;
    for (bits, count) in levels {
        next.insert(bits, start);
        start += count as usize;
    }
    let mut order = vec![0u32; total];
    for (i, &d) in dist.iter().enumerate() {
        if d > 0.0 {
            let slot = next.get_mut(&level(d)).expect("every level counted");
            order[*slot] = i as u32;
            *slot += 1;
        }
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::labelling::distance_transform;

    /// Two balls of radius `r` whose centres are `d` apart along x.
    fn two_balls(r: f64, d: f64) -> Array3<bool> {
        let n = (2.0 * r + d + 6.0) as usize;
        let m = (2.0 * r + 6.0) as usize;
        let c = m as f64 / 2.0;
        let x0 = r + 3.0;
        Array3::from_shape_fn((m, m, n), |(z, y, x)| {
            let (z, y, x) = (z as f64, y as f64, x as f64);
            let b = |cx: f64| (x - cx).powi(2) + (y - c).powi(2) + (z - c).powi(2) <= r * r;
            b(x0) || b(x0 + d)
        })
    }

    #[test]
    fn touching_balls_are_split_and_a_single_ball_is_not() {
        let mask = two_balls(8.0, 14.0);
        let dist = distance_transform(&mask, [1.0; 3]);
        assert_eq!(
            crate::shared::components::connected_components(
                &mask,
                crate::shared::components::Connectivity::Six
            )
            .count,
            1
        );
        let split = watershed(&dist, 1.0, 0.0);
        assert_eq!(split.count, 2);
        // Each ball keeps about half the voxels.
        let a = split.ids.iter().filter(|&&l| l == 1).count() as f64;
        let b = split.ids.iter().filter(|&&l| l == 2).count() as f64;
        assert!((a / b - 1.0).abs() < 0.05, "{a} vs {b}");
        // With h above the peaks' height over the saddle, they stay one grain.
        assert_eq!(watershed(&dist, 8.0, 0.0).count, 1);
        // ... unless the neck says two grains: the contact disc (radius ~4.1) is
        // below 0.6 of the ball radius (8).
        assert_eq!(watershed(&dist, 8.0, 0.6).count, 2);
        let one = two_balls(8.0, 0.0);
        for neck in [0.0, 0.6] {
            assert_eq!(
                watershed(&distance_transform(&one, [1.0; 3]), 1.0, neck).count,
                1
            );
        }
        // Two balls fused over most of their width stay one even with the neck rule.
        let fused = two_balls(8.0, 6.0);
        assert_eq!(
            watershed(&distance_transform(&fused, [1.0; 3]), 8.0, 0.6).count,
            1
        );
    }
}
