//! Despeckle: a 3x3x3 majority vote of the label map that never erases a particle.

use ndarray::Array3;
use serde::Serialize;

use crate::model::MATRIX_LABEL;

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
