//! Sieving of small particles into the matrix and the stable renumbering by volume.

use serde::Serialize;

use crate::model::{LabelVolume, MATRIX_LABEL};
use crate::shared::measures::LabelMeasure;

/// What sieving removed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SieveReport {
    pub cutoff_radius_mm: f64,
    pub cutoff_volume_mm3: f64,
    pub particles_before: usize,
    pub particles_kept: usize,
    pub particles_removed: usize,
    pub volume_removed_mm3: f64,
}

/// Turns particles with an equivalent radius below `min_radius_mm`, or a volume
/// below `min_volume_mm3`, into matrix. `measures` are those of `labels`; returns
/// what was removed and the measures of the particles kept.
pub fn sieve(
    labels: &mut LabelVolume,
    measures: &[LabelMeasure],
    min_radius_mm: f64,
    min_volume_mm3: f64,
) -> (SieveReport, Vec<LabelMeasure>) {
    let removed: std::collections::HashSet<u32> = measures
        .iter()
        .filter(|m| m.equivalent_radius_mm < min_radius_mm || m.volume_mm3 < min_volume_mm3)
        .map(|m| m.label)
        .collect();
    let volume_removed = measures
        .iter()
        .filter(|m| removed.contains(&m.label))
        .map(|m| m.volume_mm3)
        .sum();
    if !removed.is_empty() {
        labels.data.mapv_inplace(|l| {
            if removed.contains(&l) {
                MATRIX_LABEL
            } else {
                l
            }
        });
    }
    let report = SieveReport {
        cutoff_radius_mm: min_radius_mm,
        cutoff_volume_mm3: min_volume_mm3,
        particles_before: measures.len(),
        particles_kept: measures.len() - removed.len(),
        particles_removed: removed.len(),
        volume_removed_mm3: volume_removed,
    };
    let kept = measures
        .iter()
        .filter(|m| !removed.contains(&m.label))
        .cloned()
        .collect();
    (report, kept)
}

/// Renumbers particles 2.. by decreasing volume, ties by first voxel in raster order.
/// `measures` are those of `labels`; they come back renumbered, in label order.
pub fn renumber_by_volume(
    labels: &mut LabelVolume,
    mut measures: Vec<LabelMeasure>,
) -> Vec<LabelMeasure> {
    measures.sort_by(|a, b| {
        b.voxels
            .cmp(&a.voxels)
            .then(a.first_voxel.cmp(&b.first_voxel))
    });
    let max = measures
        .iter()
        .map(|m| m.label)
        .max()
        .unwrap_or(MATRIX_LABEL);
    let mut map: Vec<u32> = (0..=max).collect();
    for (i, m) in measures.iter().enumerate() {
        map[m.label as usize] = i as u32 + 2;
    }
    labels.data.mapv_inplace(|l| map[l as usize]);
    for m in &mut measures {
        m.label = map[m.label as usize];
    }
    measures
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Grid;
    use crate::shared::measures::{equivalent_radius, measure_labels};
    use ndarray::Array3;

    #[test]
    fn sieve_removes_by_radius_or_volume_into_matrix() {
        let data = Array3::from_shape_fn((4, 4, 12), |(_, _, x)| match x {
            0..=1 => 2, // 32 voxels
            4..=8 => 3, // 80 voxels
            _ => 1,
        });
        let mut labels = LabelVolume::new(Grid::new([4, 4, 12], [1.0; 3]), data);
        let measures = measure_labels(&labels);
        let (r, kept) = sieve(&mut labels.clone(), &measures, 0.0, 50.0);
        assert_eq!((r.particles_removed, r.volume_removed_mm3), (1, 32.0));
        assert_eq!(kept.iter().map(|m| m.label).collect::<Vec<_>>(), vec![3]);
        let (r, _) = sieve(&mut labels, &measures, equivalent_radius(81.0), 0.0);
        assert_eq!((r.particles_before, r.particles_kept), (2, 0));
        assert!(labels.data.iter().all(|&l| l == MATRIX_LABEL));
    }
}
