//! The surface net: voxel-face quads with their vertices classified for smoothing.
//!
//! An edge is a *feature* edge unless exactly two quads of the same patch (same tag,
//! same part of the sample boundary) meet there; feature edges form the junction
//! curves where three or more regions meet, the rim between top and lateral faces,
//! and non-manifold voxel contacts. A vertex with no feature edge moves on its patch,
//! one with two moves along its curve, any other (curve ends and branch points) is
//! a fixed corner. Vertices on the sample boundary are projected onto its analytic
//! surface after every move.

use rayon::prelude::*;

use super::extract::{Quad, VoxelFaces};
use crate::model::{FaceTag, Grid, SampleShape, OUTSIDE_LABEL};

/// Boundary part bits: one per plane `2 * world_axis + positive` (x-, x+, y-, y+,
/// z-, z+); for a cylinder the four x/y bits all mean "lateral".
pub(crate) type Parts = u8;
const XY_PARTS: Parts = 0b1111;
const Z_MIN: Parts = 1 << 4;
const Z_MAX: Parts = 1 << 5;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum VertexKind {
    /// Moves on its patch.
    Free,
    /// Moves along a junction curve.
    Curve,
    /// Stays where it is (after projection onto the boundary).
    Corner,
}

pub(crate) struct Net {
    pub quads: Vec<Quad>,
    pub quad_parts: Vec<Parts>,
    /// Voxel-corner positions, world mm: the unsmoothed surface.
    pub voxel_positions: Vec<[f64; 3]>,
    /// Valid fallback positions: voxel corners, projected onto the sample boundary.
    pub anchors: Vec<[f64; 3]>,
    pub kinds: Vec<VertexKind>,
    pub parts: Vec<Parts>,
    /// The tag shared by every quad around a vertex, if there is one.
    pub single_tag: Vec<Option<FaceTag>>,
    /// Smoothing neighbours: net neighbours of free vertices, curve neighbours of
    /// curve vertices, none for corners (CSR).
    neighbour_start: Vec<u32>,
    neighbours: Vec<u32>,
    /// Feature edges `(a, b)` with `a < b`.
    pub feature_edges: Vec<(u32, u32)>,
    /// Half-width of the box each vertex stays in around its voxel corner, (x, y, z) mm.
    pub half_box: [f64; 3],
    pub shape: Option<SampleShape>,
    /// Faces against the outside, and those of them not on the analytic surface.
    pub outer_faces: usize,
    pub outer_faces_off_shape: usize,
}

/// The boundary part of a face between a label and the outside: the part its
/// normal looks at (for a cap or box face, the nearer side along that axis), if the
/// face lies within 1.5 voxels of it. Other outer faces (a step in a ragged cap, an
/// enclosed void) are not on the analytic surface and are left unprojected.
fn quad_part(quad: &Quad, centre: [f64; 3], shape: &SampleShape, voxel: f64) -> Parts {
    if quad.outside != OUTSIDE_LABEL {
        return 0;
    }
    let near = 1.5 * voxel;
    // Quad axis 0 z, 1 y, 2 x; part planes are indexed by world axis x 0, y 1, z 2.
    let world_axis = 2 - quad.axis as usize;
    let (distance, part) = match shape {
        SampleShape::Cylinder(c) if world_axis < 2 => {
            let r = (centre[0] - c.centre[0]).hypot(centre[1] - c.centre[1]);
            ((r - c.radius).abs(), XY_PARTS)
        }
        SampleShape::Cylinder(c) => {
            let (top, bottom) = ((centre[2] - c.z_max).abs(), (centre[2] - c.z_min).abs());
            if top <= bottom {
                (top, Z_MAX)
            } else {
                (bottom, Z_MIN)
            }
        }
        SampleShape::Box(b) => {
            let k = world_axis;
            let (lo, hi) = ((centre[k] - b.min[k]).abs(), (centre[k] - b.max[k]).abs());
            if hi <= lo {
                (hi, 1 << (2 * k + 1))
            } else {
                (lo, 1 << (2 * k))
            }
        }
    };
    if distance <= near {
        part
    } else {
        0
    }
}

/// The quad edges: those between two quads of one patch (as both directed
/// pairs), and the feature edges (boundary, junction or a patch change), once each.
#[allow(clippy::type_complexity)]
fn classify_edges(quads: &[Quad], quad_parts: &[Parts]) -> (Vec<(u32, u32)>, Vec<(u32, u32)>) {
    // Every quad edge once per quad, grouped by edge.
    let mut edges: Vec<(u64, u32)> = quads
        .par_iter()
        .enumerate()
        .flat_map_iter(|(q, quad)| {
            (0..4).map(move |k| {
                let (a, b) = (quad.corners[k], quad.corners[(k + 1) % 4]);
                let (a, b) = if a < b { (a, b) } else { (b, a) };
                ((u64::from(a) << 32) | u64::from(b), q as u32)
            })
        })
        .collect();
    edges.par_sort_unstable();
    let same_patch = |p: u32, q: u32| {
        let (p, q) = (p as usize, q as usize);
        quads[p].tag == quads[q].tag && quad_parts[p] == quad_parts[q]
    };
    let mut net_pairs: Vec<(u32, u32)> = Vec::with_capacity(edges.len());
    let mut feature_edges = Vec::new();
    let mut start = 0;
    while start < edges.len() {
        let key = edges[start].0;
        let mut end = start + 1;
        while end < edges.len() && edges[end].0 == key {
            end += 1;
        }
        let (a, b) = ((key >> 32) as u32, key as u32);
        let regular = end - start == 2 && same_patch(edges[start].1, edges[start + 1].1);
        if regular {
            net_pairs.push((a, b));
            net_pairs.push((b, a));
        } else {
            feature_edges.push((a, b));
        }
        start = end;
    }
    (net_pairs, feature_edges)
}

/// A vertex on no feature edge is free, on two a curve vertex, else a corner.
fn vertex_kinds(n: usize, feature_edges: &[(u32, u32)]) -> Vec<VertexKind> {
    let mut feature_count = vec![0u32; n];
    for &(a, b) in feature_edges {
        feature_count[a as usize] += 1;
        feature_count[b as usize] += 1;
    }
    feature_count
        .iter()
        .map(|&c| match c {
            0 => VertexKind::Free,
            2 => VertexKind::Curve,
            _ => VertexKind::Corner,
        })
        .collect()
}

/// The neighbours each vertex is smoothed towards, as offsets and a flat list: a
/// free vertex's along the net, a curve vertex's along its curve, none for corners.
fn neighbour_lists(
    n: usize,
    net_pairs: Vec<(u32, u32)>,
    feature_edges: &[(u32, u32)],
    kinds: &[VertexKind],
) -> (Vec<u32>, Vec<u32>) {
    let mut pairs: Vec<(u32, u32)> = net_pairs
        .into_iter()
        .filter(|&(a, _)| kinds[a as usize] == VertexKind::Free)
        .collect();
    for &(a, b) in feature_edges {
        if kinds[a as usize] == VertexKind::Curve {
            pairs.push((a, b));
        }
        if kinds[b as usize] == VertexKind::Curve {
            pairs.push((b, a));
        }
    }
    pairs.par_sort_unstable();
    let mut neighbour_start = vec![0u32; n + 1];
    for &(a, _) in &pairs {
        neighbour_start[a as usize + 1] += 1;
    }
    for i in 0..n {
        neighbour_start[i + 1] += neighbour_start[i];
    }
    (neighbour_start, pairs.iter().map(|&(_, b)| b).collect())
}

/// Per vertex: the sample surface parts of its quads, and their tag when they all
/// have one.
fn vertex_parts_and_tags(
    n: usize,
    quads: &[Quad],
    quad_parts: &[Parts],
) -> (Vec<Parts>, Vec<Option<FaceTag>>) {
    let mut parts = vec![0 as Parts; n];
    // None: no quad seen yet; Some(None): quads of different tags.
    let mut tags: Vec<Option<Option<FaceTag>>> = vec![None; n];
    for (quad, &part) in quads.iter().zip(quad_parts) {
        for &v in &quad.corners {
            let v = v as usize;
            parts[v] |= part;
            tags[v] = match tags[v] {
                None => Some(Some(quad.tag)),
                Some(Some(t)) if t == quad.tag => Some(Some(t)),
                _ => Some(None),
            };
        }
    }
    (parts, tags.into_iter().map(Option::flatten).collect())
}

impl Net {
    pub fn new(
        faces: VoxelFaces,
        grid: &Grid,
        shape: Option<SampleShape>,
        constraint_vox: f64,
    ) -> Net {
        let VoxelFaces { corners, quads } = faces;
        let n = corners.len();
        let voxel_positions: Vec<[f64; 3]> = corners
            .par_iter()
            .map(|c| grid.world_f([c[0] as f64 - 0.5, c[1] as f64 - 0.5, c[2] as f64 - 0.5]))
            .collect();
        let voxel = grid.spacing.iter().copied().fold(f64::INFINITY, f64::min);
        let quad_parts: Vec<Parts> = match &shape {
            Some(shape) => quads
                .par_iter()
                .map(|q| {
                    let c = q.corners.map(|v| voxel_positions[v as usize]);
                    let centre = [0, 1, 2].map(|k| (c[0][k] + c[1][k] + c[2][k] + c[3][k]) / 4.0);
                    quad_part(q, centre, shape, voxel)
                })
                .collect(),
            None => vec![0; quads.len()],
        };
        let (net_pairs, feature_edges) = classify_edges(&quads, &quad_parts);
        let kinds = vertex_kinds(n, &feature_edges);
        let (neighbour_start, neighbours) = neighbour_lists(n, net_pairs, &feature_edges, &kinds);

        let outer_faces = quads.iter().filter(|q| q.outside == OUTSIDE_LABEL).count();
        let outer_faces_off_shape = if shape.is_some() {
            quads
                .iter()
                .zip(&quad_parts)
                .filter(|(q, &p)| q.outside == OUTSIDE_LABEL && p == 0)
                .count()
        } else {
            0
        };
        let (parts, single_tag) = vertex_parts_and_tags(n, &quads, &quad_parts);
        let half_box = grid.spacing.map(|s| s * constraint_vox);
        let mut net = Net {
            quads,
            quad_parts,
            anchors: Vec::new(),
            voxel_positions,
            kinds,
            parts,
            single_tag,
            neighbour_start,
            neighbours,
            feature_edges,
            half_box,
            shape,
            outer_faces,
            outer_faces_off_shape,
        };
        net.anchors = (0..n)
            .into_par_iter()
            .map(|v| net.project(v, net.voxel_positions[v]))
            .collect();
        net
    }

    pub fn len(&self) -> usize {
        self.voxel_positions.len()
    }

    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.neighbours[self.neighbour_start[v] as usize..self.neighbour_start[v + 1] as usize]
    }

    /// `p` moved onto the analytic surfaces vertex `v` lies on.
    pub fn project(&self, v: usize, p: [f64; 3]) -> [f64; 3] {
        self.project_onto(self.parts[v], p)
    }

    /// `p` moved onto the analytic surfaces of `parts`.
    pub fn project_onto(&self, parts: Parts, mut p: [f64; 3]) -> [f64; 3] {
        match (self.shape, parts) {
            (_, 0) | (None, _) => p,
            (Some(SampleShape::Cylinder(c)), _) => {
                if parts & XY_PARTS != 0 {
                    let (dx, dy) = (p[0] - c.centre[0], p[1] - c.centre[1]);
                    let r = (dx * dx + dy * dy).sqrt();
                    if r > 0.0 {
                        p[0] = c.centre[0] + dx * c.radius / r;
                        p[1] = c.centre[1] + dy * c.radius / r;
                    }
                }
                if parts & Z_MAX != 0 {
                    p[2] = c.z_max;
                } else if parts & Z_MIN != 0 {
                    p[2] = c.z_min;
                }
                p
            }
            (Some(SampleShape::Box(b)), _) => {
                for (axis, c) in p.iter_mut().enumerate() {
                    if parts & (1 << (2 * axis + 1)) != 0 {
                        *c = b.max[axis];
                    } else if parts & (1 << (2 * axis)) != 0 {
                        *c = b.min[axis];
                    }
                }
                p
            }
        }
    }

    /// `p` kept within the vertex's box around its voxel corner, then projected.
    pub fn constrain(&self, v: usize, p: [f64; 3]) -> [f64; 3] {
        if self.kinds[v] == VertexKind::Corner {
            return self.anchors[v];
        }
        let o = self.voxel_positions[v];
        let clamped =
            [0, 1, 2].map(|k| p[k].clamp(o[k] - self.half_box[k], o[k] + self.half_box[k]));
        self.project(v, clamped)
    }

    /// Newell normal of a quad at its anchor positions (the voxel face, projected
    /// onto the sample surface for outer faces): the reference for flips.
    pub fn anchor_normal(&self, q: usize) -> [f64; 3] {
        let c = self.quads[q].corners.map(|v| self.anchors[v as usize]);
        let mut n = [0.0; 3];
        for k in 0..4 {
            let (a, b) = (c[k], c[(k + 1) % 4]);
            n[0] += (a[1] - b[1]) * (a[2] + b[2]);
            n[1] += (a[2] - b[2]) * (a[0] + b[0]);
            n[2] += (a[0] - b[0]) * (a[1] + b[1]);
        }
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        n.map(|c| c / len)
    }

    /// Junction curves as polylines of vertex ids: chains of feature edges between
    /// corners, or closed loops (first vertex repeated at the end).
    pub fn junction_curves(&self) -> Vec<Vec<u32>> {
        let n = self.len();
        let mut start = vec![0u32; n + 1];
        for &(a, b) in &self.feature_edges {
            start[a as usize + 1] += 1;
            start[b as usize + 1] += 1;
        }
        for i in 0..n {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut adjacent = vec![(0u32, 0u32); 2 * self.feature_edges.len()];
        for (e, &(a, b)) in self.feature_edges.iter().enumerate() {
            adjacent[fill[a as usize] as usize] = (b, e as u32);
            fill[a as usize] += 1;
            adjacent[fill[b as usize] as usize] = (a, e as u32);
            fill[b as usize] += 1;
        }
        let mut used = vec![false; self.feature_edges.len()];
        let mut curves = Vec::new();
        let walk = |from: u32, first_edge: usize, used: &mut Vec<bool>| -> Vec<u32> {
            let mut line = vec![from];
            let mut edge = first_edge;
            let mut at = from;
            loop {
                used[edge] = true;
                let (a, b) = self.feature_edges[edge];
                at = if a == at { b } else { a };
                line.push(at);
                if self.kinds[at as usize] != VertexKind::Curve {
                    break;
                }
                let next = adjacent[start[at as usize] as usize..start[at as usize + 1] as usize]
                    .iter()
                    .find(|&&(_, e)| !used[e as usize]);
                match next {
                    Some(&(_, e)) => edge = e as usize,
                    None => break,
                }
            }
            line
        };
        // Open curves start at corners; what is left are closed loops.
        for v in 0..n {
            if self.kinds[v] == VertexKind::Corner {
                for k in start[v]..start[v + 1] {
                    let (_, e) = adjacent[k as usize];
                    if !used[e as usize] {
                        curves.push(walk(v as u32, e as usize, &mut used));
                    }
                }
            }
        }
        for e in 0..self.feature_edges.len() {
            if !used[e] {
                curves.push(walk(self.feature_edges[e].0, e, &mut used));
            }
        }
        curves
    }
}
