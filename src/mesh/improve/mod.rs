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
//! What is still below the bound after all that gets an edge split: a vertex at
//! the middle of one of its edges, moved within its freedom (see `split`), and as
//! many rounds again. A mesh that meets the bound without it is not touched by it.
//!
//! The tets of an ITZ (`TagTable::itz`), flat where the layer is thinner than the
//! elements around it, are not worked on: no flip, split or reassignment changes
//! them, a vertex of theirs moves only where they all stay positive, and a sliver
//! squeezed against the layer may join it (without a volume budget: the layer is
//! thin, and a sliver between two layers is layer).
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

mod flips;
mod reassign;
mod smooth;
mod split;
#[cfg(test)]
mod tests;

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
    /// Edges split at a sliver that nothing else lifted past the bound.
    pub edges_split: usize,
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
    /// The region whose tets nothing changes (the ITZ, flat by design); its
    /// vertices move only where its tets stay positive.
    frozen: Option<u32>,
    /// While a sliver is given to the ITZ: the particle of the layer it joins.
    itz_particle: Option<u32>,
}

impl Work<'_> {
    fn corners(&self, t: [u32; 4]) -> [[f64; 3]; 4] {
        t.map(|v| self.points[v as usize])
    }

    fn tet_volume(&self, t: u32) -> f64 {
        let [a, b, c, d] = self.corners(self.tets[t as usize]);
        signed_volume(a, b, c, d)
    }

    /// The largest change of a region's volume relative to its own; the ITZ's,
    /// which takes slivers without a budget, is in its own summary.
    fn largest_region_change(&self) -> f64 {
        self.region_change
            .iter()
            .zip(&self.region_volume)
            .enumerate()
            .skip(1)
            .filter(|&(r, (_, &v))| v > 0.0 && Some(r as u32) != self.frozen)
            .map(|(_, (c, v))| c.abs() / v)
            .fold(0.0, f64::max)
    }

    fn is_frozen(&self, t: u32) -> bool {
        Some(self.region[t as usize]) == self.frozen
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
}

impl Work<'_> {
    /// The tets below `below` degrees, in index order.
    fn below(&self, below: f64) -> Vec<u32> {
        use rayon::prelude::*;
        (0..self.tets.len() as u32)
            .into_par_iter()
            .filter(|&t| self.alive[t as usize] && !self.is_frozen(t) && self.q(t as usize) < below)
            .collect()
    }

    /// One try at every tet below `below` degrees, in index order; whether
    /// anything changed.
    fn round(&mut self, below: f64, options: &ImproveOptions, report: &mut ImproveReport) -> bool {
        let mut changed = false;
        for t in self.below(below) {
            if self.alive[t as usize] && self.q(t as usize) < below {
                changed |= self.fix(t, options, report);
            }
        }
        changed
    }

    /// An edge split at every tet still below the bound; whether any was kept.
    fn split_hard(&mut self, report: &mut ImproveReport) -> bool {
        let mut changed = false;
        for t in self.below(HARD_SLIVER_DEG) {
            if self.alive[t as usize]
                && self.q(t as usize) < HARD_SLIVER_DEG
                && self.split_an_edge(t)
            {
                report.edges_split += 1;
                changed = true;
            }
        }
        changed
    }

    /// One try at tet `t`, below the target: the first of removing one of its
    /// edges, a 2-3 flip, moving its vertices that works, then (if none did, or
    /// the tet is still below the bound) giving it to the region across. Whether
    /// anything changed.
    fn fix(&mut self, t: u32, options: &ImproveOptions, report: &mut ImproveReport) -> bool {
        let tet = self.tets[t as usize];
        // Edges first: removing the worst edge is what unmakes a sliver.
        let mut done = false;
        for (i, j) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
            if self.remove_edge(t, tet[i], tet[j]) {
                report.edges_removed += 1;
                done = true;
                break;
            }
        }
        if !done {
            for k in 0..4 {
                if self.flip_2_3(t, k) {
                    report.flips_2_3 += 1;
                    done = true;
                    break;
                }
            }
        }
        if !done {
            for v in tet {
                if self.smooth(v) {
                    report.vertices_moved += 1;
                    done = true;
                }
            }
        }
        // Smoothing may have helped a little without lifting the tet past the
        // hard bound; reassignment is then still worth a try.
        let still_hard = self.alive[t as usize] && self.q(t as usize) < HARD_SLIVER_DEG;
        if (!done || still_hard) && options.reassign_slivers {
            let volume = self.tet_volume(t);
            if let Some(dropped) = self.reassign(t, options.max_region_volume_change) {
                if dropped {
                    report.slivers_dropped += 1;
                } else {
                    report.slivers_reassigned += 1;
                }
                report.volume_reassigned_mm3 += volume;
                done = true;
            }
        }
        done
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

/// The tets below `target` degrees and the smallest dihedral angle of the mesh,
/// the ITZ's left out (nothing here changes them).
fn below_target(mesh: &TetMesh, target: f64) -> (usize, f64) {
    use rayon::prelude::*;
    let itz = mesh.tags.itz();
    mesh.tets
        .par_iter()
        .zip(&mesh.tet_region)
        .filter(|(_, &r)| Some(r) != itz)
        .map(|(t, _)| {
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
    let frozen = mesh.tags.itz();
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
        frozen,
        itz_particle: None,
    };
    for pass in 0..options.passes + options.bound_passes {
        let below = if pass < options.passes {
            target
        } else {
            HARD_SLIVER_DEG
        };
        report.passes = pass + 1;
        if !w.round(below, options, &mut report) {
            break;
        }
    }
    // The last resort, for what is still below the bound: split an edge, then as
    // many rounds again.
    if w.split_hard(&mut report) {
        for _ in 0..options.bound_passes {
            report.passes += 1;
            if !w.round(HARD_SLIVER_DEG, options, &mut report) {
                break;
            }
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
    report.max_region_volume_change = w.largest_region_change();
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
