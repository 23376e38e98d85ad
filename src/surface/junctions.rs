//! Resampling of the junction curves before remeshing: curve vertices closer than
//! the target edge length to the last kept one are collapsed into it, in every
//! patch that meets the curve at once, so the patches still share every junction
//! vertex and edge. The remeshing holds the curves fixed, so without this they keep
//! one vertex per voxel and the surface cannot be coarser than the voxels there.
//!
//! A collapse is made only where it is valid everywhere: the triangles it removes
//! are exactly those on the collapsed curve edge, no triangle or edge is
//! duplicated, no region comes to hold an edge with more than two of its
//! triangles, no triangle turns by more than 60 degrees or gets an angle below 5
//! degrees, and no edge grows beyond 1.3 targets
//! (the remeshing cannot split the edges at a held vertex). Vertices only disappear, so the
//! ones left stay where smoothing and projection put them (outer ones on the
//! sample surface); the volume correction after remeshing makes up the rest.

use std::collections::{BTreeSet, HashMap};

use super::min_angle_deg;
use super::net::{Net, Parts, VertexKind};
use super::patch::PatchTriangle;
use crate::model::mesh_math::{cross, dot, sub};
use crate::model::FaceTag;

const MIN_ANGLE_DEG: f64 = 5.0;
const MAX_TURN_DEG: f64 = 60.0;
const MAX_EDGE_TARGETS: f64 = 1.3;

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    dot(d, d).sqrt()
}

fn unit_normal(p: [[f64; 3]; 3]) -> Option<[f64; 3]> {
    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
    let len = dot(n, n).sqrt();
    (len > 0.0).then(|| n.map(|x| x / len))
}

struct Complex<'a> {
    positions: &'a [[f64; 3]],
    triangles: Vec<PatchTriangle>,
    alive: Vec<bool>,
    /// Triangles at each vertex (alive or not; filtered on use).
    at: Vec<Vec<usize>>,
    /// Alive triangles of each patch (tag and boundary part): no collapse may
    /// take a patch's last ones, so every face tag stays.
    per_patch: HashMap<(FaceTag, Parts), usize>,
}

impl Complex<'_> {
    fn around(&self, v: u32) -> Vec<usize> {
        self.at[v as usize]
            .iter()
            .copied()
            .filter(|&t| self.alive[t] && self.triangles[t].vertices.contains(&v))
            .collect()
    }

    fn neighbours(&self, v: u32) -> BTreeSet<u32> {
        self.around(v)
            .iter()
            .flat_map(|&t| self.triangles[t].vertices)
            .filter(|&x| x != v)
            .collect()
    }

    /// Whether collapsing `v` into `u` (taking the `removed` triangles, moving the
    /// others to `moved`) gives a region more than two of its triangles on an edge at
    /// `u` where it had at most two on each of the edges merged: two junction curves
    /// becoming one edge across a patch one triangle wide, where the region would
    /// touch itself along that edge.
    fn merges_region_edges(
        &self,
        u: u32,
        v: u32,
        removed: &[usize],
        moved: &[(usize, [u32; 3])],
    ) -> bool {
        type EdgeRegion = (u32, u32);
        let count = |triangles: &mut dyn Iterator<Item = ([u32; 3], usize)>, at: u32| {
            let mut counts: HashMap<EdgeRegion, usize> = HashMap::new();
            for (vertices, t) in triangles {
                let tri = &self.triangles[t];
                for &x in vertices.iter().filter(|&&x| x != at) {
                    *counts.entry((x, tri.inside)).or_default() += 1;
                    *counts.entry((x, tri.outside)).or_default() += 1;
                }
            }
            counts
        };
        let vertices = |t: usize| (self.triangles[t].vertices, t);
        let before_u = count(&mut self.around(u).into_iter().map(vertices), u);
        let before_v = count(&mut self.around(v).into_iter().map(vertices), v);
        let after = count(
            &mut self
                .around(u)
                .into_iter()
                .filter(|t| !removed.contains(t))
                .map(vertices)
                .chain(moved.iter().map(|&(t, m)| (m, t))),
            u,
        );
        after.iter().any(|(key, &n)| {
            let was = before_u
                .get(key)
                .max(before_v.get(key))
                .copied()
                .unwrap_or(0);
            n > 2 && n > was
        })
    }

    /// Collapses curve vertex `v` into its curve neighbour `u` if that is valid
    /// in every patch (see the module documentation).
    fn collapse(&mut self, v: u32, u: u32, target: f64) -> bool {
        let around = self.around(v);
        let (removed, kept): (Vec<usize>, Vec<usize>) = around
            .iter()
            .partition(|&&t| self.triangles[t].vertices.contains(&u));
        if removed.is_empty() {
            return false;
        }
        // Link condition: the common neighbours of u and v are the apexes of the
        // triangles on the edge u-v, and nothing else.
        let apexes: BTreeSet<u32> = removed
            .iter()
            .flat_map(|&t| self.triangles[t].vertices)
            .filter(|&x| x != u && x != v)
            .collect();
        let common: BTreeSet<u32> = self
            .neighbours(v)
            .intersection(&self.neighbours(u))
            .copied()
            .collect();
        if common != apexes || apexes.len() != removed.len() {
            return false;
        }
        let mut taken: HashMap<(FaceTag, Parts), usize> = HashMap::new();
        for &t in &removed {
            *taken.entry(self.triangles[t].patch_key()).or_default() += 1;
        }
        if taken
            .iter()
            .any(|(patch, &n)| self.per_patch.get(patch).copied().unwrap_or(0) <= n + 1)
        {
            return false;
        }
        let pos = |x: u32| self.positions[x as usize];
        let existing: BTreeSet<[u32; 3]> = self
            .around(u)
            .iter()
            .map(|&t| {
                let mut k = self.triangles[t].vertices;
                k.sort_unstable();
                k
            })
            .collect();
        let cos_turn = MAX_TURN_DEG.to_radians().cos();
        let mut new = Vec::with_capacity(kept.len());
        for &t in &kept {
            let old = self.triangles[t].vertices;
            let moved = old.map(|x| if x == v { u } else { x });
            let mut key = moved;
            key.sort_unstable();
            if existing.contains(&key) {
                return false;
            }
            let (Some(n0), Some(n1)) = (unit_normal(old.map(pos)), unit_normal(moved.map(pos)))
            else {
                return false;
            };
            if dot(n0, n1) < cos_turn || min_angle_deg(moved.map(pos)) < MIN_ANGLE_DEG {
                return false;
            }
            if moved
                .iter()
                .any(|&x| x != u && distance(pos(x), pos(u)) > MAX_EDGE_TARGETS * target)
            {
                return false;
            }
            new.push((t, moved));
        }
        if self.merges_region_edges(u, v, &removed, &new) {
            return false;
        }
        for t in removed {
            self.alive[t] = false;
            *self
                .per_patch
                .get_mut(&self.triangles[t].patch_key())
                .expect("every triangle's patch is counted") -= 1;
        }
        for (t, moved) in new {
            self.triangles[t].vertices = moved;
            self.at[u as usize].push(t);
        }
        true
    }
}

/// The triangles with the junction curves resampled to about `target(v)` (mm) at
/// each curve vertex v, the `held` vertices kept, and how many curve vertices went.
pub(crate) fn resample(
    net: &Net,
    positions: &[[f64; 3]],
    triangles: Vec<PatchTriangle>,
    target: &dyn Fn(u32) -> f64,
    held: &[bool],
) -> (Vec<PatchTriangle>, usize) {
    let mut at = vec![Vec::new(); positions.len()];
    for (t, tri) in triangles.iter().enumerate() {
        for &v in &tri.vertices {
            at[v as usize].push(t);
        }
    }
    let mut per_patch: HashMap<(FaceTag, Parts), usize> = HashMap::new();
    for t in &triangles {
        *per_patch.entry(t.patch_key()).or_default() += 1;
    }
    let mut c = Complex {
        per_patch,
        positions,
        alive: vec![true; triangles.len()],
        triangles,
        at,
    };
    let mut removed = 0;
    for curve in net.junction_curves() {
        if curve.len() < 3 {
            continue;
        }
        let mut kept = curve[0];
        for i in 1..curve.len() - 1 {
            let (v, next) = (curve[i], curve[i + 1]);
            let removable = net.kinds[v as usize] == VertexKind::Curve
                && !held[v as usize]
                && distance(positions[kept as usize], positions[next as usize]) <= target(v);
            if removable && c.collapse(v, kept, target(kept)) {
                removed += 1;
            } else {
                kept = v;
            }
        }
    }
    let triangles = c
        .triangles
        .into_iter()
        .zip(c.alive)
        .filter(|(_, alive)| *alive)
        .map(|(t, _)| t)
        .collect();
    (triangles, removed)
}
