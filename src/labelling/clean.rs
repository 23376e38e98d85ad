use std::collections::HashMap;

use ndarray::Array3;
use serde::Serialize;

use super::{components_by, face_neighbours, Connectivity};
use crate::model::MATRIX_LABEL;

/// What island removal changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct IslandReport {
    /// Fragments (components other than a particle's largest) reassigned.
    pub fragments: usize,
    pub voxels: u64,
    /// Fragments given to another particle (the rest became matrix).
    pub to_particles: usize,
}

/// Makes every particle one 6-connected component: each smaller fragment joins the
/// particle it shares the most faces with, or else the matrix. Fragments are handled
/// in raster order of their first voxel, so the result is deterministic.
pub fn remove_islands(labels: &mut Array3<u32>) -> IslandReport {
    let comps = components_by(
        labels,
        Connectivity::Six,
        |l| l > MATRIX_LABEL,
        |a, b| a == b,
    );
    let mut size = vec![0u64; comps.count as usize + 1];
    let mut label_of = vec![0u32; comps.count as usize + 1];
    for (&c, &l) in comps.ids.iter().zip(labels.iter()) {
        if c != 0 {
            size[c as usize] += 1;
            label_of[c as usize] = l;
        }
    }
    // The largest component of each label stays (ties: the first in raster order).
    let mut keep: HashMap<u32, u32> = HashMap::new();
    for c in 1..=comps.count {
        let l = label_of[c as usize];
        let best = keep.entry(l).or_insert(c);
        if size[c as usize] > size[*best as usize] {
            *best = c;
        }
    }
    // Faces shared by each fragment with other labels.
    let mut contacts: HashMap<u32, HashMap<u32, u64>> = HashMap::new();
    for ((z, y, x), &c) in comps.ids.indexed_iter() {
        if c == 0 || keep[&label_of[c as usize]] == c {
            continue;
        }
        let own = label_of[c as usize];
        let entry = contacts.entry(c).or_default();
        for q in face_neighbours(labels.dim(), [z, y, x]) {
            let l = labels[q];
            if l > MATRIX_LABEL && l != own {
                *entry.entry(l).or_insert(0) += 1;
            }
        }
    }
    let mut report = IslandReport::default();
    let mut target = vec![0u32; comps.count as usize + 1];
    for c in 1..=comps.count {
        if keep[&label_of[c as usize]] == c {
            continue;
        }
        report.fragments += 1;
        report.voxels += size[c as usize];
        let best = contacts.get(&c).and_then(|m| {
            m.iter()
                .max_by_key(|&(&l, &n)| (n, std::cmp::Reverse(l)))
                .map(|(&l, _)| l)
        });
        target[c as usize] = match best {
            Some(l) => {
                report.to_particles += 1;
                l
            }
            None => MATRIX_LABEL,
        };
    }
    ndarray::Zip::from(labels)
        .and(&comps.ids)
        .for_each(|l, &c| {
            if c != 0 && target[c as usize] != 0 {
                *l = target[c as usize];
            }
        });
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fragments_join_their_neighbour_or_the_matrix() {
        let mut l = Array3::from_elem((1, 3, 10), MATRIX_LABEL);
        for x in 0..4 {
            l[[0, 1, x]] = 2; // main body of 2
        }
        l[[0, 1, 6]] = 2; // isolated fragment of 2: becomes matrix
        l[[0, 0, 8]] = 3;
        l[[0, 1, 8]] = 3;
        l[[0, 2, 8]] = 3; // body of 3
        l[[0, 1, 9]] = 2; // fragment of 2 touching 3: joins 3
        let report = remove_islands(&mut l);
        assert_eq!(
            (report.fragments, report.voxels, report.to_particles),
            (2, 2, 1)
        );
        assert_eq!(l[[0, 1, 6]], MATRIX_LABEL);
        assert_eq!(l[[0, 1, 9]], 3);
        assert_eq!(l[[0, 1, 0]], 2);
    }
}

/// What the opening changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct OpeningReport {
    pub radius_mm: f64,
    /// Voxels of particles that became matrix.
    pub voxels_removed: u64,
    /// Particles thinner than the structuring ball everywhere, left as they were
    /// rather than lost.
    pub kept_too_thin: Vec<u32>,
}

/// Morphological opening of every particle by a ball of `radius_mm` (erosion, then
/// dilation within the particle): removes thin appendages and necks, such as small
/// grains attached to a large one. Removed voxels become matrix. Each particle is
/// opened exactly in its own bounding box, with exact Euclidean distances; particles
/// in parallel, the result independent of the thread count. A particle that the
/// erosion would remove entirely is kept unchanged and reported.
pub fn open_particles(
    labels: &mut Array3<u32>,
    spacing: [f64; 3],
    radius_mm: f64,
) -> OpeningReport {
    use rayon::prelude::*;
    let mut report = OpeningReport {
        radius_mm,
        ..OpeningReport::default()
    };
    if radius_mm <= 0.0 {
        return report;
    }
    let view = labels.view();
    // Per particle: the voxels the opening removes (indices in the whole volume).
    let removals: Vec<(u32, Option<Vec<[usize; 3]>>)> =
        particle_windows(labels, spacing, radius_mm)
            .into_par_iter()
            .map(|(label, lo, hi)| {
                let sub = view.slice(ndarray::s![lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]]);
                let mask = sub.mapv(|l| l == label);
                let depth = super::distance_transform(&mask, spacing);
                let core = depth.mapv(|d| d <= radius_mm as f32);
                if core.iter().all(|&c| c) {
                    return (label, None);
                }
                // `core` is true off the eroded set; distances to it give the dilation.
                let reach = super::distance_transform(&core, spacing);
                let mut removed = Vec::new();
                for ((z, y, x), &inside) in mask.indexed_iter() {
                    if inside && reach[[z, y, x]] > radius_mm as f32 {
                        removed.push([z + lo[0], y + lo[1], x + lo[2]]);
                    }
                }
                (label, Some(removed))
            })
            .collect();
    for (label, removed) in removals {
        match removed {
            None => report.kept_too_thin.push(label),
            Some(voxels) => {
                report.voxels_removed += voxels.len() as u64;
                for q in voxels {
                    labels[q] = MATRIX_LABEL;
                }
            }
        }
    }
    report
}

/// Per particle: its label and its bounding box grown by `radius_mm` and a voxel,
/// clipped to the volume (`[z, y, x]` from, to).
fn particle_windows(
    labels: &Array3<u32>,
    spacing: [f64; 3],
    radius_mm: f64,
) -> Vec<(u32, [usize; 3], [usize; 3])> {
    let (nz, ny, nx) = labels.dim();
    let grid = crate::model::Grid::new([nz, ny, nx], spacing);
    let pad = [2, 1, 0].map(|k| (radius_mm / spacing[k]).ceil() as usize + 1);
    super::measure_array(labels, &grid)
        .iter()
        .map(|m| {
            let b = m.bbox;
            let lo = [0, 1, 2].map(|k| b[k].saturating_sub(pad[k]));
            let hi = [
                (b[3] + pad[0] + 1).min(nz),
                (b[4] + pad[1] + 1).min(ny),
                (b[5] + pad[2] + 1).min(nx),
            ];
            (m.label, lo, hi)
        })
        .collect()
}

/// What the closing changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ClosingReport {
    pub radius_mm: f64,
    /// Matrix voxels that joined a particle.
    pub voxels_added: u64,
    /// Matrix voxels that two particles' closings reach, or that lie next to another
    /// particle: left as matrix, so closing makes no new contact.
    pub contested_voxels: u64,
}

/// Morphological closing of every particle by a ball of `radius_mm` (dilation, then
/// erosion): fills notches, cracks and surface pits narrower than the ball. Only
/// matrix voxels change (never another particle or the outside); a voxel two
/// particles' closings reach, or next to (sharing a face with) another particle,
/// stays matrix, so no new contact appears. Exact Euclidean distances in each
/// particle's own window; particles in parallel, the result independent of the
/// thread count.
pub fn close_particles(
    labels: &mut Array3<u32>,
    spacing: [f64; 3],
    radius_mm: f64,
) -> ClosingReport {
    use rayon::prelude::*;
    let mut report = ClosingReport {
        radius_mm,
        ..ClosingReport::default()
    };
    if radius_mm <= 0.0 {
        return report;
    }
    let r = radius_mm as f32;
    let view = labels.view();
    let additions: Vec<(u32, Vec<[usize; 3]>)> = particle_windows(labels, spacing, radius_mm)
        .into_par_iter()
        .map(|(label, lo, hi)| {
            let sub = view.slice(ndarray::s![lo[0]..hi[0], lo[1]..hi[1], lo[2]..hi[2]]);
            // Dilated: within r of the particle. Closed: deeper than r in the dilated set.
            let to_particle = super::distance_transform(&sub.mapv(|l| l != label), spacing);
            let dilated = to_particle.mapv(|d| d <= r);
            let depth = super::distance_transform(&dilated, spacing);
            let mut added = Vec::new();
            for ((z, y, x), &l) in sub.indexed_iter() {
                if l == MATRIX_LABEL && depth[[z, y, x]] > r {
                    added.push([z + lo[0], y + lo[1], x + lo[2]]);
                }
            }
            (label, added)
        })
        .collect();
    let mut claims: std::collections::HashMap<[usize; 3], (u32, u32)> = Default::default();
    for (label, voxels) in &additions {
        for &q in voxels {
            let c = claims.entry(q).or_insert((*label, 0));
            c.1 += 1;
        }
    }
    let (nz, ny, nx) = labels.dim();
    let beside_another = |q: [usize; 3], label: u32| {
        (0..3).any(|k| {
            [-1i64, 1].iter().any(|&d| {
                let mut n = q;
                let c = q[k] as i64 + d;
                if c < 0 || c >= [nz, ny, nx][k] as i64 {
                    return false;
                }
                n[k] = c as usize;
                let other = labels[n];
                other > MATRIX_LABEL && other != label
            })
        })
    };
    let wanted: std::collections::HashMap<[usize; 3], u32> = claims
        .iter()
        .filter(|(&q, &(label, count))| count == 1 && !beside_another(q, label))
        .map(|(&q, &(label, _))| (q, label))
        .collect();
    // Nor next to a voxel another particle's closing takes.
    let accepted: Vec<([usize; 3], u32)> = wanted
        .iter()
        .filter(|(q, &label)| {
            !(0..3).any(|k| {
                [-1i64, 1].iter().any(|&d| {
                    let mut n = **q;
                    n[k] = (q[k] as i64 + d).max(0) as usize;
                    wanted.get(&n).is_some_and(|&o| o != label)
                })
            })
        })
        .map(|(&q, &label)| (q, label))
        .collect();
    report.contested_voxels = (claims.len() - accepted.len()) as u64;
    for (q, label) in accepted {
        labels[q] = label;
        report.voxels_added += 1;
    }
    report
}
#[cfg(test)]
mod closing_tests {
    use super::*;

    #[test]
    fn closing_fills_a_slot() {
        let mut l = Array3::from_elem((24, 24, 24), MATRIX_LABEL);
        for ((z, y, x), v) in l.indexed_iter_mut() {
            let (fz, fy, fx) = (z as f64, y as f64, x as f64);
            let ball = (fz - 12.0).powi(2) + (fy - 12.0).powi(2) + (fx - 12.0).powi(2) <= 64.0;
            // A one-voxel slot cut into the ball, down to its centre.
            if ball && !(x == 12 && z >= 12) {
                *v = 2;
            }
        }
        let before = l.clone();
        let report = close_particles(&mut l, [1.0; 3], 2.0);
        // Filled but for its mouth, which the rolling ball dips into.
        for z in 12..18 {
            for y in 8..17 {
                assert_eq!(l[[z, y, 12]], 2, "slot at z {z} y {y}");
            }
        }
        let changed = l.iter().zip(before.iter()).filter(|(a, b)| a != b).count() as u64;
        assert_eq!(report.voxels_added, changed);
        assert!(l
            .iter()
            .zip(before.iter())
            .all(|(&a, &b)| a == b || (b == MATRIX_LABEL && a == 2)));
    }

    /// Two interlocking combs: every matrix voxel between their teeth is in one
    /// comb's closing or in both, and each lies next to the other comb, so none
    /// changes: closing makes no new contact.
    #[test]
    fn closing_makes_no_new_contact() {
        let mut l = Array3::from_elem((16, 30, 30), MATRIX_LABEL);
        for ((z, y, x), v) in l.indexed_iter_mut() {
            if !(4..12).contains(&z) {
                continue;
            }
            if (x == 8 || x == 12) && (6..24).contains(&y)
                || (24..26).contains(&y) && (8..=12).contains(&x)
            {
                *v = 2;
            } else if (x == 10 || x == 14) && (6..24).contains(&y)
                || (4..6).contains(&y) && (10..=14).contains(&x)
            {
                *v = 3;
            }
        }
        l[[0, 0, 0]] = crate::model::OUTSIDE_LABEL;
        let before = l.clone();
        let report = close_particles(&mut l, [1.0; 3], 2.0);
        for z in 4..12 {
            for y in 8..22 {
                for x in [9, 11, 13] {
                    assert_eq!(l[[z, y, x]], MATRIX_LABEL, "{z} {y} {x}");
                }
            }
        }
        assert!(report.contested_voxels > 0, "{report:?}");
        assert!(l
            .iter()
            .zip(before.iter())
            .all(|(&a, &b)| a == b || b == MATRIX_LABEL));
    }
}

#[cfg(test)]
mod opening_tests {
    use super::*;

    #[test]
    fn opening_cuts_a_thin_appendage_and_keeps_a_thin_particle() {
        let mut l = Array3::from_elem((21, 21, 40), MATRIX_LABEL);
        let c = 10.0;
        for ((z, y, x), v) in l.indexed_iter_mut() {
            let (fz, fy, fx) = (z as f64, y as f64, x as f64);
            if (fz - c).powi(2) + (fy - c).powi(2) + (fx - c).powi(2) <= 49.0 {
                *v = 2; // ball of radius 7
            } else if z == 10 && y == 10 && (17..30).contains(&x) {
                *v = 2; // a one-voxel whisker sticking out of it
            }
            if (34..37).contains(&x) && (9..12).contains(&y) && (9..12).contains(&z) {
                *v = 3; // a 3-voxel cube: thinner than the ball
            }
        }
        let before = l.iter().filter(|&&v| v == 2).count();
        let report = open_particles(&mut l, [1.0; 3], 2.0);
        assert_eq!(report.kept_too_thin, vec![3]);
        assert!(
            (17..30).skip(2).all(|x| l[[10, 10, x]] == MATRIX_LABEL),
            "whisker removed"
        );
        let after = l.iter().filter(|&&v| v == 2).count();
        // A digital ball opened by a smaller ball loses only a few boundary voxels.
        assert!(
            after as f64 > 0.95 * (before - 13) as f64,
            "{before} -> {after}"
        );
        assert_eq!(l.iter().filter(|&&v| v == 3).count(), 27);
    }
}

/// What enforcing a minimum gap between particles changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GapReport {
    pub gap_voxels: usize,
    /// Particle voxels given to the matrix.
    pub voxels_to_matrix: u64,
    /// Particles the gap would have removed entirely: kept whole, and their larger
    /// neighbours gave way around them instead.
    pub particles_too_close_to_keep_apart: Vec<u32>,
}

/// Leaves at least `gap` voxels of matrix between any two particles (chessboard
/// distance, so also across edges and corners): a particle voxel within `gap`
/// voxels of a larger particle (more voxels; on a tie, the smaller label) becomes
/// matrix. A particle that would vanish is left whole and reported, and the other
/// particles give way around it. Fragments it leaves are for [`remove_islands`].
pub fn enforce_gap(labels: &mut Array3<u32>, gap: usize) -> GapReport {
    let mut report = GapReport {
        gap_voxels: gap,
        ..GapReport::default()
    };
    if gap == 0 {
        return report;
    }
    let max = labels.iter().copied().max().unwrap_or(0) as usize;
    let mut voxels = vec![0u64; max + 1];
    labels.iter().for_each(|&l| voxels[l as usize] += 1);
    // a outranks b: more voxels, or as many and a smaller label.
    let outranks = |a: u32, b: u32| {
        (voxels[a as usize], std::cmp::Reverse(a)) > (voxels[b as usize], std::cmp::Reverse(b))
    };
    let (nz, ny, nx) = labels.dim();
    let g = gap as i64;
    let original = labels.view();
    let range = |c: usize, n: usize| {
        (c as i64 - g).max(0) as usize..=((c as i64 + g).min(n as i64 - 1)) as usize
    };
    // Whether another particle for which `gives_way(other, l)` lies within the gap.
    let near =
        |(z, y, x): (usize, usize, usize), l: u32, gives_way: &(dyn Fn(u32) -> bool + Sync)| {
            for a in range(z, nz) {
                for b in range(y, ny) {
                    for c in range(x, nx) {
                        let other = original[[a, b, c]];
                        if other > MATRIX_LABEL && other != l && gives_way(other) {
                            return true;
                        }
                    }
                }
            }
            false
        };
    let yield_voxel = ndarray::Zip::indexed(original)
        .par_map_collect(|i, &l| l > MATRIX_LABEL && near(i, l, &|other| outranks(other, l)));
    let mut left = voxels.clone();
    ndarray::Zip::from(&yield_voxel)
        .and(labels.view())
        .for_each(|&y, &l| {
            if y {
                left[l as usize] -= 1;
            }
        });
    let kept_whole: Vec<bool> = (0..=max).map(|l| voxels[l] > 0 && left[l] == 0).collect();
    report.particles_too_close_to_keep_apart = (MATRIX_LABEL as usize + 1..=max)
        .filter(|&l| kept_whole[l])
        .map(|l| l as u32)
        .collect();
    let around_kept = if report.particles_too_close_to_keep_apart.is_empty() {
        None
    } else {
        Some(ndarray::Zip::indexed(original).par_map_collect(|i, &l| {
            l > MATRIX_LABEL
                && !kept_whole[l as usize]
                && near(i, l, &|other| kept_whole[other as usize])
        }))
    };
    let mut to_matrix = yield_voxel;
    ndarray::Zip::from(&mut to_matrix)
        .and(labels.view())
        .for_each(|t, &l| *t &= !kept_whole[l as usize]);
    if let Some(around) = around_kept {
        ndarray::Zip::from(&mut to_matrix)
            .and(&around)
            .for_each(|t, &a| *t |= a);
    }
    ndarray::Zip::from(labels)
        .and(&to_matrix)
        .for_each(|l, &t| {
            if t {
                *l = MATRIX_LABEL;
                report.voxels_to_matrix += 1;
            }
        });
    report
}

#[cfg(test)]
mod gap_tests {
    use super::*;

    /// Chessboard distance between the nearest voxels of two labels.
    fn gap_between(labels: &Array3<u32>, a: u32, b: u32) -> i64 {
        let of = |l| -> Vec<[i64; 3]> {
            labels
                .indexed_iter()
                .filter(|(_, &v)| v == l)
                .map(|((z, y, x), _)| [z as i64, y as i64, x as i64])
                .collect()
        };
        let (pa, pb) = (of(a), of(b));
        pa.iter()
            .flat_map(|p| {
                pb.iter()
                    .map(move |q| (0..3).map(|k| (p[k] - q[k]).abs()).max().unwrap())
            })
            .min()
            .unwrap()
    }

    #[test]
    fn the_smaller_particle_gives_way_and_none_vanishes() {
        // The speck would vanish: it is kept and the big block gives way around it.
        let mut labels = Array3::from_elem((12, 12, 20), MATRIX_LABEL);
        // A big block (2), a smaller one touching it (3), and a speck (4) in the gap.
        for ((z, y, x), v) in labels.indexed_iter_mut() {
            if (2..10).contains(&z) && (2..10).contains(&y) && (2..10).contains(&x) {
                *v = 2;
            } else if (3..8).contains(&z) && (3..8).contains(&y) && (10..15).contains(&x) {
                *v = 3;
            } else if z == 10 && y == 10 && x == 10 {
                *v = 4;
            }
        }
        let before_big = labels.iter().filter(|&&l| l == 2).count();
        let report = enforce_gap(&mut labels, 2);
        assert_eq!(
            labels.iter().filter(|&&l| l == 2).count(),
            before_big - 8,
            "the big one loses only the 2x2x2 corner near the speck"
        );
        assert!(gap_between(&labels, 2, 4) > 2);
        assert!(
            gap_between(&labels, 2, 3) > 2,
            "{}",
            gap_between(&labels, 2, 3)
        );
        assert!(labels.iter().any(|&l| l == 3));
        assert_eq!(report.particles_too_close_to_keep_apart, vec![4]);
        assert!(
            labels.iter().any(|&l| l == 4),
            "the speck is kept, not lost"
        );
        assert_eq!(report.voxels_to_matrix, 2 * 25 + 8);
    }
}

/// What the despeckle changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct DespeckleReport {
    pub passes: usize,
    pub voxels_changed: u64,
    /// Particles the vote would have erased, kept as they were.
    pub particles_kept_whole: Vec<u32>,
}

/// Majority vote of the label map over each voxel's 3x3x3 neighbourhood, `passes`
/// times: a voxel takes the label that holds more than half of the 27 (the outside
/// neither votes nor changes). Removes specks and one-voxel spurs and fills
/// pinholes without moving smooth boundaries. A particle the vote would erase is
/// restored whole and reported.
pub fn despeckle(labels: &mut Array3<u32>, passes: usize) -> DespeckleReport {
    let mut report = DespeckleReport {
        passes,
        ..DespeckleReport::default()
    };
    if passes == 0 {
        return report;
    }
    let (nz, ny, nx) = labels.dim();
    let before = labels.clone();
    for _ in 0..passes {
        let current = labels.view();
        let voted = ndarray::Zip::indexed(current).par_map_collect(|(z, y, x), &l| {
            if l == crate::model::OUTSIDE_LABEL {
                return l;
            }
            let mut counts: Vec<(u32, u32)> = Vec::with_capacity(4);
            for a in z.saturating_sub(1)..=(z + 1).min(nz - 1) {
                for b in y.saturating_sub(1)..=(y + 1).min(ny - 1) {
                    for c in x.saturating_sub(1)..=(x + 1).min(nx - 1) {
                        let v = current[[a, b, c]];
                        match counts.iter_mut().find(|(k, _)| *k == v) {
                            Some((_, n)) => *n += 1,
                            None => counts.push((v, 1)),
                        }
                    }
                }
            }
            match counts
                .iter()
                .find(|&&(k, n)| 2 * n > 27 && k != crate::model::OUTSIDE_LABEL)
            {
                Some(&(k, _)) => k,
                None => l,
            }
        });
        *labels = voted;
    }
    // Particles that vanished come back as they were.
    let max = before.iter().copied().max().unwrap_or(0) as usize;
    let mut present = vec![false; max + 1];
    labels.iter().for_each(|&l| present[l as usize] = true);
    let mut was = vec![false; max + 1];
    before.iter().for_each(|&l| was[l as usize] = true);
    for l in (MATRIX_LABEL as usize + 1)..=max {
        if was[l] && !present[l] {
            report.particles_kept_whole.push(l as u32);
        }
    }
    ndarray::Zip::from(labels.view_mut())
        .and(&before)
        .for_each(|l, &b| {
            if report.particles_kept_whole.binary_search(&b).is_ok() {
                *l = b;
            }
        });
    report.voxels_changed = ndarray::Zip::from(labels.view())
        .and(&before)
        .fold(0u64, |n, &a, &b| n + u64::from(a != b));
    report
}

#[cfg(test)]
mod despeckle_tests {
    use super::*;

    #[test]
    fn specks_go_spurs_go_a_lone_particle_stays() {
        let mut labels = Array3::from_elem((10, 10, 10), MATRIX_LABEL);
        for ((z, y, x), v) in labels.indexed_iter_mut() {
            if (2..7).contains(&z) && (2..7).contains(&y) && (2..7).contains(&x) {
                *v = 2;
            }
        }
        labels[[4, 4, 7]] = 2; // a one-voxel spur on particle 2
        labels[[4, 4, 4]] = MATRIX_LABEL; // a pinhole inside it
        labels[[8, 8, 8]] = 3; // an isolated speck: a particle of its own
        let report = despeckle(&mut labels, 1);
        assert_eq!(labels[[4, 4, 7]], MATRIX_LABEL, "spur removed");
        assert_eq!(labels[[4, 4, 4]], 2, "pinhole filled");
        assert_eq!(labels[[8, 8, 8]], 3, "a particle is never erased");
        assert_eq!(report.particles_kept_whole, vec![3]);
        // The block's corners lose to the matrix (8 of 27 votes), faces stay.
        assert_eq!(labels[[2, 2, 2]], MATRIX_LABEL);
        assert_eq!(labels[[2, 4, 4]], 2);
    }
}
