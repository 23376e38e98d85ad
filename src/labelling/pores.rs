//! Pores as labels of their own, numbered after the particles.

use ndarray::{Array3, Zip};
use serde::{Deserialize, Serialize};

use crate::model::{LabelVolume, MATRIX_LABEL};
use crate::shared::components::{connected_components, Connectivity};
use crate::shared::measures::{measure_array, LabelMeasure};

/// What becomes of the pores (air voids) inside the sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PoreMode {
    /// Part of the matrix (default).
    #[default]
    Matrix,
    /// Holes in the mesh, each bounded by faces tagged `pore_<label>`.
    Void,
    /// Regions of their own, `pore_<label>`.
    Region,
}

/// The pores the labelling kept, for the reports.
#[derive(Debug, Clone, Default, Serialize)]
pub struct PoreReport {
    /// 6-connected pieces of the pore mask in the matrix.
    pub found: usize,
    pub cutoff_radius_mm: f64,
    /// Pieces below the cutoff, left in the matrix.
    pub removed: usize,
    pub volume_removed_mm3: f64,
    pub kept: usize,
    /// The first pore label; pores are `first_label..first_label + kept`.
    pub first_label: u32,
    pub volume_mm3: f64,
}

/// Labels the matrix voxels of `pores` as pores from `first_label` on, by
/// decreasing volume (ties by first voxel), the pieces with an equivalent radius
/// below `min_radius_mm` left as matrix. Returns the report, the kept pores'
/// measures in label order, and the measures of every piece before the cutoff.
pub fn label_pores(
    labels: &mut LabelVolume,
    pores: &Array3<bool>,
    first_label: u32,
    min_radius_mm: f64,
) -> (PoreReport, Vec<LabelMeasure>, Vec<LabelMeasure>) {
    let in_matrix = Zip::from(&labels.data)
        .and(pores)
        .par_map_collect(|&l, &p| p && l == MATRIX_LABEL);
    let mut pieces = connected_components(&in_matrix, Connectivity::Six);
    drop(in_matrix);
    // Piece ids from 2, as particle labels are, to be measured alike.
    pieces
        .ids
        .par_mapv_inplace(|id| if id == 0 { 0 } else { id + 1 });
    let measures = measure_array(&pieces.ids, &labels.grid);
    let found = measures.len();
    let (mut kept, removed): (Vec<LabelMeasure>, Vec<LabelMeasure>) = measures
        .iter()
        .cloned()
        .partition(|m| m.equivalent_radius_mm >= min_radius_mm);
    kept.sort_by(|a, b| {
        b.voxels
            .cmp(&a.voxels)
            .then(a.first_voxel.cmp(&b.first_voxel))
    });
    let mut map = vec![0u32; found + 2];
    for (rank, m) in kept.iter_mut().enumerate() {
        map[m.label as usize] = first_label + rank as u32;
        m.label = first_label + rank as u32;
    }
    Zip::from(&mut labels.data)
        .and(&pieces.ids)
        .par_for_each(|l, &id| {
            if id != 0 && map[id as usize] != 0 {
                *l = map[id as usize];
            }
        });
    let report = PoreReport {
        found,
        cutoff_radius_mm: min_radius_mm,
        removed: removed.len(),
        volume_removed_mm3: removed.iter().map(|m| m.volume_mm3).sum(),
        kept: kept.len(),
        first_label,
        volume_mm3: kept.iter().map(|m| m.volume_mm3).sum(),
    };
    (report, kept, measures)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Grid;

    #[test]
    fn pores_in_the_matrix_are_numbered_after_the_particles_by_volume() {
        // Matrix with a particle (label 2) at x = 0..2, a small pore at x = 4 and a
        // larger one at x = 7..9, and pore voxels inside the particle.
        let data = Array3::from_shape_fn((3, 3, 12), |(_, _, x)| if x < 3 { 2 } else { 1 });
        let mut labels = LabelVolume::new(Grid::new([3, 3, 12], [1.0; 3]), data);
        let pores = Array3::from_shape_fn((3, 3, 12), |(z, y, x)| {
            (z == 1 && y == 1 && x == 4) || (7..=9).contains(&x) || x == 1
        });
        let (report, measures, _) = label_pores(&mut labels, &pores, 3, 0.0);
        assert_eq!((report.found, report.kept, report.removed), (2, 2, 0));
        assert_eq!(
            measures.iter().map(|m| m.voxels).collect::<Vec<_>>(),
            [27, 1]
        );
        assert_eq!(labels.data[[0, 0, 8]], 3);
        assert_eq!(labels.data[[1, 1, 4]], 4);
        // The particle keeps its voxels.
        assert_eq!(labels.data[[1, 1, 1]], 2);
        // A cutoff above the small pore's radius leaves it in the matrix.
        let data = Array3::from_shape_fn((3, 3, 12), |(_, _, x)| if x < 3 { 2 } else { 1 });
        let mut labels = LabelVolume::new(Grid::new([3, 3, 12], [1.0; 3]), data);
        let (report, measures, all) = label_pores(&mut labels, &pores, 3, 1.0);
        assert_eq!(
            (report.kept, report.removed, measures.len(), all.len()),
            (1, 1, 1, 2)
        );
        assert_eq!(labels.data[[1, 1, 4]], MATRIX_LABEL);
        assert_eq!(report.volume_removed_mm3, 1.0);
    }
}
