//! Isotropic remeshing of one patch to a size that varies along it (the sizing
//! field of `sizing`), after Botsch and Kobbelt: split edges longer than 4/3 of
//! the local size, collapse those shorter than 4/5 of it, flip towards regular
//! valences, relax tangentially and project back onto the input triangles.
//!
//! CGAL 5.5's isotropic remeshing takes one edge length per call, hence this one.
//! Like the CGAL path it holds the border and every edge at a held vertex:
//! changing the triangles along the junction curves left slivers where particles
//! meet the sample surface at a grazing angle. Everything runs in a fixed order,
//! so the result does not depend on the threads.

use std::collections::BTreeSet;

use super::backend::RemeshedPatch;
use super::min_angle_deg;
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::shared::buckets::BucketGrid;
use crate::shared::triangle_search::TriangleSearch;

mod ops;
mod project;
#[cfg(test)]
mod tests;

use project::Projector;

/// A flip or collapse may not leave an angle below this, nor turn a triangle by
/// more than `MAX_TURN_COS` (60 degrees).
const MIN_ANGLE_DEG: f64 = 10.0;
const MAX_TURN_COS: f64 = 0.5;
const SPLIT_ABOVE: f64 = 4.0 / 3.0;
/// Angle-raising flips only between triangles within 20 degrees of one plane, so
/// the surface keeps its shape; a few passes.
const PLANAR_COS: f64 = 0.94;
const ANGLE_FLIP_PASSES: usize = 4;
const COLLAPSE_BELOW: f64 = 4.0 / 5.0;

/// Remeshes a consistently oriented patch: `size` is the target edge length at
/// every input point, `held` marks the points that must stay (their edges on the
/// patch border are kept as they are).
pub(crate) fn remesh_patch(
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    held: &[bool],
    size: &[f64],
    iterations: u32,
) -> RemeshedPatch {
    let surface = Projector::new(points, triangles, size);
    let mut mesh = Work::new(points, triangles, held, size);
    for _ in 0..iterations {
        mesh.split_long_edges();
        mesh.collapse_short_edges();
        mesh.equalize_valences();
        mesh.relax(&surface);
    }
    mesh.improve_angles();
    mesh.output()
}

struct Work {
    pos: Vec<[f64; 3]>,
    size: Vec<f64>,
    /// The input point a vertex still is (held ones only; a moved one is new).
    origin: Vec<Option<u32>>,
    held: Vec<bool>,
    tris: Vec<[u32; 3]>,
    alive: Vec<bool>,
    /// Alive triangles at each vertex.
    at: Vec<Vec<u32>>,
}

fn unit(a: [f64; 3]) -> Option<[f64; 3]> {
    let n = norm(a);
    (n > 0.0).then(|| a.map(|x| x / n))
}

fn triangle_normal(p: [[f64; 3]; 3]) -> [f64; 3] {
    cross(sub(p[1], p[0]), sub(p[2], p[0]))
}

impl Work {
    fn new(points: &[[f64; 3]], triangles: &[[u32; 3]], held: &[bool], size: &[f64]) -> Work {
        let n = points.len();
        let mut at = vec![Vec::new(); n];
        for (t, tri) in triangles.iter().enumerate() {
            for &v in tri {
                at[v as usize].push(t as u32);
            }
        }
        let mut work = Work {
            pos: points.to_vec(),
            size: size.to_vec(),
            origin: (0..n as u32).map(Some).collect(),
            held: held.to_vec(),
            tris: triangles.to_vec(),
            alive: vec![true; triangles.len()],
            at,
        };
        // Border vertices, and the ends of edges with more than two triangles,
        // stay: the border is shared with the neighbouring patches.
        for (a, b) in work.edges() {
            if work.edge_triangles(a, b).len() != 2 {
                work.held[a as usize] = true;
                work.held[b as usize] = true;
            }
        }
        // A vertex whose triangles are not one fan (two sheets pinched at it) stays.
        for v in 0..n as u32 {
            if !work.held[v as usize] && !work.is_fan(v) {
                work.held[v as usize] = true;
            }
        }
        work
    }

    /// Every edge of the alive triangles once, `(low, high)`, sorted.
    fn edges(&self) -> Vec<(u32, u32)> {
        let mut edges: Vec<(u32, u32)> = self
            .tris
            .iter()
            .zip(&self.alive)
            .filter(|(_, &a)| a)
            .flat_map(|(t, _)| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .map(|(a, b)| (a.min(b), a.max(b)))
            .collect();
        edges.sort_unstable();
        edges.dedup();
        edges
    }

    fn edge_triangles(&self, a: u32, b: u32) -> Vec<u32> {
        self.at[a as usize]
            .iter()
            .copied()
            .filter(|&t| self.tris[t as usize].contains(&b))
            .collect()
    }

    /// The vertices joined to `v` by an edge, sorted.
    fn neighbours(&self, v: u32) -> Vec<u32> {
        let mut around: Vec<u32> = self.at[v as usize]
            .iter()
            .flat_map(|&t| self.tris[t as usize])
            .filter(|&x| x != v)
            .collect();
        around.sort_unstable();
        around.dedup();
        around
    }

    /// Whether the triangles at an interior vertex form one closed fan.
    fn is_fan(&self, v: u32) -> bool {
        let around = &self.at[v as usize];
        if around.is_empty() {
            return true;
        }
        // Walk from one triangle across edges at v; the fan is closed if it
        // returns having seen every triangle.
        let next = |t: u32| {
            let tri = self.tris[t as usize];
            let k = tri.iter().position(|&x| x == v).unwrap();
            tri[(k + 1) % 3]
        };
        let start = around[0];
        let mut t = start;
        let mut seen = 1;
        loop {
            let u = next(t);
            // The triangle across edge (v, u) has u before v in its order.
            let Some(&across) = around.iter().find(|&&s| {
                let tri = self.tris[s as usize];
                let k = tri.iter().position(|&x| x == v).unwrap();
                tri[(k + 2) % 3] == u
            }) else {
                return false;
            };
            if across == start {
                return seen == around.len();
            }
            t = across;
            seen += 1;
            if seen > around.len() {
                return false;
            }
        }
    }

    fn length(&self, a: u32, b: u32) -> f64 {
        norm(sub(self.pos[a as usize], self.pos[b as usize]))
    }

    fn target(&self, a: u32, b: u32) -> f64 {
        0.5 * (self.size[a as usize] + self.size[b as usize])
    }

    fn corners(&self, t: u32) -> [[f64; 3]; 3] {
        self.tris[t as usize].map(|v| self.pos[v as usize])
    }

    fn add_triangle(&mut self, tri: [u32; 3]) {
        let t = self.tris.len() as u32;
        self.tris.push(tri);
        self.alive.push(true);
        for v in tri {
            self.at[v as usize].push(t);
        }
    }

    fn remove_triangle(&mut self, t: u32) {
        self.alive[t as usize] = false;
        for v in self.tris[t as usize] {
            self.at[v as usize].retain(|&s| s != t);
        }
    }

    /// An edge at a held vertex stays as it is: it may be a junction edge with
    /// this patch on both sides (and another patch as well), and the triangles
    /// along the junction curves keep the curves' spacing (changing them left
    /// slivers where particles meet the sample surface at a grazing angle).
    fn at_held(&self, a: u32, b: u32) -> bool {
        self.held[a as usize] || self.held[b as usize]
    }

    /// An interior edge (two triangles) that is not on the border: its two
    /// triangles and the vertices opposite it.
    fn interior_edge(&self, a: u32, b: u32) -> Option<([u32; 2], [u32; 2])> {
        let faces = self.edge_triangles(a, b);
        if faces.len() != 2 {
            return None;
        }
        let opposite = |t: u32| {
            self.tris[t as usize]
                .into_iter()
                .find(|&x| x != a && x != b)
                .unwrap()
        };
        Some((
            [faces[0], faces[1]],
            [opposite(faces[0]), opposite(faces[1])],
        ))
    }

    fn output(self) -> RemeshedPatch {
        let mut index = vec![u32::MAX; self.pos.len()];
        let mut points = Vec::new();
        let mut kept = Vec::new();
        let mut triangles = Vec::new();
        for (t, tri) in self.tris.iter().enumerate() {
            if !self.alive[t] {
                continue;
            }
            triangles.push(tri.map(|v| {
                let v = v as usize;
                if index[v] == u32::MAX {
                    index[v] = points.len() as u32;
                    points.push(self.pos[v]);
                    kept.push(if self.held[v] { self.origin[v] } else { None });
                }
                index[v]
            }));
        }
        RemeshedPatch {
            points,
            triangles,
            source: kept,
        }
    }
}
