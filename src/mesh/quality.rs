//! Mesh quality: dihedral angles, radius ratios and volumes of every tet.

use rayon::prelude::*;
use serde::Serialize;

use crate::model::TetMesh;
pub use crate::shared::tet_shape::{dihedral_range, radius_ratio};

/// The quality a production FE mesh needs: every tet's dihedral angles within
/// `[min_dihedral_deg, max_dihedral_deg]` and at least `min_share_at_least_20` of
/// the tets with their smallest dihedral angle at 20 degrees or more.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct QualityBound {
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    pub min_share_at_least_20: f64,
}

impl Default for QualityBound {
    fn default() -> Self {
        QualityBound {
            min_dihedral_deg: 10.0,
            max_dihedral_deg: 165.0,
            min_share_at_least_20: 0.99,
        }
    }
}

/// One of the worst tets, for the report: where it is and what it touches.
#[derive(Debug, Clone, Serialize)]
pub struct WorstTet {
    pub tet: usize,
    pub region: u32,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    /// Centroid `(x, y, z)` in mm.
    pub centroid_mm: [f64; 3],
    /// How many of its four vertices lie on a boundary or interface face: four
    /// means a mesher that keeps the surface could not have split it.
    pub surface_vertices: usize,
    /// The face tags of the surfaces its vertices lie on.
    pub surface_tags: Vec<u32>,
}

/// Shape and size statistics of a tet mesh, whichever mesher made it.
#[derive(Debug, Clone, Serialize)]
pub struct MeshQuality {
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    /// Smallest normalised radius ratio 3 r_in / r_circ (1 for the regular tet).
    pub min_radius_ratio: f64,
    pub min_volume_mm3: f64,
    pub max_volume_mm3: f64,
    /// Tets with a dihedral angle below 5 and below 10 degrees, and above 165.
    pub tets_below_5_deg: usize,
    pub tets_below_10_deg: usize,
    pub tets_above_165_deg: usize,
    /// Share of the tets whose smallest dihedral angle is 20 degrees or more.
    pub share_min_dihedral_at_least_20: f64,
    pub non_positive_tets: usize,
    /// Tets by their smallest dihedral angle, in bins of 5 degrees from 0 (the last
    /// bin, 70.5, holds the regular tet).
    pub min_dihedral_histogram: Vec<u64>,
    /// Tets by radius ratio, in bins of 0.1 from 0 to 1.
    pub radius_ratio_histogram: Vec<u64>,
    /// The bound checked, whether the mesh meets it, and if not, why.
    pub bound: QualityBound,
    pub bound_met: bool,
    pub bound_failures: Vec<String>,
    /// Up to ten tets with the smallest dihedral angles, worst first.
    pub worst: Vec<WorstTet>,
}

const WORST_LISTED: usize = 10;
const HISTOGRAM_BIN_DEG: f64 = 5.0;
const HISTOGRAM_BINS: usize = 15;

/// Dihedral angles, radius ratios and volumes of every tet, in parallel, checked
/// against the default [`QualityBound`].
pub fn mesh_quality(mesh: &TetMesh) -> MeshQuality {
    mesh_quality_with(mesh, QualityBound::default())
}

/// [`mesh_quality`] against a given bound. The tets of an ITZ are left out: the
/// layer is as thin as asked, whatever the elements around it, so its tets are
/// flat by design (the summary reports them apart).
pub fn mesh_quality_with(mesh: &TetMesh, bound: QualityBound) -> MeshQuality {
    let itz = mesh.tags.itz();
    let per_tet: Vec<(f64, f64, f64, f64)> = mesh
        .tets
        .par_iter()
        .map(|t| {
            let p = t.map(|i| mesh.points[i as usize]);
            let (lo, hi) = dihedral_range(p);
            (
                lo,
                hi,
                radius_ratio(p),
                crate::model::mesh_math::signed_volume(p[0], p[1], p[2], p[3]),
            )
        })
        .collect();
    let mut q = MeshQuality {
        min_dihedral_deg: f64::INFINITY,
        max_dihedral_deg: 0.0,
        min_radius_ratio: f64::INFINITY,
        min_volume_mm3: f64::INFINITY,
        max_volume_mm3: 0.0,
        tets_below_5_deg: 0,
        tets_below_10_deg: 0,
        tets_above_165_deg: 0,
        share_min_dihedral_at_least_20: 0.0,
        non_positive_tets: 0,
        min_dihedral_histogram: vec![0; HISTOGRAM_BINS],
        radius_ratio_histogram: vec![0; 10],
        bound,
        bound_met: false,
        bound_failures: Vec::new(),
        worst: Vec::new(),
    };
    let mut at_least_20 = 0usize;
    let mut below_bound = 0usize;
    let mut above_bound = 0usize;
    let counted: Vec<usize> = (0..per_tet.len())
        .filter(|&t| Some(mesh.tet_region[t]) != itz)
        .collect();
    for &(lo, hi, rr, vol) in counted.iter().map(|&t| &per_tet[t]) {
        q.min_dihedral_deg = q.min_dihedral_deg.min(lo);
        q.max_dihedral_deg = q.max_dihedral_deg.max(hi);
        q.min_radius_ratio = q.min_radius_ratio.min(rr);
        q.min_volume_mm3 = q.min_volume_mm3.min(vol);
        q.max_volume_mm3 = q.max_volume_mm3.max(vol);
        q.tets_below_5_deg += usize::from(lo < 5.0);
        q.tets_below_10_deg += usize::from(lo < 10.0);
        q.tets_above_165_deg += usize::from(hi > 165.0);
        q.non_positive_tets += usize::from(vol <= 0.0);
        at_least_20 += usize::from(lo >= 20.0);
        below_bound += usize::from(lo < bound.min_dihedral_deg);
        above_bound += usize::from(hi > bound.max_dihedral_deg);
        let bin = ((lo / HISTOGRAM_BIN_DEG) as usize).min(HISTOGRAM_BINS - 1);
        q.min_dihedral_histogram[bin] += 1;
        q.radius_ratio_histogram[((rr * 10.0) as usize).min(9)] += 1;
    }
    if counted.is_empty() {
        q.min_dihedral_deg = 0.0;
        q.min_radius_ratio = 0.0;
        q.min_volume_mm3 = 0.0;
        q.bound_failures.push("the mesh has no tets".into());
        return q;
    }
    q.share_min_dihedral_at_least_20 = at_least_20 as f64 / counted.len() as f64;
    q.worst = worst_tets(mesh, &per_tet, counted);
    if below_bound > 0 {
        q.bound_failures.push(format!(
            "{below_bound} tets have a dihedral angle below {} deg",
            bound.min_dihedral_deg
        ));
    }
    if above_bound > 0 {
        q.bound_failures.push(format!(
            "{above_bound} tets have a dihedral angle above {} deg",
            bound.max_dihedral_deg
        ));
    }
    if q.share_min_dihedral_at_least_20 < bound.min_share_at_least_20 {
        q.bound_failures.push(format!(
            "{:.2} % of the tets have all dihedral angles at 20 deg or more, below {:.0} %",
            100.0 * q.share_min_dihedral_at_least_20,
            100.0 * bound.min_share_at_least_20
        ));
    }
    if q.non_positive_tets > 0 {
        q.bound_failures
            .push(format!("{} tets are inverted or flat", q.non_positive_tets));
    }
    q.bound_met = q.bound_failures.is_empty();
    q
}

/// The tets with the smallest dihedral angles, with their region, place and how
/// many of their vertices lie on a surface.
fn worst_tets(
    mesh: &TetMesh,
    per_tet: &[(f64, f64, f64, f64)],
    mut order: Vec<usize>,
) -> Vec<WorstTet> {
    let k = WORST_LISTED.min(order.len());
    let by_angle = |a: &usize, b: &usize| per_tet[*a].0.total_cmp(&per_tet[*b].0).then(a.cmp(b));
    order.select_nth_unstable_by(k - 1, by_angle);
    order.truncate(k);
    order.sort_by(by_angle);
    let wanted: std::collections::BTreeSet<u32> =
        order.iter().flat_map(|&t| mesh.tets[t]).collect();
    let mut tags_of: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    for (f, face) in mesh.faces.iter().enumerate() {
        for &v in face {
            if wanted.contains(&v) {
                tags_of.entry(v).or_default().push(mesh.face_tag[f]);
            }
        }
    }
    order
        .into_iter()
        .map(|t| {
            let vertices = mesh.tets[t];
            let p = vertices.map(|i| mesh.points[i as usize]);
            let mut surface_tags: Vec<u32> = vertices
                .iter()
                .filter_map(|v| tags_of.get(v))
                .flatten()
                .copied()
                .collect();
            surface_tags.sort_unstable();
            surface_tags.dedup();
            WorstTet {
                tet: t,
                region: mesh.tet_region.get(t).copied().unwrap_or(0),
                min_dihedral_deg: per_tet[t].0,
                max_dihedral_deg: per_tet[t].1,
                centroid_mm: [0, 1, 2].map(|k| p.iter().map(|q| q[k]).sum::<f64>() / 4.0),
                surface_vertices: vertices.iter().filter(|v| tags_of.contains_key(v)).count(),
                surface_tags,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TagTable;

    fn mesh(points: Vec<[f64; 3]>, tets: Vec<[u32; 4]>) -> TetMesh {
        let n = tets.len();
        TetMesh {
            points,
            tets,
            tet_region: vec![1; n],
            faces: vec![[0, 1, 2]],
            face_tag: vec![1],
            tags: TagTable::default(),
            sample: None,
        }
    }

    #[test]
    fn a_regular_tet_meets_the_bound_and_a_sliver_is_named() {
        let s = 1.0 / 2f64.sqrt();
        let regular = vec![
            [1.0, 0.0, -s],
            [-1.0, 0.0, -s],
            [0.0, 1.0, s],
            [0.0, -1.0, s],
        ];
        let mut m = mesh(regular, vec![[0, 1, 2, 3]]);
        if m.tet_volume(0) < 0.0 {
            m.tets[0].swap(2, 3);
        }
        let q = mesh_quality(&m);
        assert!((q.min_dihedral_deg - 70.528_779).abs() < 1e-5, "{q:?}");
        assert!((q.min_radius_ratio - 1.0).abs() < 1e-9);
        assert!(q.bound_met && q.bound_failures.is_empty());
        assert_eq!(q.min_dihedral_histogram[14], 1);
        assert_eq!(q.share_min_dihedral_at_least_20, 1.0);

        // A sliver: four nearly coplanar points.
        let sliver = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [1.0, 1.0, 0.05],
        ];
        let mut m = mesh(sliver, vec![[0, 1, 2, 3]]);
        if m.tet_volume(0) < 0.0 {
            m.tets[0].swap(2, 3);
        }
        let q = mesh_quality(&m);
        assert!(
            q.min_dihedral_deg < 5.0 && q.max_dihedral_deg > 165.0,
            "{q:?}"
        );
        assert!(!q.bound_met);
        assert_eq!(q.bound_failures.len(), 3, "{:?}", q.bound_failures);
        assert_eq!(q.worst.len(), 1);
        assert_eq!((q.worst[0].tet, q.worst[0].surface_vertices), (0, 3));
        assert_eq!(q.worst[0].surface_tags, vec![1]);
        assert_eq!(q.min_dihedral_histogram[0], 1);
    }
}
