//! Opening of every particle by a ball: cuts off thin appendages and grains attached
//! to larger ones, never losing a particle.

use ndarray::Array3;
use serde::Serialize;

use crate::model::MATRIX_LABEL;
use crate::shared::edt::distance_transform;
use crate::shared::measures::measure_array;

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
                let depth = distance_transform(&mask, spacing);
                let core = depth.mapv(|d| d <= radius_mm as f32);
                if core.iter().all(|&c| c) {
                    return (label, None);
                }
                // `core` is true off the eroded set; distances to it give the dilation.
                let reach = distance_transform(&core, spacing);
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
pub(super) fn particle_windows(
    labels: &Array3<u32>,
    spacing: [f64; 3],
    radius_mm: f64,
) -> Vec<(u32, [usize; 3], [usize; 3])> {
    let (nz, ny, nx) = labels.dim();
    let grid = crate::model::Grid::new([nz, ny, nx], spacing);
    let pad = [2, 1, 0].map(|k| (radius_mm / spacing[k]).ceil() as usize + 1);
    measure_array(labels, &grid)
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
