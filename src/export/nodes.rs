//! The nodes of the elements as the writers see them: the mesh's own (4-node tets,
//! 3-node triangles) or second order (10-node tets, 6-node triangles), with a
//! mid-side node on every edge, on the analytic cylinder where the edge lies on it.

use std::borrow::Cow;
use std::collections::HashMap;

use super::cohesive::{self, CohesiveFaces};
use crate::error::{Error, Result};
use crate::model::mesh_math::{cross, dot, sub};
use crate::model::{FaceTag, SampleFace, SampleShape, TetMesh};

/// A tet's edges in the order of its mid-side nodes 4..9 (VTK's and Abaqus C3D10's;
/// Gmsh swaps the last two).
pub const TET_EDGES: [[usize; 2]; 6] = [[0, 1], [1, 2], [2, 0], [0, 3], [1, 3], [2, 3]];
/// A triangle's edges in the order of its mid-side nodes 3..5.
pub const TRIANGLE_EDGES: [[usize; 2]; 3] = [[0, 1], [1, 2], [2, 0]];
/// Node `k` of a Gmsh 10-node tet is node `GMSH_TET10[k]` of ours.
pub const GMSH_TET10: [usize; 10] = [0, 1, 2, 3, 4, 5, 6, 7, 9, 8];

/// Points and element node lists, flat (`per_tet` and `per_face` nodes each).
pub struct ElementNodes<'a> {
    pub points: Cow<'a, [[f64; 3]]>,
    tets: Cow<'a, [u32]>,
    faces: Cow<'a, [u32]>,
    pub per_tet: usize,
    pub per_face: usize,
    /// Cohesive 6-node wedges (see [`super::cohesive`]) and the face tag of each.
    wedges: Vec<[u32; 6]>,
    wedge_tags: Vec<u32>,
}

impl<'a> ElementNodes<'a> {
    /// The mesh's elements at `order` 1 (borrowed) or 2.
    pub fn new(mesh: &'a TetMesh, order: u8) -> Result<ElementNodes<'a>> {
        match order {
            1 => Ok(ElementNodes {
                points: Cow::Borrowed(&mesh.points),
                tets: Cow::Borrowed(mesh.tets.as_flattened()),
                faces: Cow::Borrowed(mesh.faces.as_flattened()),
                per_tet: 4,
                per_face: 3,
                wedges: Vec::new(),
                wedge_tags: Vec::new(),
            }),
            2 => Ok(quadratic(mesh)),
            _ => Err(Error::parameter(
                format!("element order {order} is not 1 or 2"),
                "give `export.order` 1 (4-node tets) or 2 (10-node tets)",
            )),
        }
    }

    /// The mesh at order 1 split for cohesive elements on the faces `which`
    /// selects (borrowed, with no wedges, for none).
    pub fn cohesive(mesh: &'a TetMesh, which: CohesiveFaces) -> ElementNodes<'a> {
        if which == CohesiveFaces::None {
            return ElementNodes::new(mesh, 1).expect("order 1");
        }
        let split = cohesive::split(mesh, which);
        ElementNodes {
            points: Cow::Owned(split.points),
            tets: Cow::Owned(split.tets.into_flattened()),
            faces: Cow::Owned(split.faces.into_flattened()),
            per_tet: 4,
            per_face: 3,
            wedges: split.wedges,
            wedge_tags: split.wedge_tags,
        }
    }

    /// The cohesive wedges: six nodes each, and their face tag ids.
    pub fn wedges(&self) -> (&[[u32; 6]], &[u32]) {
        (&self.wedges, &self.wedge_tags)
    }

    pub fn tet(&self, t: usize) -> &[u32] {
        &self.tets[t * self.per_tet..(t + 1) * self.per_tet]
    }

    pub fn face(&self, f: usize) -> &[u32] {
        &self.faces[f * self.per_face..(f + 1) * self.per_face]
    }

    pub fn tet_count(&self) -> usize {
        self.tets.len() / self.per_tet
    }

    pub fn face_count(&self) -> usize {
        self.faces.len() / self.per_face
    }

    pub fn quadratic(&self) -> bool {
        self.per_tet == 10
    }
}

/// Whether face `f` lies on the lateral surface of the sample cylinder: an outer
/// face whose vertices are on it and whose normal is horizontal.
fn on_cylinder_wall(mesh: &TetMesh, f: usize, radius: f64, centre: [f64; 2]) -> bool {
    let outer = matches!(
        mesh.tags.face_tag(mesh.face_tag[f]),
        Some(FaceTag::Lateral | FaceTag::Cut(_, SampleFace::Lateral))
    );
    if !outer {
        return false;
    }
    let p = mesh.faces[f].map(|v| mesh.points[v as usize]);
    let on = p.iter().all(|q| {
        let r = (q[0] - centre[0]).hypot(q[1] - centre[1]);
        (r - radius).abs() <= 1e-6 * radius
    });
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    on && n[2].abs() < 0.5 * dot(n, n).sqrt()
}

fn quadratic(mesh: &TetMesh) -> ElementNodes<'static> {
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    // Edges on the cylinder wall, whose mid-side nodes go onto it.
    let cylinder = match mesh.sample {
        Some(SampleShape::Cylinder(c)) => Some(c),
        _ => None,
    };
    let mut wall_edges: HashMap<(u32, u32), ()> = HashMap::new();
    if let Some(c) = cylinder {
        for (f, face) in mesh.faces.iter().enumerate() {
            if on_cylinder_wall(mesh, f, c.radius, c.centre) {
                for [i, j] in TRIANGLE_EDGES {
                    wall_edges.insert(key(face[i], face[j]), ());
                }
            }
        }
    }
    let mut points = mesh.points.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::with_capacity(mesh.tets.len() * 2);
    let mut node = |a: u32, b: u32, points: &mut Vec<[f64; 3]>| -> u32 {
        *mid.entry(key(a, b)).or_insert_with(|| {
            let (p, q) = (points[a as usize], points[b as usize]);
            let mut m = [0, 1, 2].map(|k| 0.5 * (p[k] + q[k]));
            if let (Some(c), true) = (cylinder, wall_edges.contains_key(&key(a, b))) {
                let (dx, dy) = (m[0] - c.centre[0], m[1] - c.centre[1]);
                let r = dx.hypot(dy);
                if r > 0.0 {
                    m[0] = c.centre[0] + dx * c.radius / r;
                    m[1] = c.centre[1] + dy * c.radius / r;
                }
            }
            points.push(m);
            (points.len() - 1) as u32
        })
    };
    let mut tets = Vec::with_capacity(mesh.tets.len() * 10);
    for t in &mesh.tets {
        tets.extend_from_slice(t);
        for [i, j] in TET_EDGES {
            tets.push(node(t[i], t[j], &mut points));
        }
    }
    let mut faces = Vec::with_capacity(mesh.faces.len() * 6);
    for f in &mesh.faces {
        faces.extend_from_slice(f);
        for [i, j] in TRIANGLE_EDGES {
            faces.push(node(f[i], f[j], &mut points));
        }
    }
    ElementNodes {
        points: Cow::Owned(points),
        tets: Cow::Owned(tets),
        faces: Cow::Owned(faces),
        per_tet: 10,
        per_face: 6,
        wedges: Vec::new(),
        wedge_tags: Vec::new(),
    }
}
