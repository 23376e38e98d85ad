//! Closing of every particle by a ball: fills notches and cracks from the matrix
//! only, making no new contact.

use ndarray::Array3;
use serde::Serialize;

use super::opening::particle_windows;
use crate::model::MATRIX_LABEL;
use crate::shared::edt::distance_transform;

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
            let to_particle = distance_transform(&sub.mapv(|l| l != label), spacing);
            let dilated = to_particle.mapv(|d| d <= r);
            let depth = distance_transform(&dilated, spacing);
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
