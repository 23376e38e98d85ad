//! Zero-thickness cohesive elements on the chosen interfaces, as fracture codes
//! take them (Abaqus/CalculiX `COH3D6`, Gmsh 6-node prisms, VTK wedges): every node
//! on such a face is duplicated so that the tets on either side have their own
//! copy, and each face becomes a 6-node wedge joining the two copies of its
//! triangle.
//!
//! The copies of a node are the groups of its tets that stay joined through faces
//! without a cohesive element: with `all`, one per region around the node
//! (N regions at a junction curve or a corner give N copies, the sample surface
//! included), with `interfaces` the particles touching each other share theirs.
//! This is the step done wrong by hand most often (one copy per node, as Gmsh's
//! Crack plugin makes, leaves triple lines joined).

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use crate::model::mesh_math::signed_volume;
use crate::model::{FaceTag, TetMesh};

/// Which faces get cohesive elements (`export.cohesive`, `--cohesive`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CohesiveFaces {
    /// None (the default): one conforming mesh.
    #[default]
    None,
    /// Matrix/particle faces (`interface_<l>`), pores' included.
    Interfaces,
    /// Particle/particle faces (`contact_<a>_<b>`).
    Contacts,
    /// Both.
    All,
}

impl CohesiveFaces {
    /// Whether a face of `tag` gets a cohesive element.
    pub fn selects(self, tag: FaceTag) -> bool {
        matches!(
            (self, tag),
            (
                CohesiveFaces::Interfaces | CohesiveFaces::All,
                FaceTag::Interface(_)
            ) | (
                CohesiveFaces::Contacts | CohesiveFaces::All,
                FaceTag::Contact(..)
            )
        )
    }
}

/// The mesh with its nodes duplicated across the chosen faces, and a wedge on each.
#[derive(Debug, Clone, Default)]
pub struct CohesiveSplit {
    /// The mesh's points, then the copies.
    pub points: Vec<[f64; 3]>,
    /// For each point, the mesh node it is (a copy's original).
    pub original: Vec<u32>,
    /// The mesh's tets, each on its own copies.
    pub tets: Vec<[u32; 4]>,
    /// The mesh's tagged faces on the copies of the tet behind them (of the lower
    /// region where a face has a tet on each side).
    pub faces: Vec<[u32; 3]>,
    /// Six-node wedges: nodes 1-2-3 on the lower region's side, ordered so that
    /// their normal points to the higher region; 4-5-6 the same points' copies on
    /// the higher region's side (Abaqus' `COH3D6` and Gmsh's prism order).
    pub wedges: Vec<[u32; 6]>,
    /// The face tag id of each wedge's face.
    pub wedge_tags: Vec<u32>,
}

/// Union-find over the tets' corners (4 per tet).
struct Corners(Vec<u32>);

impl Corners {
    fn root(&mut self, mut i: u32) -> u32 {
        while self.0[i as usize] != i {
            let up = self.0[self.0[i as usize] as usize];
            self.0[i as usize] = up;
            i = up;
        }
        i
    }

    fn join(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra != rb {
            // The smaller corner stays the root, so the numbering is stable.
            self.0[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

/// The corner of tet `t` at node `v`.
fn corner(mesh: &TetMesh, t: u32, v: u32) -> u32 {
    let k = mesh.tets[t as usize]
        .iter()
        .position(|&x| x == v)
        .expect("the node is a corner of the tet");
    4 * t + k as u32
}

/// Every face of every tet (sorted vertices) with its tet, sorted: a face inside
/// the mesh comes twice in a row.
fn sorted_tet_faces(mesh: &TetMesh) -> Vec<([u32; 3], u32)> {
    let mut tet_faces: Vec<([u32; 3], u32)> = Vec::with_capacity(4 * mesh.tets.len());
    for (t, tet) in mesh.tets.iter().enumerate() {
        for k in 0..4 {
            let mut f = [0u32; 3];
            let mut j = 0;
            for (i, &v) in tet.iter().enumerate() {
                if i != k {
                    f[j] = v;
                    j += 1;
                }
            }
            f.sort_unstable();
            tet_faces.push((f, t as u32));
        }
    }
    tet_faces.sort_unstable();
    tet_faces
}

/// The corners joined through every interior face that gets no wedge, and the
/// faces that get one with their two tets.
fn join_corners(
    mesh: &TetMesh,
    tet_faces: &[([u32; 3], u32)],
    which: CohesiveFaces,
) -> (Corners, HashMap<[u32; 3], [u32; 2]>) {
    let tagged: HashMap<[u32; 3], u32> = mesh
        .faces
        .iter()
        .zip(&mesh.face_tag)
        .map(|(f, &tag)| {
            let mut key = *f;
            key.sort_unstable();
            (key, tag)
        })
        .collect();
    let is_cut = |key: &[u32; 3]| {
        tagged
            .get(key)
            .and_then(|&id| mesh.tags.face_tag(id))
            .is_some_and(|tag| which.selects(tag))
    };
    let mut corners = Corners((0..4 * mesh.tets.len() as u32).collect());
    let mut cut = HashMap::new();
    for pair in tet_faces.windows(2) {
        let ((key, a), (other, b)) = (pair[0], pair[1]);
        if key != other {
            continue;
        }
        if is_cut(&key) {
            cut.insert(key, [a, b]);
            continue;
        }
        for v in key {
            corners.join(corner(mesh, a, v), corner(mesh, b, v));
        }
    }
    (corners, cut)
}

/// One node per group of joined corners: the first group at a mesh node (by its
/// smallest corner, so by tet index) keeps the node, the others are copies
/// numbered in order. Returns the points, each one's original, and the node of
/// each group's root corner.
fn number_copies(mesh: &TetMesh, corners: &mut Corners) -> (Vec<[f64; 3]>, Vec<u32>, Vec<u32>) {
    let n_corners = 4 * mesh.tets.len() as u32;
    let mut roots_at: Vec<Vec<u32>> = vec![Vec::new(); mesh.points.len()];
    for c in 0..n_corners {
        if corners.root(c) == c {
            roots_at[mesh.tets[c as usize / 4][c as usize % 4] as usize].push(c);
        }
    }
    let mut points = mesh.points.clone();
    let mut original: Vec<u32> = (0..mesh.points.len() as u32).collect();
    let mut node_of_root = vec![u32::MAX; n_corners as usize];
    for (v, roots) in roots_at.iter().enumerate() {
        for (i, &root) in roots.iter().enumerate() {
            node_of_root[root as usize] = if i == 0 {
                v as u32
            } else {
                points.push(mesh.points[v]);
                original.push(v as u32);
                points.len() as u32 - 1
            };
        }
    }
    (points, original, node_of_root)
}

/// Splits `mesh` for cohesive elements on the faces `which` selects.
pub fn split(mesh: &TetMesh, which: CohesiveFaces) -> CohesiveSplit {
    let tet_faces = sorted_tet_faces(mesh);
    let (mut corners, cut) = join_corners(mesh, &tet_faces, which);
    let (points, original, node_of_root) = number_copies(mesh, &mut corners);
    let mut node = |t: u32, v: u32| node_of_root[corners.root(corner(mesh, t, v)) as usize];
    let tets: Vec<[u32; 4]> = (0..mesh.tets.len() as u32)
        .map(|t| mesh.tets[t as usize].map(|v| node(t, v)))
        .collect();
    // A tagged face on the copies of its lower region's tet (or its only one).
    let mut tet_of_face: HashMap<[u32; 3], u32> = HashMap::new();
    for (key, t) in &tet_faces {
        let slot = tet_of_face.entry(*key).or_insert(*t);
        if mesh.tet_region[*t as usize] < mesh.tet_region[*slot as usize] {
            *slot = *t;
        }
    }
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| {
            let mut key = *f;
            key.sort_unstable();
            let t = tet_of_face[&key];
            f.map(|v| node(t, v))
        })
        .collect();
    let mut wedges = Vec::new();
    let mut wedge_tags = Vec::new();
    for (f, &tag) in mesh.faces.iter().zip(&mesh.face_tag) {
        let mut key = *f;
        key.sort_unstable();
        let Some(&[a, b]) = cut.get(&key) else {
            continue;
        };
        let (low, high) = if mesh.tet_region[a as usize] <= mesh.tet_region[b as usize] {
            (a, b)
        } else {
            (b, a)
        };
        let apex = *mesh.tets[low as usize]
            .iter()
            .find(|v| !key.contains(v))
            .expect("a tet has a corner off each face");
        let p = |v: u32| mesh.points[v as usize];
        // Normal from the lower region's tet towards the higher's.
        let mut tri = key;
        if signed_volume(p(tri[0]), p(tri[1]), p(tri[2]), p(apex)) > 0.0 {
            tri.swap(1, 2);
        }
        let bottom = tri.map(|v| node(low, v));
        let top = tri.map(|v| node(high, v));
        wedges.push([bottom[0], bottom[1], bottom[2], top[0], top[1], top[2]]);
        wedge_tags.push(tag);
    }
    CohesiveSplit {
        points,
        original,
        tets,
        faces,
        wedges,
        wedge_tags,
    }
}
