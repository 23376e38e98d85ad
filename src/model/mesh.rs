//! The tet mesh: points, tets with a region id, boundary and interface faces with a
//! tag id, and the names of both; small vector helpers.

use super::{SampleShape, TagTable};

/// A linear tetrahedral mesh with a region id per tet and a tag id per face.
#[derive(Debug, Clone, Default)]
pub struct TetMesh {
    /// World coordinates `(x, y, z)` in mm.
    pub points: Vec<[f64; 3]>,
    /// Positively oriented: `(b - a) . ((c - a) x (d - a)) > 0`.
    pub tets: Vec<[u32; 4]>,
    pub tet_region: Vec<u32>,
    /// Boundary and interface triangles.
    pub faces: Vec<[u32; 3]>,
    pub face_tag: Vec<u32>,
    pub tags: TagTable,
    /// The analytic sample surface the outer vertices lie on, when known; a
    /// second-order export puts the mid-side nodes of its faces on it.
    pub sample: Option<SampleShape>,
}

impl TetMesh {
    /// Signed volume of tet `t` in mm^3.
    pub fn tet_volume(&self, t: usize) -> f64 {
        let [a, b, c, d] = self.tets[t].map(|i| self.points[i as usize]);
        signed_volume(a, b, c, d)
    }
}

/// Signed volume of the tetrahedron `abcd`.
pub fn signed_volume(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    let u = sub(b, a);
    let v = sub(c, a);
    let w = sub(d, a);
    dot(u, cross(v, w)) / 6.0
}

pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
