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

use super::grid::CellGrid;
use super::min_angle_deg;
use crate::model::mesh_math::{bounding_box, closest_on_triangle, cross, dot, norm, sub};
use crate::model::RemeshedPatch;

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

    fn split_long_edges(&mut self) {
        for _ in 0..8 {
            let mut long: Vec<(f64, u32, u32)> = self
                .edges()
                .into_iter()
                .filter_map(|(a, b)| {
                    let ratio = self.length(a, b) / self.target(a, b);
                    (ratio > SPLIT_ABOVE).then_some((ratio, a, b))
                })
                .collect();
            if long.is_empty() {
                return;
            }
            long.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
            let mut split = 0;
            for (_, a, b) in long {
                if self.length(a, b) > SPLIT_ABOVE * self.target(a, b) && self.split(a, b) {
                    split += 1;
                }
            }
            if split == 0 {
                return;
            }
        }
    }

    /// Splits an interior edge at its midpoint.
    fn split(&mut self, a: u32, b: u32) -> bool {
        if self.at_held(a, b) {
            return false;
        }
        let Some((faces, _)) = self.interior_edge(a, b) else {
            return false;
        };
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let m = self.pos.len() as u32;
        self.pos.push([0, 1, 2].map(|k| 0.5 * (pa[k] + pb[k])));
        self.size.push(self.target(a, b));
        self.origin.push(None);
        self.held.push(false);
        self.at.push(Vec::new());
        for t in faces {
            let tri = self.tris[t as usize];
            let k = (0..3)
                .find(|&k| {
                    let (x, y) = (tri[k], tri[(k + 1) % 3]);
                    (x, y) == (a, b) || (x, y) == (b, a)
                })
                .unwrap();
            let (x, y, z) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            self.remove_triangle(t);
            self.add_triangle([x, m, z]);
            self.add_triangle([m, y, z]);
        }
        true
    }

    fn collapse_short_edges(&mut self) {
        let mut short: Vec<(f64, u32, u32)> = self
            .edges()
            .into_iter()
            .filter_map(|(a, b)| {
                let ratio = self.length(a, b) / self.target(a, b);
                (ratio < COLLAPSE_BELOW).then_some((ratio, a, b))
            })
            .collect();
        short.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        for (_, a, b) in short {
            let alive = |w: &Work, v: u32| !w.at[v as usize].is_empty();
            if alive(self, a)
                && alive(self, b)
                && self.length(a, b) < COLLAPSE_BELOW * self.target(a, b)
            {
                self.collapse(a, b);
            }
        }
    }

    /// Collapses edge (a, b) of two free vertices into its midpoint if that
    /// keeps the patch valid.
    fn collapse(&mut self, a: u32, b: u32) -> bool {
        if self.at_held(a, b) {
            return false;
        }
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let place = [0, 1, 2].map(|k| 0.5 * (pa[k] + pb[k]));
        let (keep, gone) = (a, b);
        let Some((faces, opposite)) = self.interior_edge(a, b) else {
            return false;
        };
        // Link condition: a and b share exactly the two vertices across the edge.
        let (na, nb) = (self.neighbours(a), self.neighbours(b));
        let common: Vec<u32> = na
            .iter()
            .copied()
            .filter(|x| nb.binary_search(x).is_ok())
            .collect();
        if common.len() != 2 || !common.contains(&opposite[0]) || !common.contains(&opposite[1]) {
            return false;
        }
        // Neither vertex across may be left with two edges.
        if opposite.iter().any(|&c| self.neighbours(c).len() <= 3) {
            return false;
        }
        let new_size = self.target(a, b);
        // No new edge longer than the split bound, no triangle turned or thin.
        for &v in na.iter().chain(&nb) {
            if v == a || v == b {
                continue;
            }
            let length = norm(sub(place, self.pos[v as usize]));
            if length > SPLIT_ABOVE * 0.5 * (new_size + self.size[v as usize]) {
                return false;
            }
        }
        let changed: Vec<u32> = self.at[a as usize]
            .iter()
            .chain(&self.at[b as usize])
            .copied()
            .filter(|t| !faces.contains(t))
            .collect::<BTreeSet<u32>>()
            .into_iter()
            .collect();
        for &t in &changed {
            let before = self.corners(t);
            let after = self.tris[t as usize].map(|v| {
                if v == a || v == b {
                    place
                } else {
                    self.pos[v as usize]
                }
            });
            let (Some(n0), Some(n1)) =
                (unit(triangle_normal(before)), unit(triangle_normal(after)))
            else {
                return false;
            };
            if dot(n0, n1) < MAX_TURN_COS
                || min_angle_deg(after) < MIN_ANGLE_DEG.min(min_angle_deg(before))
            {
                return false;
            }
        }
        for t in faces {
            self.remove_triangle(t);
        }
        for t in self.at[gone as usize].clone() {
            let tri = self.tris[t as usize].map(|v| if v == gone { keep } else { v });
            self.remove_triangle(t);
            self.add_triangle(tri);
        }
        self.pos[keep as usize] = place;
        self.size[keep as usize] = new_size;
        self.origin[keep as usize] = None;
        true
    }

    fn equalize_valences(&mut self) {
        let border: Vec<bool> = {
            let mut border = vec![false; self.pos.len()];
            for (a, b) in self.edges() {
                if self.edge_triangles(a, b).len() != 2 {
                    border[a as usize] = true;
                    border[b as usize] = true;
                }
            }
            border
        };
        let ideal = |v: u32| if border[v as usize] { 4 } else { 6 };
        for (a, b) in self.edges() {
            if self.at_held(a, b) {
                continue;
            }
            let Some((faces, [c, d])) = self.interior_edge(a, b) else {
                continue;
            };
            // A new edge between two held vertices would be a chord across the
            // border, cutting the neighbouring patch where it meets this one at
            // a sharp angle.
            if self.neighbours(c).contains(&d) || (self.held[c as usize] && self.held[d as usize]) {
                continue;
            }
            let valence = |v: u32| self.neighbours(v).len() as i64;
            let deviation = |va: i64, vb: i64, vc: i64, vd: i64| {
                (va - ideal(a)).abs()
                    + (vb - ideal(b)).abs()
                    + (vc - ideal(c)).abs()
                    + (vd - ideal(d)).abs()
            };
            let (va, vb, vc, vd) = (valence(a), valence(b), valence(c), valence(d));
            if va <= 3 || vb <= 3 {
                continue;
            }
            if deviation(va - 1, vb - 1, vc + 1, vd + 1) >= deviation(va, vb, vc, vd) {
                continue;
            }
            self.flip(faces, a, b, c, d);
        }
    }

    /// Flips edges whose two triangles lie nearly in one plane where that raises
    /// their smallest angle (towards a Delaunay triangulation): a thin surface
    /// triangle makes thin tets on it.
    fn improve_angles(&mut self) {
        for _ in 0..ANGLE_FLIP_PASSES {
            let mut flipped = 0;
            for (a, b) in self.edges() {
                if self.at_held(a, b) {
                    continue;
                }
                let Some((faces, [c, d])) = self.interior_edge(a, b) else {
                    continue;
                };
                if self.neighbours(c).contains(&d)
                    || (self.held[c as usize] && self.held[d as usize])
                {
                    continue;
                }
                let normals = faces.map(|t| unit(triangle_normal(self.corners(t))));
                let (Some(n0), Some(n1)) = (normals[0], normals[1]) else {
                    continue;
                };
                if dot(n0, n1) < PLANAR_COS {
                    continue;
                }
                let old = faces
                    .iter()
                    .map(|&t| min_angle_deg(self.corners(t)))
                    .fold(f64::INFINITY, f64::min);
                let new = [[a, c, d], [b, c, d]]
                    .iter()
                    .map(|t| min_angle_deg(t.map(|v| self.pos[v as usize])))
                    .fold(f64::INFINITY, f64::min);
                if new > old + 1.0 && self.flip(faces, a, b, c, d) {
                    flipped += 1;
                }
            }
            if flipped == 0 {
                return;
            }
        }
    }

    /// Flips edge (a, b) to (c, d) if the two new triangles keep the old ones'
    /// orientation and no angle drops below the lesser of `MIN_ANGLE_DEG` and
    /// the old triangles' smallest.
    fn flip(&mut self, faces: [u32; 2], a: u32, b: u32, c: u32, d: u32) -> bool {
        // The triangle with a before b in its order keeps its orientation.
        let first = self.tris[faces[0] as usize];
        let k = first.iter().position(|&x| x == a).unwrap();
        let (x, y) = if first[(k + 1) % 3] == b {
            (a, b)
        } else {
            (b, a)
        };
        // first is (x, y, c0) with c0 its opposite vertex.
        let c0 = if first.contains(&c) { c } else { d };
        let d0 = if c0 == c { d } else { c };
        let new = [[x, d0, c0], [y, c0, d0]];
        let old_min = faces
            .iter()
            .map(|&t| min_angle_deg(self.corners(t)))
            .fold(f64::INFINITY, f64::min);
        let old_normal = faces
            .iter()
            .map(|&t| triangle_normal(self.corners(t)))
            .fold([0.0; 3], |s, n| [s[0] + n[0], s[1] + n[1], s[2] + n[2]]);
        let Some(old_normal) = unit(old_normal) else {
            return false;
        };
        for tri in new {
            let p = tri.map(|v| self.pos[v as usize]);
            let Some(n) = unit(triangle_normal(p)) else {
                return false;
            };
            if dot(n, old_normal) < MAX_TURN_COS || min_angle_deg(p) < MIN_ANGLE_DEG.min(old_min) {
                return false;
            }
        }
        for t in faces {
            self.remove_triangle(t);
        }
        for tri in new {
            self.add_triangle(tri);
        }
        true
    }

    /// Moves every free vertex towards the area-weighted centroid of its
    /// triangles, in its tangent plane, then onto the input surface; a move that
    /// would turn a triangle by more than 60 degrees is not made.
    fn relax(&mut self, surface: &Projector) {
        let moves: Vec<Option<([f64; 3], f64)>> = (0..self.pos.len() as u32)
            .map(|v| {
                if self.held[v as usize] || self.at[v as usize].is_empty() {
                    return None;
                }
                let mut centroid = [0.0; 3];
                let mut normal = [0.0; 3];
                let mut weight = 0.0;
                for &t in &self.at[v as usize] {
                    let p = self.corners(t);
                    let n = triangle_normal(p);
                    let area = 0.5 * norm(n);
                    for k in 0..3 {
                        centroid[k] += area * (p[0][k] + p[1][k] + p[2][k]) / 3.0;
                        normal[k] += n[k];
                    }
                    weight += area;
                }
                let normal = unit(normal)?;
                if weight == 0.0 {
                    return None;
                }
                let c = centroid.map(|x| x / weight);
                let p = self.pos[v as usize];
                let off = dot(sub(p, c), normal);
                let target = [0, 1, 2].map(|k| c[k] + off * normal[k]);
                Some(surface.project(target))
            })
            .collect();
        for (v, m) in moves.into_iter().enumerate() {
            let Some((place, size)) = m else { continue };
            let v = v as u32;
            let ok =
                self.at[v as usize].iter().all(|&t| {
                    let before = self.corners(t);
                    let after = self.tris[t as usize].map(|w| {
                        if w == v {
                            place
                        } else {
                            self.pos[w as usize]
                        }
                    });
                    match (unit(triangle_normal(before)), unit(triangle_normal(after))) {
                        (Some(n0), Some(n1)) => dot(n0, n1) >= MAX_TURN_COS,
                        _ => false,
                    }
                });
            if ok {
                self.pos[v as usize] = place;
                self.size[v as usize] = size;
                self.origin[v as usize] = None;
            }
        }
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
        (points, triangles, kept)
    }
}

/// Closest points on the input triangles, through a uniform grid of their boxes,
/// and the size there (interpolated from the input points').
struct Projector<'a> {
    points: &'a [[f64; 3]],
    triangles: &'a [[u32; 3]],
    size: &'a [f64],
    grid: CellGrid,
    /// Triangles per cell, by cell index.
    cells: Vec<Vec<u32>>,
}

impl<'a> Projector<'a> {
    fn new(points: &'a [[f64; 3]], triangles: &'a [[u32; 3]], size: &'a [f64]) -> Self {
        let mean_edge = triangles
            .iter()
            .map(|t| norm(sub(points[t[0] as usize], points[t[1] as usize])))
            .sum::<f64>()
            / triangles.len().max(1) as f64;
        // About two edges per cell, and no more than 128 cells along an axis.
        let grid = CellGrid::over(points, 2.0 * mean_edge, 128);
        let mut cells = vec![Vec::new(); grid.len()];
        for (t, tri) in triangles.iter().enumerate() {
            let (lo, hi) = bounding_box(&tri.map(|v| points[v as usize]));
            let (a, b) = (grid.coords(lo), grid.coords(hi));
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for l in a[2]..=b[2] {
                        cells[grid.index([i, j, l])].push(t as u32);
                    }
                }
            }
        }
        Projector {
            points,
            triangles,
            size,
            grid,
            cells,
        }
    }

    /// The closest point of the input triangles to `p`, and the size there.
    fn project(&self, p: [f64; 3]) -> ([f64; 3], f64) {
        let grid = &self.grid;
        let centre = grid.coords(p);
        let mut best: Option<(f64, [f64; 3], f64)> = None;
        let mut ring = 0usize;
        loop {
            let lo = centre.map(|c| c.saturating_sub(ring));
            let hi = [0, 1, 2].map(|k| (centre[k] + ring).min(grid.dims[k] - 1));
            for i in lo[0]..=hi[0] {
                for j in lo[1]..=hi[1] {
                    for l in lo[2]..=hi[2] {
                        // Only the shell of this ring is new.
                        let on_shell = [i, j, l]
                            .iter()
                            .zip(centre)
                            .any(|(&x, c)| x.abs_diff(c) == ring);
                        if !on_shell {
                            continue;
                        }
                        for &t in &self.cells[grid.index([i, j, l])] {
                            let tri = self.triangles[t as usize];
                            let corners = tri.map(|v| self.points[v as usize]);
                            let (q, bary) = closest_on_triangle(p, corners);
                            let d = norm(sub(p, q));
                            if best.is_none_or(|(bd, ..)| d < bd) {
                                let size =
                                    (0..3).map(|k| bary[k] * self.size[tri[k] as usize]).sum();
                                best = Some((d, q, size));
                            }
                        }
                    }
                }
            }
            // Every triangle that reaches into the cells seen so far has been
            // tried: a point closer than the nearest unseen cell is the closest.
            let covered = (0..3)
                .map(|k| {
                    let below = if lo[k] == 0 {
                        f64::INFINITY
                    } else {
                        p[k] - (grid.origin[k] + lo[k] as f64 * grid.cell)
                    };
                    let above = if hi[k] == grid.dims[k] - 1 {
                        f64::INFINITY
                    } else {
                        grid.origin[k] + (hi[k] + 1) as f64 * grid.cell - p[k]
                    };
                    below.min(above)
                })
                .fold(f64::INFINITY, f64::min);
            let whole = lo == [0, 0, 0] && hi == grid.dims.map(|d| d - 1);
            if let Some((d, q, size)) = best {
                if d <= covered || whole {
                    return (q, size);
                }
            } else if whole {
                return (p, self.size.first().copied().unwrap_or(1.0));
            }
            ring += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit-radius sphere from a subdivided octahedron, and a disc patch
    /// (its upper cap) with the cap's border held.
    fn sphere(levels: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
        let mut points: Vec<[f64; 3]> = vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        let mut tris: Vec<[u32; 3]> = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        for _ in 0..levels {
            let mut mid = std::collections::HashMap::new();
            let mut next = Vec::new();
            for t in &tris {
                let m = [0, 1, 2].map(|k| {
                    let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                    *mid.entry((a, b)).or_insert_with(|| {
                        let (pa, pb) = (points[a as usize], points[b as usize]);
                        let p = unit([0, 1, 2].map(|i| pa[i] + pb[i])).unwrap();
                        points.push(p);
                        points.len() as u32 - 1
                    })
                });
                next.push([t[0], m[0], m[2]]);
                next.push([m[0], t[1], m[1]]);
                next.push([m[2], m[1], t[2]]);
                next.push([m[0], m[1], m[2]]);
            }
            tris = next;
        }
        (points, tris)
    }

    fn edge_lengths(points: &[[f64; 3]], tris: &[[u32; 3]]) -> Vec<f64> {
        tris.iter()
            .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .map(|(a, b)| norm(sub(points[a as usize], points[b as usize])))
            .collect()
    }

    fn closed_and_oriented(tris: &[[u32; 3]]) -> bool {
        let mut directed = std::collections::HashMap::new();
        for t in tris {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
            }
        }
        directed
            .iter()
            .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1))
    }

    #[test]
    fn closed_sphere_follows_a_graded_size_and_stays_closed_on_the_sphere() {
        let (points, tris) = sphere(4);
        // Fine (0.1) at the north pole, coarse (0.4) at the south.
        let size: Vec<f64> = points.iter().map(|p| 0.25 - 0.15 * p[2]).collect();
        let held = vec![false; points.len()];
        let (out, out_tris, kept) = remesh_patch(&points, &tris, &held, &size, 5);
        assert!(closed_and_oriented(&out_tris));
        assert!(kept.iter().all(Option::is_none));
        for p in &out {
            assert!((norm(*p) - 1.0).abs() < 0.02, "off the sphere: {p:?}");
        }
        let mean = |pred: &dyn Fn(f64) -> bool| {
            let l: Vec<f64> = out_tris
                .iter()
                .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
                .filter(|&(a, b)| pred(0.5 * (out[a as usize][2] + out[b as usize][2])))
                .map(|(a, b)| norm(sub(out[a as usize], out[b as usize])))
                .collect();
            l.iter().sum::<f64>() / l.len() as f64
        };
        let north = mean(&|z| z > 0.8);
        let south = mean(&|z| z < -0.8);
        assert!((0.08..0.16).contains(&north), "north {north}");
        assert!((0.3..0.5).contains(&south), "south {south}");
        let worst = out_tris
            .iter()
            .map(|t| min_angle_deg(t.map(|v| out[v as usize])))
            .fold(f64::INFINITY, f64::min);
        assert!(worst > 20.0, "worst angle {worst}");
    }

    #[test]
    fn a_patch_keeps_its_held_border_and_coarsens_inside() {
        let (points, tris) = sphere(4);
        // The cap above z = 0.3: its border vertices are held.
        let keep: Vec<[u32; 3]> = tris
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&v| points[v as usize][2] > 0.3))
            .collect();
        let held = vec![false; points.len()];
        let size = vec![0.3; points.len()];
        let (out, out_tris, kept) = remesh_patch(&points, &keep, &held, &size, 5);
        let border = |tris: &[[u32; 3]]| -> BTreeSet<(u32, u32)> {
            let mut count = std::collections::HashMap::new();
            for t in tris {
                for k in 0..3 {
                    let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                    *count.entry((a, b)).or_insert(0) += 1;
                }
            }
            count
                .into_iter()
                .filter(|&(_, n)| n == 1)
                .map(|(e, _)| e)
                .collect()
        };
        let before = border(&keep);
        let after: BTreeSet<(u32, u32)> = border(&out_tris)
            .into_iter()
            .map(|(a, b)| {
                let (a, b) = (kept[a as usize].unwrap(), kept[b as usize].unwrap());
                (a.min(b), a.max(b))
            })
            .collect();
        assert_eq!(before, after);
        for (k, p) in kept.iter().zip(&out) {
            if let Some(k) = k {
                assert_eq!(points[*k as usize], *p);
            }
        }
        assert!(
            out_tris.len() * 2 < keep.len(),
            "{} of {}",
            out_tris.len(),
            keep.len()
        );
        let interior: Vec<f64> = edge_lengths(&out, &out_tris);
        let mean = interior.iter().sum::<f64>() / interior.len() as f64;
        assert!(mean > 0.15, "mean edge {mean}");
    }
}
