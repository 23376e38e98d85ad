//! Which tets a boundary or interface face belongs to: what element-based formats
//! (Abaqus surfaces) and entity topologies (Gmsh bounding surfaces) need.

use std::collections::HashMap;

use crate::model::TetMesh;

/// The faces of a tet opposite each vertex, in the Abaqus C3D4 face order
/// (S1 = 1-2-3, S2 = 1-4-2, S3 = 2-4-3, S4 = 3-4-1, 1-based node positions).
pub const C3D4_FACES: [[usize; 3]; 4] = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]];

/// A tet and the index (0..4, in [`C3D4_FACES`] order) of its face on a mesh face.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Side {
    pub tet: usize,
    pub face: u8,
}

/// For each face of the mesh, the tets on its sides (one on the outer boundary, two
/// on an interface), in tet order.
pub fn face_sides(mesh: &TetMesh) -> Vec<Vec<Side>> {
    let key = |mut f: [u32; 3]| {
        f.sort_unstable();
        f
    };
    let index: HashMap<[u32; 3], usize> = mesh
        .faces
        .iter()
        .enumerate()
        .map(|(i, &f)| (key(f), i))
        .collect();
    let mut sides = vec![Vec::with_capacity(2); mesh.faces.len()];
    for (t, tet) in mesh.tets.iter().enumerate() {
        for (k, local) in C3D4_FACES.iter().enumerate() {
            if let Some(&f) = index.get(&key(local.map(|i| tet[i]))) {
                sides[f].push(Side {
                    tet: t,
                    face: k as u8,
                });
            }
        }
    }
    sides
}
