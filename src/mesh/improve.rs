//! Sliver removal after any mesher. Vertices are moved to raise the worst quality
//! of their star, and the tets of one region are re-triangulated by face flips
//! (2-3) and edge removal (n tets around an interior edge to 2n - 4). Flips never
//! change a boundary or interface face. Interior vertices move freely; a surface
//! vertex slides along its sheet or its junction curve, and an outer one stays on
//! the analytic sample surface (see `slide`), by at most [`MAX_SLIDE_EDGES`] of its
//! edges, so tags and conformity are kept, and the volume this moves between regions
//! is counted against each region's budget.
//!
//! What those cannot reach are slivers squeezed between surface triangles: a flat
//! tet with two or more faces on the boundary of its region (so all four vertices
//! on surfaces). Such a tet is given to the region on the other side of those faces
//! (or dropped, where that is the outside), which moves the surface across the
//! sliver: no vertex moves, so outer vertices stay on the sample surface, and a
//! region's volume changes by the sliver's, within the same budget. The sliver's
//! faces are then inside one region, where the flips can remove it. A tet below 10
//! degrees that nothing else fixes may also go to a region sharing only one of its
//! faces (never to the outside, as its fourth vertex may be off the sample surface).
//!
//! Tets are visited in index order and one at a time: the result does not depend on
//! the thread count.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::quality::dihedral_range;
use super::slide::{self, Freedom, OnSample};
use crate::model::mesh_math::{norm, signed_volume, sub};
use crate::model::{
    FaceTag, SampleFace, SampleShape, TagTable, TetMesh, MATRIX_LABEL, OUTSIDE_LABEL,
};

/// What the improvement aims for and may spend.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImproveOptions {
    /// Tets whose quality is below this (degrees) are worked on (default 20). The
    /// quality is the smallest dihedral angle, or two thirds of the largest one's
    /// supplement if that is smaller: 10 at either end of the 10..165 bound.
    pub target_min_dihedral_deg: f64,
    /// Rounds of smoothing and flips over the tets still below the target
    /// (default 3; 0 turns the improvement off).
    pub passes: usize,
    /// Further rounds, after those, over the tets still below 10 degrees (the
    /// quality bound's end), while any remain and a round changes something
    /// (default 6).
    pub bound_passes: usize,
    /// Give slivers squeezed between surface triangles to the region across them
    /// (default true; see the module documentation).
    pub reassign_slivers: bool,
    /// Let surface vertices slide along their sheet or junction curve, and on the
    /// sample surface (default true; see the module documentation).
    pub slide_surface_vertices: bool,
    /// Largest volume a region may gain or lose by reassigned slivers and slid
    /// surface vertices, relative to its own (default 0.005); twice that for
    /// reassigning a sliver below 10 degrees, which nothing else removes.
    pub max_region_volume_change: f64,
}

impl Default for ImproveOptions {
    fn default() -> Self {
        ImproveOptions {
            target_min_dihedral_deg: 20.0,
            passes: 3,
            bound_passes: 6,
            reassign_slivers: true,
            slide_surface_vertices: true,
            max_region_volume_change: 0.005,
        }
    }
}

/// What the improvement did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ImproveReport {
    /// The quality worked towards (degrees) and the rounds made.
    pub target_deg: f64,
    pub passes: usize,
    pub vertices_moved: usize,
    /// Moves of surface vertices (along their sheet or curve), and the farthest
    /// one of them ended from where the mesher put it.
    pub surface_vertices_moved: usize,
    pub largest_surface_move_mm: f64,
    pub flips_2_3: usize,
    pub edges_removed: usize,
    /// Slivers given to the region across their surface faces, and dropped at the
    /// outside, with the volume they moved and the largest change of one region's
    /// volume relative to its own.
    pub slivers_reassigned: usize,
    pub slivers_dropped: usize,
    pub volume_reassigned_mm3: f64,
    pub max_region_volume_change: f64,
    pub tets_below_target_before: usize,
    pub tets_below_target_after: usize,
    pub worst_quality_before_deg: f64,
    pub worst_quality_after_deg: f64,
    pub seconds: f64,
}

/// Below this smallest dihedral angle (degrees) a sliver may be given to a region
/// that shares only one of its faces.
/// It is also the end of the quality bound that the last rounds work towards.
const HARD_SLIVER_DEG: f64 = 10.0;

/// How much more of a region's volume a sliver below [`HARD_SLIVER_DEG`] may move
/// by reassignment: in a small particle one such sliver can be more than its budget.
const HARD_SLIVER_VOLUME_FACTOR: f64 = 2.0;

/// How far a surface vertex may slide from where the mesher put it, in mean
/// lengths of its surface edges: far enough to open a sliver's flat angle, near
/// enough that the sheet's deviation from a curved surface stays a few percent
/// of an edge.
const MAX_SLIDE_EDGES: f64 = 0.6;

/// A tet's quality in degrees: its smallest dihedral angle, or two thirds of its
/// largest's supplement if that is smaller, so that both ends of the bound
/// (10..165 degrees) score 10; 0 for an inverted or flat tet.
fn quality(p: [[f64; 3]; 4]) -> f64 {
    if signed_volume(p[0], p[1], p[2], p[3]) <= 0.0 {
        return 0.0;
    }
    let (min, max) = dihedral_range(p);
    min.min((180.0 - max) * MAX_DIHEDRAL_WEIGHT)
}

/// 10 / (180 - 165): see [`quality`].
const MAX_DIHEDRAL_WEIGHT: f64 = 2.0 / 3.0;

/// The boundary and interface triangles by their sorted vertices: the triangle as
/// stored and its tag id.
type FaceMap = HashMap<[u32; 3], ([u32; 3], u32)>;

fn face_key(mut f: [u32; 3]) -> [u32; 3] {
    f.sort_unstable();
    f
}

struct Work<'a> {
    points: &'a mut Vec<[f64; 3]>,
    tets: Vec<[u32; 4]>,
    region: Vec<u32>,
    alive: Vec<bool>,
    /// Tets incident to each vertex (alive or not; filtered on use).
    star: Vec<Vec<u32>>,
    /// Where the mesher put each vertex, and how far a surface vertex may slide
    /// from there (set from its edges there the first time it is tried; NaN until).
    origin: Vec<[f64; 3]>,
    slide_limit: Vec<f64>,
    sample: Option<SampleShape>,
    /// Whether surface vertices may slide, and the volume budget of every region
    /// (relative to its own volume) that slides and reassignments share.
    slide: bool,
    max_change: f64,
    surface_moves: usize,
    faces: FaceMap,
    tags: &'a TagTable,
    /// Per region id: its volume at the start, and what reassignment changed.
    region_volume: Vec<f64>,
    region_change: Vec<f64>,
    region_tets: Vec<usize>,
}

impl Work<'_> {
    fn corners(&self, t: [u32; 4]) -> [[f64; 3]; 4] {
        t.map(|v| self.points[v as usize])
    }

    fn tet_volume(&self, t: u32) -> f64 {
        let [a, b, c, d] = self.corners(self.tets[t as usize]);
        signed_volume(a, b, c, d)
    }

    fn q(&self, t: usize) -> f64 {
        quality(self.corners(self.tets[t]))
    }

    fn live_star(&self, v: u32) -> Vec<u32> {
        self.star[v as usize]
            .iter()
            .copied()
            .filter(|&t| self.alive[t as usize] && self.tets[t as usize].contains(&v))
            .collect()
    }

    fn add(&mut self, t: [u32; 4], region: u32) -> u32 {
        let id = self.tets.len() as u32;
        self.tets.push(t);
        self.region.push(region);
        self.alive.push(true);
        for v in t {
            self.star[v as usize].push(id);
        }
        id
    }

    fn kill(&mut self, t: u32) {
        self.alive[t as usize] = false;
    }

    /// The tagged faces at vertex `v`, each once, with their tags.
    fn tagged_faces_at(&self, v: u32, star: &[u32]) -> Vec<([u32; 3], FaceTag)> {
        let mut seen = Vec::new();
        let mut out = Vec::new();
        for &t in star {
            let tet = self.tets[t as usize];
            for k in 0..4 {
                if tet[k] == v {
                    continue;
                }
                let key = face_key(face_opposite(tet, k));
                if seen.contains(&key) {
                    continue;
                }
                seen.push(key);
                if let Some(&(face, id)) = self.faces.get(&key) {
                    if let Some(tag) = self.tags.face_tag(id) {
                        out.push((face, tag));
                    }
                }
            }
        }
        out
    }

    /// Moves vertex `v`, within what its [`Freedom`] allows, to the best of a few
    /// candidate positions if that raises the worst dihedral angle of its star. A
    /// surface vertex stays within [`MAX_SLIDE_EDGES`] of its surface edges' mean
    /// length of where the mesher put it, and within every region's volume budget.
    fn smooth(&mut self, v: u32) -> bool {
        let star = self.live_star(v);
        if star.is_empty() {
            return false;
        }
        let surface_faces = self.tagged_faces_at(v, &star);
        let freedom = slide::freedom(v, &surface_faces, self.points, self.sample.as_ref());
        if freedom == Freedom::Held || (freedom != Freedom::Free && !self.slide) {
            return false;
        }
        let original = self.points[v as usize];
        let star_quality = |w: &Self, p: [f64; 3]| -> f64 {
            star.iter()
                .map(|&t| {
                    let c =
                        w.tets[t as usize].map(|u| if u == v { p } else { w.points[u as usize] });
                    quality(c)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mut best = star_quality(self, original);
        let mut best_p = original;
        // The centroid of the neighbours it moves among (the star's other vertices,
        // its sheet's, or the ends of its curve), and steps towards it and along the
        // axes, scaled by the mean length of the edges to them.
        let mut neighbours: Vec<u32> = match freedom {
            Freedom::Free => star
                .iter()
                .flat_map(|&t| self.tets[t as usize])
                .filter(|&u| u != v)
                .collect(),
            Freedom::Curve { ends, .. } => ends.to_vec(),
            _ => surface_faces
                .iter()
                .flat_map(|(f, _)| *f)
                .filter(|&u| u != v)
                .collect(),
        };
        neighbours.sort_unstable();
        neighbours.dedup();
        let n = neighbours.len() as f64;
        let centroid = [0, 1, 2].map(|k| {
            neighbours
                .iter()
                .map(|&u| self.points[u as usize][k])
                .sum::<f64>()
                / n
        });
        let mean_edge = neighbours
            .iter()
            .map(|&u| norm(sub(self.points[u as usize], original)))
            .sum::<f64>()
            / n;
        let on_surface = freedom != Freedom::Free;
        let origin = self.origin[v as usize];
        if on_surface && self.slide_limit[v as usize].is_nan() {
            self.slide_limit[v as usize] = MAX_SLIDE_EDGES * mean_edge;
        }
        let slide_limit = self.slide_limit[v as usize];
        let sample = self.sample;
        // Volume each region would gain with `v` at `p` (surface vertices only: an
        // interior vertex's star is one region, whose volume it cannot change).
        let region_gain = |w: &Self, p: [f64; 3]| -> Vec<(u32, f64)> {
            let mut gain: Vec<(u32, f64)> = Vec::new();
            for &t in &star {
                let tet = w.tets[t as usize];
                let moved = tet.map(|u| if u == v { p } else { w.points[u as usize] });
                let d = signed_volume(moved[0], moved[1], moved[2], moved[3]) - w.tet_volume(t);
                let r = w.region[t as usize];
                match gain.iter_mut().find(|(q, _)| *q == r) {
                    Some(g) => g.1 += d,
                    None => gain.push((r, d)),
                }
            }
            gain
        };
        let allowed = |w: &Self, p: [f64; 3]| -> bool {
            if !on_surface {
                return true;
            }
            norm(sub(p, origin)) <= slide_limit
                && region_gain(w, p).iter().all(|&(r, d)| {
                    (w.region_change[r as usize] + d).abs()
                        <= w.max_change * w.region_volume[r as usize]
                })
        };
        for round in 0..3 {
            let from = best_p;
            let mut targets = vec![centroid];
            for f in [0.5, 0.25] {
                targets.push([0, 1, 2].map(|k| from[k] + f * (centroid[k] - from[k])));
            }
            let h = mean_edge * [0.1, 0.04, 0.015][round];
            for k in 0..3 {
                for s in [-1.0, 1.0] {
                    let mut c = from;
                    c[k] += s * h;
                    targets.push(c);
                }
            }
            let mut improved = false;
            for target in targets {
                let Some(c) = freedom.constrain(original, target, sample.as_ref()) else {
                    continue;
                };
                let q = star_quality(self, c);
                if q > best + 1e-9 && allowed(self, c) {
                    best = q;
                    best_p = c;
                    improved = true;
                }
            }
            if !improved {
                break;
            }
        }
        if best_p == original {
            return false;
        }
        if on_surface {
            for (r, d) in region_gain(self, best_p) {
                self.region_change[r as usize] += d;
            }
            self.surface_moves += 1;
        }
        self.points[v as usize] = best_p;
        true
    }

    /// The other tet on face `f` of tet `t` (the face opposite vertex `k`).
    fn across(&self, t: u32, k: usize) -> Option<u32> {
        let tet = self.tets[t as usize];
        let face: Vec<u32> = (0..4).filter(|&i| i != k).map(|i| tet[i]).collect();
        self.live_star(face[0])
            .into_iter()
            .find(|&o| o != t && face.iter().all(|v| self.tets[o as usize].contains(v)))
    }

    /// Replaces tets `t` and its neighbour across the face opposite corner `k` by
    /// three tets around the edge joining their apexes, if both are of one region
    /// and that raises the worst dihedral angle.
    fn flip_2_3(&mut self, t: u32, k: usize) -> bool {
        let Some(o) = self.across(t, k) else {
            return false;
        };
        if self.region[t as usize] != self.region[o as usize] {
            return false;
        }
        let tt = self.tets[t as usize];
        let d = tt[k];
        let e = *self.tets[o as usize]
            .iter()
            .find(|v| !tt.contains(v))
            .expect("two tets on one face differ in one vertex");
        // The face in t's orientation, seen from d: (a, b, c) with t = (a, b, c, d)
        // positive after an even permutation.
        let [a, b, c] = face_opposite(tt, k);
        let new = [[a, b, e, d], [b, c, e, d], [c, a, e, d]];
        let before = self.q(t as usize).min(self.q(o as usize));
        let after = new
            .iter()
            .map(|&n| quality(self.corners(n)))
            .fold(f64::INFINITY, f64::min);
        if after <= before + 1e-9 {
            return false;
        }
        let region = self.region[t as usize];
        self.kill(t);
        self.kill(o);
        for n in new {
            self.add(n, region);
        }
        true
    }

    /// Removes edge `(a, b)` of tet `t` if every tet around it is of one region and
    /// the best re-triangulation of the ring raises the worst dihedral angle.
    fn remove_edge(&mut self, t: u32, a: u32, b: u32) -> bool {
        let region = self.region[t as usize];
        let around: Vec<u32> = self
            .live_star(a)
            .into_iter()
            .filter(|&s| self.tets[s as usize].contains(&b))
            .collect();
        if around.len() < 3 || around.len() > 7 {
            return false;
        }
        if around.iter().any(|&s| self.region[s as usize] != region) {
            return false;
        }
        let Some(ring) = self.ring(&around, a, b) else {
            return false;
        };
        let before = around
            .iter()
            .map(|&s| self.q(s as usize))
            .fold(f64::INFINITY, f64::min);
        let Some((after, triangles)) = self.best_ring_triangulation(&ring, a, b) else {
            return false;
        };
        if after <= before + 1e-9 {
            return false;
        }
        for s in around {
            self.kill(s);
        }
        for [i, j, k] in triangles {
            self.add([ring[i], ring[k], ring[j], a], region);
            self.add([ring[i], ring[j], ring[k], b], region);
        }
        true
    }

    /// The vertices around edge `(a, b)` in order, such that `(r_i, r_i+1, a, b)`
    /// is positively oriented; None if the tets do not close a ring (a boundary edge).
    fn ring(&self, around: &[u32], a: u32, b: u32) -> Option<Vec<u32>> {
        // Each tet around the edge is (a, b, p, q) up to orientation: a link p -> q.
        let mut next: HashMap<u32, u32> = HashMap::new();
        for &s in around {
            let tet = self.tets[s as usize];
            let others: Vec<u32> = tet.iter().copied().filter(|&v| v != a && v != b).collect();
            let (p, q) = (others[0], others[1]);
            let oriented = signed_volume(
                self.points[p as usize],
                self.points[q as usize],
                self.points[a as usize],
                self.points[b as usize],
            ) > 0.0;
            let (p, q) = if oriented { (p, q) } else { (q, p) };
            if next.insert(p, q).is_some() {
                return None;
            }
        }
        let start = *next.keys().min()?;
        let mut ring = vec![start];
        let mut at = *next.get(&start)?;
        while at != start {
            if ring.len() >= around.len() {
                return None;
            }
            ring.push(at);
            at = *next.get(&at)?;
        }
        (ring.len() == around.len()).then_some(ring)
    }

    /// The triangulation of the ring polygon whose tets (each triangle joined to
    /// `a` and to `b`) have the largest worst dihedral angle, by dynamic programming.
    #[allow(clippy::type_complexity)]
    fn best_ring_triangulation(
        &self,
        ring: &[u32],
        a: u32,
        b: u32,
    ) -> Option<(f64, Vec<[usize; 3]>)> {
        let n = ring.len();
        let tri = |i: usize, j: usize, k: usize| -> f64 {
            let up = quality(self.corners([ring[i], ring[k], ring[j], a]));
            let down = quality(self.corners([ring[i], ring[j], ring[k], b]));
            up.min(down)
        };
        // best[i][j]: the best worst quality of the polygon ring[i..=j].
        let mut best = vec![vec![f64::INFINITY; n]; n];
        let mut split = vec![vec![usize::MAX; n]; n];
        for len in 2..n {
            for i in 0..n - len {
                let j = i + len;
                best[i][j] = f64::NEG_INFINITY;
                for k in i + 1..j {
                    let left = if k - i >= 2 {
                        best[i][k]
                    } else {
                        f64::INFINITY
                    };
                    let right = if j - k >= 2 {
                        best[k][j]
                    } else {
                        f64::INFINITY
                    };
                    let q = tri(i, k, j).min(left).min(right);
                    if q > best[i][j] {
                        best[i][j] = q;
                        split[i][j] = k;
                    }
                }
            }
        }
        let quality = best[0][n - 1];
        if quality <= 0.0 {
            return None;
        }
        let mut triangles = Vec::with_capacity(n - 2);
        let mut todo = vec![(0, n - 1)];
        while let Some((i, j)) = todo.pop() {
            if j - i < 2 {
                continue;
            }
            let k = split[i][j];
            triangles.push([i, k, j]);
            todo.push((i, k));
            todo.push((k, j));
        }
        Some((quality, triangles))
    }
}

impl Work<'_> {
    /// The region across face `k` of tet `t` (0 for the outside).
    fn region_across(&self, t: u32, k: usize) -> u32 {
        self.across(t, k)
            .map_or(OUTSIDE_LABEL, |o| self.region[o as usize])
    }

    /// The tag of a face between regions `a` and `b`, if the mesh has that tag;
    /// `outer` is the part of the sample surface a face on the outside lies on.
    fn tag_between(&self, a: u32, b: u32, outer: Option<SampleFace>) -> Option<u32> {
        let (lo, hi) = (a.min(b), a.max(b));
        let tag = match (lo, hi) {
            (OUTSIDE_LABEL, p) => outer?.tag_of(p),
            (MATRIX_LABEL, p) => FaceTag::Interface(p),
            (p, q) => FaceTag::Contact(p, q),
        };
        self.tags.face_id(tag)
    }

    /// Gives sliver `t` to the region that shares two or more of its faces, if
    /// every face it then has towards another region has a tag in the mesh and no
    /// region's volume moves by more than `max_change` of its own. Returns whether
    /// the tet was dropped (given to the outside) or reassigned.
    fn reassign(&mut self, t: u32, max_change: f64) -> Option<bool> {
        let own = self.region[t as usize];
        let across: [u32; 4] = [0, 1, 2, 3].map(|k| self.region_across(t, k));
        // A tet below the bound may also go to a region that shares one face with
        // it (never to the outside: its other vertices may be off the sample surface).
        let hard = self.q(t as usize) < HARD_SLIVER_DEG;
        let max_change = if hard {
            HARD_SLIVER_VOLUME_FACTOR * max_change
        } else {
            max_change
        };
        let mut best: Option<(usize, u32)> = None;
        for &r in &across {
            let shared = across.iter().filter(|&&x| x == r).count();
            let enough = shared >= 2 || (hard && shared == 1 && r != OUTSIDE_LABEL);
            if r != own && enough && best.is_none_or(|(n, b)| shared > n || (shared == n && r < b))
            {
                best = Some((shared, r));
            }
        }
        let (_, to) = best?;
        if self.region_tets[own as usize] <= 1 {
            return None;
        }
        let tet = self.tets[t as usize];
        let faces: [[u32; 3]; 4] = [0, 1, 2, 3].map(|k| face_opposite(tet, k));
        // A matrix face that becomes outer takes the tag of the outer faces it
        // replaces; they must agree.
        let mut outer = None;
        for (face, &r) in faces.iter().zip(&across) {
            if r == OUTSIDE_LABEL {
                let (_, id) = self.faces.get(&face_key(*face))?;
                let tag = self.tags.face_tag(*id)?;
                if outer.is_some_and(|o| o != tag) {
                    return None;
                }
                outer = Some(tag);
            }
        }
        // The part of the sample surface the outer faces lie on; else the one the
        // tet lies on (a tet with two faces on the outside has all four vertices on it).
        let outer = outer.and_then(|t| t.sample_face()).or_else(|| {
            let sample = self.sample.as_ref()?;
            tet.iter()
                .map(|&v| OnSample::of(sample, self.points[v as usize]))
                .reduce(OnSample::and)?
                .sample_face()
        });
        let mut new_faces = Vec::new();
        for (face, &r) in faces.iter().zip(&across) {
            if r != to {
                new_faces.push((*face, self.tag_between(to, r, outer)?));
            }
        }
        let volume = signed_volume(
            self.points[tet[0] as usize],
            self.points[tet[1] as usize],
            self.points[tet[2] as usize],
            self.points[tet[3] as usize],
        );
        let within = |r: u32, change: f64| {
            r == OUTSIDE_LABEL || (change.abs() <= max_change * self.region_volume[r as usize])
        };
        if !within(own, self.region_change[own as usize] - volume)
            || !within(to, self.region_change[to as usize] + volume)
        {
            return None;
        }
        for face in faces {
            self.faces.remove(&face_key(face));
        }
        for (face, id) in new_faces {
            self.faces.insert(face_key(face), (face, id));
        }
        self.region_change[own as usize] -= volume;
        self.region_tets[own as usize] -= 1;
        if to == OUTSIDE_LABEL {
            self.kill(t);
            Some(true)
        } else {
            self.region_change[to as usize] += volume;
            self.region_tets[to as usize] += 1;
            self.region[t as usize] = to;
            Some(false)
        }
    }
}

/// The face of `tet` opposite corner `k`, ordered so that (face, tet[k]) has the
/// orientation of `tet`.
fn face_opposite(tet: [u32; 4], k: usize) -> [u32; 3] {
    let [a, b, c, d] = tet;
    match k {
        0 => [b, d, c],
        1 => [a, c, d],
        2 => [a, d, b],
        _ => [a, b, c],
    }
}

/// The tets below `target` degrees and the smallest dihedral angle of the mesh.
fn below_target(mesh: &TetMesh, target: f64) -> (usize, f64) {
    use rayon::prelude::*;
    mesh.tets
        .par_iter()
        .map(|t| {
            let q = quality(t.map(|v| mesh.points[v as usize]));
            (usize::from(q < target), q)
        })
        .reduce(|| (0, f64::INFINITY), |a, b| (a.0 + b.0, a.1.min(b.1)))
}

/// Improves `mesh` in place (see the module documentation) and reports what it did.
pub fn improve(mesh: &mut TetMesh, options: &ImproveOptions) -> ImproveReport {
    let start = std::time::Instant::now();
    let target = options.target_min_dihedral_deg;
    let mut report = ImproveReport {
        target_deg: target,
        ..ImproveReport::default()
    };
    (
        report.tets_below_target_before,
        report.worst_quality_before_deg,
    ) = below_target(mesh, target);
    if options.passes == 0 || report.tets_below_target_before == 0 {
        report.tets_below_target_after = report.tets_below_target_before;
        report.worst_quality_after_deg = report.worst_quality_before_deg;
        return report;
    }
    let mut star = vec![Vec::new(); mesh.points.len()];
    for (t, tet) in mesh.tets.iter().enumerate() {
        for &v in tet {
            star[v as usize].push(t as u32);
        }
    }
    let faces: FaceMap = mesh
        .faces
        .iter()
        .zip(&mesh.face_tag)
        .map(|(&f, &id)| (face_key(f), (f, id)))
        .collect();
    let regions = mesh.tet_region.iter().copied().max().unwrap_or(0) as usize + 1;
    let mut region_volume = vec![0.0; regions];
    let mut region_tets = vec![0usize; regions];
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        region_volume[r as usize] += mesh.tet_volume(t);
        region_tets[r as usize] += 1;
    }
    let tets = std::mem::take(&mut mesh.tets);
    let region = std::mem::take(&mut mesh.tet_region);
    let origin = mesh.points.clone();
    let mut w = Work {
        alive: vec![true; tets.len()],
        points: &mut mesh.points,
        tets,
        region,
        star,
        slide_limit: vec![f64::NAN; origin.len()],
        origin,
        sample: mesh.sample,
        slide: options.slide_surface_vertices,
        max_change: options.max_region_volume_change,
        surface_moves: 0,
        faces,
        tags: &mesh.tags,
        region_change: vec![0.0; regions],
        region_volume,
        region_tets,
    };
    for pass in 0..options.passes + options.bound_passes {
        let below = if pass < options.passes {
            target
        } else {
            HARD_SLIVER_DEG
        };
        let bad: Vec<u32> = {
            use rayon::prelude::*;
            (0..w.tets.len() as u32)
                .into_par_iter()
                .filter(|&t| w.alive[t as usize] && w.q(t as usize) < below)
                .collect()
        };
        report.passes = pass + 1;
        if bad.is_empty() {
            break;
        }
        let mut changed = false;
        for t in bad {
            if !w.alive[t as usize] || w.q(t as usize) >= below {
                continue;
            }
            let tet = w.tets[t as usize];
            // Edges first: removing the worst edge is what unmakes a sliver.
            let mut done = false;
            for (i, j) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
                if w.remove_edge(t, tet[i], tet[j]) {
                    report.edges_removed += 1;
                    done = true;
                    break;
                }
            }
            if !done {
                for k in 0..4 {
                    if w.flip_2_3(t, k) {
                        report.flips_2_3 += 1;
                        done = true;
                        break;
                    }
                }
            }
            if !done {
                for v in tet {
                    if w.smooth(v) {
                        report.vertices_moved += 1;
                        done = true;
                    }
                }
            }
            // Smoothing may have helped a little without lifting the tet past the
            // hard bound; reassignment is then still worth a try.
            let still_hard = w.alive[t as usize] && w.q(t as usize) < HARD_SLIVER_DEG;
            if (!done || still_hard) && options.reassign_slivers {
                let volume = w.tet_volume(t);
                if let Some(dropped) = w.reassign(t, options.max_region_volume_change) {
                    if dropped {
                        report.slivers_dropped += 1;
                    } else {
                        report.slivers_reassigned += 1;
                    }
                    report.volume_reassigned_mm3 += volume;
                    done = true;
                }
            }
            changed |= done;
        }
        if !changed {
            break;
        }
    }
    report.surface_vertices_moved = w.surface_moves;
    report.largest_surface_move_mm = w
        .points
        .iter()
        .zip(&w.origin)
        .zip(&w.slide_limit)
        .filter(|(_, limit)| !limit.is_nan())
        .map(|((&p, &o), _)| norm(sub(p, o)))
        .fold(0.0, f64::max);
    let (tets, region): (Vec<[u32; 4]>, Vec<u32>) = w
        .tets
        .iter()
        .zip(&w.region)
        .zip(&w.alive)
        .filter(|(_, &alive)| alive)
        .map(|((&t, &r), _)| (t, r))
        .unzip();
    report.max_region_volume_change = w
        .region_change
        .iter()
        .zip(&w.region_volume)
        .skip(1)
        .filter(|(_, &v)| v > 0.0)
        .map(|(c, v)| c.abs() / v)
        .fold(0.0, f64::max);
    let mut faces: Vec<([u32; 3], u32)> = w.faces.into_values().collect();
    faces.sort_unstable();
    mesh.faces = faces.iter().map(|f| f.0).collect();
    mesh.face_tag = faces.iter().map(|f| f.1).collect();
    mesh.tets = tets;
    mesh.tet_region = region;
    // A dropped boundary sliver can take the last tet of a surface vertex with it.
    super::drop_unused_points(mesh);
    (
        report.tets_below_target_after,
        report.worst_quality_after_deg,
    ) = below_target(mesh, target);
    report.seconds = start.elapsed().as_secs_f64();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn work<'a>(
        points: &'a mut Vec<[f64; 3]>,
        tets: Vec<[u32; 4]>,
        tags: &'a TagTable,
    ) -> Work<'a> {
        let mut star = vec![Vec::new(); points.len()];
        for (t, tet) in tets.iter().enumerate() {
            for &v in tet {
                star[v as usize].push(t as u32);
            }
        }
        Work {
            origin: points.clone(),
            slide_limit: vec![f64::NAN; points.len()],
            sample: None,
            slide: true,
            max_change: 0.002,
            surface_moves: 0,
            alive: vec![true; tets.len()],
            region: vec![1; tets.len()],
            points,
            tets,
            star,
            faces: FaceMap::new(),
            tags,
            region_volume: vec![1.0; 2],
            region_change: vec![0.0; 2],
            region_tets: vec![0, 10],
        }
    }

    fn live(w: &Work<'_>) -> Vec<f64> {
        (0..w.tets.len())
            .filter(|&t| w.alive[t])
            .map(|t| w.q(t))
            .collect()
    }

    /// A flat bipyramid over the triangle abc, apexes `h` above and below.
    fn bipyramid(h: f64) -> Vec<[f64; 3]> {
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 0.866, 0.0],
            [0.5, 0.289, h],
            [0.5, 0.289, -h],
        ]
    }

    #[test]
    fn a_flat_pair_becomes_three_tets_around_the_apex_edge() {
        let mut points = bipyramid(0.1);
        let tags = TagTable::default();
        let mut w = work(&mut points, vec![[0, 1, 2, 3], [0, 2, 1, 4]], &tags);
        let before = live(&w).into_iter().fold(f64::INFINITY, f64::min);
        assert!(w.flip_2_3(0, 3));
        let after = live(&w);
        assert_eq!(after.len(), 3);
        assert!(
            after.iter().all(|&q| q > 2.0 * before),
            "{before} -> {after:?}"
        );
        // Undoing it is not an improvement.
        assert!(!w.remove_edge(2, 3, 4));
    }

    #[test]
    fn three_tets_around_a_long_edge_become_two() {
        let mut points = bipyramid(0.8);
        let tags = TagTable::default();
        let mut w = work(
            &mut points,
            vec![[0, 1, 4, 3], [1, 2, 4, 3], [2, 0, 4, 3]],
            &tags,
        );
        assert!(live(&w).iter().all(|&q| q > 0.0), "positive tets");
        assert!(w.remove_edge(0, 3, 4));
        let after = live(&w);
        assert_eq!(after.len(), 2);
        assert!(after.iter().all(|&q| q > 69.0), "{after:?}");
        // A pair with good quality is not flipped back.
        let t = (0..w.tets.len()).find(|&t| w.alive[t]).unwrap() as u32;
        assert!((0..4).all(|k| !w.flip_2_3(t, k)));
    }

    #[test]
    fn a_free_vertex_moves_towards_a_better_star_and_a_held_one_stays() {
        // Four tets around vertex 4, pushed close to the base of one of them.
        let mut points = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.02, 0.3, 0.3],
        ];
        let tets: Vec<[u32; 4]> = [[1, 2, 3, 4], [0, 3, 2, 4], [0, 1, 3, 4], [0, 2, 1, 4]]
            .into_iter()
            .map(|mut t| {
                let [a, b, c, d] = t.map(|v| points[v as usize]);
                if signed_volume(a, b, c, d) < 0.0 {
                    t.swap(0, 1);
                }
                t
            })
            .collect();
        let tags = TagTable::new(&[1], &[FaceTag::Lateral]);
        let mut w = work(&mut points, tets, &tags);
        assert!(live(&w).iter().all(|&q| q > 0.0), "positive tets");
        let before = live(&w).into_iter().fold(f64::INFINITY, f64::min);
        // On an outer face with no sample surface to slide on, it is held.
        let lateral = tags.face_id(FaceTag::Lateral).unwrap();
        let f = face_opposite(w.tets[0], 0);
        w.faces.insert(face_key(f), (f, lateral));
        assert!(!w.smooth(4), "held vertices stay");
        w.faces.clear();
        assert!(w.smooth(4));
        let after = live(&w).into_iter().fold(f64::INFINITY, f64::min);
        assert!(after > before + 5.0, "{before} -> {after}");
    }

    #[test]
    fn a_vertex_on_the_top_slides_within_it_and_stays_on_the_sample() {
        // A fan of six top faces around vertex 0, pushed towards vertex 1, over an
        // apex inside the sample; the tets of the fan are the star of vertex 0.
        let mut points = vec![[0.7, 0.0, 1.0]];
        for k in 0..6 {
            let a = k as f64 * std::f64::consts::PI / 3.0;
            points.push([a.cos(), a.sin(), 1.0]);
        }
        points.push([0.0, 0.0, 0.2]);
        let tets: Vec<[u32; 4]> = (0..6u32)
            .map(|k| {
                let mut t = [0, 1 + k, 1 + (k + 1) % 6, 7];
                let [a, b, c, d] = t.map(|v| points[v as usize]);
                if signed_volume(a, b, c, d) < 0.0 {
                    t.swap(0, 1);
                }
                t
            })
            .collect();
        let tags = TagTable::new(&[1], &[FaceTag::Top]);
        let top = tags.face_id(FaceTag::Top).unwrap();
        let mut w = work(&mut points, tets, &tags);
        for k in 0..6u32 {
            let f = [0, 1 + k, 1 + (k + 1) % 6];
            w.faces.insert(face_key(f), (f, top));
        }
        w.sample = Some(SampleShape::Cylinder(crate::model::Cylinder {
            centre: [0.0, 0.0],
            radius: 10.0,
            z_min: 0.0,
            z_max: 1.0,
        }));
        let before = live(&w).into_iter().fold(f64::INFINITY, f64::min);
        assert!(w.smooth(0));
        let after = live(&w).into_iter().fold(f64::INFINITY, f64::min);
        let p = w.points[0];
        assert!(after > before + 1.0, "{before} -> {after}");
        assert_eq!(p[2], 1.0, "on the top");
        assert!(p[0] < 0.7, "towards the centre: {p:?}");
        assert!(norm(sub(p, [0.7, 0.0, 1.0])) <= w.slide_limit[0], "{p:?}");
        assert_eq!(w.surface_moves, 1);
        // Held, it stays.
        w.slide = false;
        w.points[0] = [0.7, 0.0, 1.0];
        assert!(!w.smooth(0));
    }

    const SLIVER: [u32; 4] = [0, 1, 2, 3];

    /// Sliver 0 of height `h` over a unit triangle, and one tet on each of its faces
    /// (their apexes far off: only topology matters for those).
    fn sliver_with_neighbours(h: f64) -> (Vec<[f64; 3]>, Vec<[u32; 4]>) {
        let mut points = bipyramid(h);
        points.extend([
            [5.0, 5.0, 5.0],
            [6.0, 5.0, 5.0],
            [5.0, 6.0, 5.0],
            [5.0, 5.0, 6.0],
        ]);
        let mut tets = vec![SLIVER];
        for k in 0..4 {
            let [a, b, c] = face_opposite(SLIVER, k);
            tets.push([a, c, b, 5 + k as u32]);
        }
        (points, tets)
    }

    #[test]
    fn a_sliver_between_two_faces_of_a_particle_joins_it_and_the_tags_follow() {
        // Sliver 0 in the matrix; across its faces opposite corners 0 and 1 lies
        // particle 2, across the other two more matrix.
        let sliver = SLIVER;
        let (mut points, tets) = sliver_with_neighbours(0.1);
        let tags = TagTable::new(&[1, 2], &[FaceTag::Interface(2)]);
        let interface = tags.face_id(FaceTag::Interface(2)).unwrap();
        let mut faces = FaceMap::new();
        for k in 0..2 {
            let f = face_opposite(sliver, k);
            faces.insert(face_key(f), (f, interface));
        }
        let mut w = work(&mut points, tets, &tags);
        w.region = vec![1, 2, 2, 1, 1];
        w.faces = faces;
        w.region_volume = vec![0.0, 100.0, 100.0];
        w.region_change = vec![0.0; 3];
        w.region_tets = vec![0, 3, 2];
        assert_eq!(w.reassign(0, 0.002), Some(false));
        assert_eq!(w.region[0], 2);
        // The faces towards the particle are inside it now; those towards the
        // matrix are its interface.
        let mut expected: Vec<[u32; 3]> =
            (2..4).map(|k| face_key(face_opposite(sliver, k))).collect();
        expected.sort_unstable();
        let mut got: Vec<[u32; 3]> = w.faces.keys().copied().collect();
        got.sort_unstable();
        assert_eq!(got, expected);
        assert!(w.faces.values().all(|&(_, id)| id == interface));
        // A tag the mesh does not have (a new contact) stops it.
        let tags = TagTable::new(&[1, 2, 3], &[FaceTag::Interface(2)]);
        let (mut points, tets) = sliver_with_neighbours(0.1);
        let mut w = work(&mut points, tets, &tags);
        w.region = vec![1, 2, 2, 3, 1];
        w.region_volume = vec![0.0, 100.0, 100.0, 100.0];
        w.region_change = vec![0.0; 4];
        w.region_tets = vec![0, 2, 2, 1];
        assert_eq!(w.reassign(0, 0.002), None);
        assert_eq!(w.region[0], 1);
    }

    /// A sliver worth 1.5 budgets of the particle it would join: refused at 19
    /// degrees, given to the particle below the 10 degree bound (twice the budget).
    #[test]
    fn a_sliver_below_the_bound_may_move_twice_the_volume_budget() {
        let tags = TagTable::new(&[1, 2], &[FaceTag::Interface(2)]);
        let interface = tags.face_id(FaceTag::Interface(2)).unwrap();
        for (h, joins) in [(0.1, false), (0.03, true)] {
            let (mut points, tets) = sliver_with_neighbours(h);
            let mut w = work(&mut points, tets, &tags);
            let quality = w.q(0);
            assert_eq!(quality < HARD_SLIVER_DEG, joins, "{h}: {quality}");
            let volume = w.tet_volume(0);
            w.region = vec![1, 2, 2, 1, 1];
            for k in 0..2 {
                let f = face_opposite(SLIVER, k);
                w.faces.insert(face_key(f), (f, interface));
            }
            w.region_volume = vec![0.0, 100.0, volume / (1.5 * 0.002)];
            w.region_change = vec![0.0; 3];
            w.region_tets = vec![0, 3, 2];
            assert_eq!(w.reassign(0, 0.002).is_some(), joins, "{h}: {quality}");
            assert_eq!(w.region[0], if joins { 2 } else { 1 });
        }
    }
}
