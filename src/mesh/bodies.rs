//! Each region's boundary in the tet mesh as a body: the faces of its tets not
//! shared with another of its tets, checked as a closed 2-manifold with a genus.
//! The surface stage made every particle one such body; this tells what the
//! solver and the per-particle STLs get after the tets and the sliver removal.

use rayon::prelude::*;
use serde::Serialize;

use crate::model::{TetMesh, MATRIX_LABEL};
use crate::shared::topology::{body_topology, BodyTopology};

/// The boundary topology of one region of the mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct RegionBody {
    pub region: u32,
    #[serde(flatten)]
    pub topology: BodyTopology,
}

/// The boundary of every region but the matrix (particles and pores), by region id.
pub fn region_bodies(mesh: &TetMesh) -> Vec<RegionBody> {
    let mut faces: Vec<(u32, [u32; 3], [u32; 3])> = mesh
        .tets
        .par_iter()
        .zip(&mesh.tet_region)
        .filter(|(_, &region)| region != MATRIX_LABEL)
        .flat_map_iter(|(&[a, b, c, d], &region)| {
            // Outward for a positively oriented tet.
            [[b, c, d], [a, d, c], [a, b, d], [a, c, b]].map(|f| {
                let mut key = f;
                key.sort_unstable();
                (region, key, f)
            })
        })
        .collect();
    faces.par_sort_unstable();
    // A face met twice within a region is inside it.
    let mut boundary: Vec<(u32, [u32; 3])> = Vec::with_capacity(faces.len() / 4);
    let mut i = 0;
    while i < faces.len() {
        let same = faces[i..]
            .iter()
            .take_while(|x| x.0 == faces[i].0 && x.1 == faces[i].1)
            .count();
        if same == 1 {
            boundary.push((faces[i].0, faces[i].2));
        }
        i += same;
    }
    let per_region: Vec<&[(u32, [u32; 3])]> = boundary.chunk_by(|x, y| x.0 == y.0).collect();
    per_region
        .par_iter()
        .map(|chunk| {
            let triangles: Vec<[u32; 3]> = chunk.iter().map(|x| x.1).collect();
            RegionBody {
                region: chunk[0].0,
                topology: body_topology(&triangles),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TagTable;

    /// Two positive tets of region 2 sharing only the edge (0, 1), and one of
    /// region 3 apart.
    fn mesh_with_regions(second: u32) -> TetMesh {
        let points = vec![
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, -1.0, 0.0],
        ];
        let tets = vec![[0, 2, 3, 1], [0, 4, 5, 1]];
        TetMesh {
            points,
            tets,
            tet_region: vec![2, second],
            faces: Vec::new(),
            face_tag: Vec::new(),
            tags: TagTable::default(),
            sample: None,
        }
    }

    #[test]
    fn regions_touching_themselves_along_an_edge_are_reported() {
        let bodies = region_bodies(&mesh_with_regions(2));
        assert_eq!(bodies.len(), 1);
        let t = bodies[0].topology;
        assert_eq!((t.bodies, t.non_manifold_edges, t.genus), (1, 1, None));
        let apart = region_bodies(&mesh_with_regions(3));
        assert_eq!(apart.len(), 2);
        for b in apart {
            assert_eq!((b.topology.bodies, b.topology.genus), (1, Some(0)), "{b:?}");
        }
    }
}
