//! Smoothing of the surface net: Laplace, Taubin (lambda/mu) and HC, with every
//! vertex kept in a box around its voxel corner (the surface-nets constraint, which
//! bounds the distance to the voxel boundary), junction curves smoothed as curves,
//! boundary vertices on the analytic sample surface, then a per-particle volume
//! correction along the normals, and a local back-off wherever a triangle flipped
//! or two triangles intersect.

use std::collections::HashMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::backend::SurfaceBackend;
use super::net::{Net, VertexKind};
use super::volume_moves::{volume_moves, Mover};
use crate::error::Result;
use crate::model::mesh_math::{cross, dot, sub};
use crate::model::{FaceTag, OUTSIDE_LABEL};

/// The smoothing filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Smoothing {
    /// Voxel faces as they are (staircase surfaces).
    None,
    /// Umbrella operator, `p += strength * (mean of neighbours - p)`: shrinks, so
    /// the volume correction has most to do.
    Laplace,
    /// Taubin's lambda/mu filter (lambda = strength, mu from a pass-band of 0.1):
    /// smooths without shrinking.
    Taubin,
    /// Vollmer's HC filter (alpha 0.1, beta 0.6): a Laplace step pulled back
    /// towards the previous and the original positions.
    Hc,
}

/// Parameters of the surface stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceOptions {
    /// Default Taubin.
    pub smoothing: Smoothing,
    /// Smoothing iterations (a Taubin iteration is a lambda and a mu step); default 10.
    pub iterations: usize,
    /// The Laplace step lambda, in (0, 1]; default 0.5.
    pub strength: f64,
    /// Every vertex stays within this many voxels of its voxel corner along each
    /// axis, so the smoothed surface is within sqrt(3) times that of the voxel
    /// boundary (plus the projection of outer faces onto the sample surface), and
    /// no edge is shorter than 1 - 2 x that (in voxels). Default 0.35: planes at
    /// any angle still come out flat, and edges stay over 0.3 voxel, which keeps
    /// TetGen from refining around needles (0.5, the surface-nets cell, lets
    /// neighbours meet).
    pub constraint_vox: f64,
    /// Move particle surfaces along their normals so that every particle keeps
    /// its voxel volume (default true).
    pub preserve_volume: bool,
    /// How the smoothed surfaces are remeshed (`[surface.remesh]`; default graded).
    pub remesh: super::remesh::RemeshOptions,
    /// Thickness in mm of an interfacial transition zone around every particle,
    /// on the matrix side: one region `itz` (see `surface::add_itz`). Default none.
    pub itz_thickness_mm: Option<f64>,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        SurfaceOptions {
            smoothing: Smoothing::Taubin,
            iterations: 10,
            strength: 0.5,
            constraint_vox: 0.35,
            preserve_volume: true,
            remesh: super::remesh::RemeshOptions::default(),
            itz_thickness_mm: None,
        }
    }
}

const TAUBIN_PASS_BAND: f64 = 0.1;
const HC_ALPHA: f64 = 0.1;
const HC_BETA: f64 = 0.6;
/// A triangle whose normal turned 90 degrees or more from its voxel face's normal
/// (projected onto the sample surface) has flipped.
const FLIP_COS: f64 = 0.0;
/// Volume-correction passes after smoothing and after each back-off.
pub(crate) const VOLUME_PASSES: usize = 4;
const MAX_BACKOFF_ROUNDS: usize = 8;

/// What smoothing did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SmoothingReport {
    pub smoothing: Option<Smoothing>,
    pub iterations: usize,
    /// Largest distance of a vertex from its voxel corner, in voxel edges (the
    /// smallest spacing): bounds the distance to the voxel boundary.
    pub max_displacement_vox: f64,
    /// Largest |region volume - voxel volume| / voxel volume over particles, and
    /// the same for the matrix.
    pub max_particle_volume_error: f64,
    pub matrix_volume_error: f64,
    /// Vertices moved back towards the voxel surface to undo a flip or an
    /// intersection, and the rounds that took.
    pub backed_off_vertices: usize,
    pub backoff_rounds: usize,
}

/// Laplacian `mean(neighbours) - p` of every vertex (zero for corners).
fn laplacians(net: &Net, pos: &[[f64; 3]]) -> Vec<[f64; 3]> {
    (0..net.len())
        .into_par_iter()
        .map(|v| {
            let nb = net.neighbours(v);
            if nb.is_empty() {
                return [0.0; 3];
            }
            let mut m = [0.0; 3];
            for &u in nb {
                let q = pos[u as usize];
                m = [m[0] + q[0], m[1] + q[1], m[2] + q[2]];
            }
            let k = nb.len() as f64;
            let p = pos[v];
            [m[0] / k - p[0], m[1] / k - p[1], m[2] / k - p[2]]
        })
        .collect()
}

fn laplace_step(net: &Net, pos: &mut Vec<[f64; 3]>, factor: f64) {
    let lap = laplacians(net, pos);
    *pos = (0..net.len())
        .into_par_iter()
        .map(|v| {
            let (p, l) = (pos[v], lap[v]);
            net.constrain(v, [0, 1, 2].map(|k| p[k] + factor * l[k]))
        })
        .collect();
}

fn hc_step(net: &Net, pos: &mut Vec<[f64; 3]>, lambda: f64) {
    let previous = pos.clone();
    let lap = laplacians(net, &previous);
    let moved: Vec<[f64; 3]> = (0..net.len())
        .into_par_iter()
        .map(|v| [0, 1, 2].map(|k| previous[v][k] + lambda * lap[v][k]))
        .collect();
    let pull: Vec<[f64; 3]> = (0..net.len())
        .into_par_iter()
        .map(|v| {
            let (o, q) = (net.anchors[v], previous[v]);
            [0, 1, 2].map(|k| moved[v][k] - (HC_ALPHA * o[k] + (1.0 - HC_ALPHA) * q[k]))
        })
        .collect();
    *pos = (0..net.len())
        .into_par_iter()
        .map(|v| {
            let nb = net.neighbours(v);
            let mut mean = [0.0; 3];
            for &u in nb {
                mean = [0, 1, 2].map(|k| mean[k] + pull[u as usize][k]);
            }
            let k_nb = nb.len().max(1) as f64;
            let p = [0, 1, 2]
                .map(|k| moved[v][k] - (HC_BETA * pull[v][k] + (1.0 - HC_BETA) * mean[k] / k_nb));
            net.constrain(v, p)
        })
        .collect();
}

/// The smoothed positions, before volume correction.
pub(crate) fn smooth_positions(net: &Net, options: &SurfaceOptions) -> Vec<[f64; 3]> {
    let mut pos = net.anchors.clone();
    let lambda = options.strength;
    for _ in 0..options.iterations {
        match options.smoothing {
            Smoothing::None => break,
            Smoothing::Laplace => laplace_step(net, &mut pos, lambda),
            Smoothing::Taubin => {
                let mu = 1.0 / (TAUBIN_PASS_BAND - 1.0 / lambda);
                laplace_step(net, &mut pos, lambda);
                laplace_step(net, &mut pos, mu);
            }
            Smoothing::Hc => hc_step(net, &mut pos, lambda),
        }
    }
    pos
}

/// Splits every quad along the diagonal that gives the better worse triangle.
pub(crate) fn triangulate(net: &Net, pos: &[[f64; 3]]) -> Vec<[u32; 3]> {
    net.quads
        .par_iter()
        .flat_map_iter(|quad| {
            let c = quad.corners;
            let q = |a: u32, b: u32, d: u32| {
                triangle_quality(pos[a as usize], pos[b as usize], pos[d as usize])
            };
            let split02 = q(c[0], c[1], c[2]).min(q(c[0], c[2], c[3]));
            let split13 = q(c[1], c[2], c[3]).min(q(c[1], c[3], c[0]));
            if split02 >= split13 {
                [[c[0], c[1], c[2]], [c[0], c[2], c[3]]]
            } else {
                [[c[1], c[2], c[3]], [c[1], c[3], c[0]]]
            }
        })
        .collect()
}

/// 4 sqrt(3) area / sum of squared edges: 1 for an equilateral triangle, 0 when flat.
fn triangle_quality(a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> f64 {
    let n = cross(sub(b, a), sub(c, a));
    let area = 0.5 * dot(n, n).sqrt();
    let edges = [sub(b, a), sub(c, b), sub(a, c)]
        .iter()
        .map(|e| dot(*e, *e))
        .sum::<f64>();
    if edges == 0.0 {
        0.0
    } else {
        4.0 * 3f64.sqrt() * area / edges
    }
}

/// Signed volume enclosed by each label's faces (index = label), about `centre`.
pub(crate) fn region_volumes(
    net: &Net,
    pos: &[[f64; 3]],
    triangles: &[[u32; 3]],
    max_label: usize,
    centre: [f64; 3],
) -> Vec<f64> {
    let mut volumes = vec![0.0; max_label + 1];
    for (t, tri) in triangles.iter().enumerate() {
        let quad = &net.quads[t / 2];
        let [a, b, c] = tri.map(|v| sub(pos[v as usize], centre));
        let v = dot(a, cross(b, c)) / 6.0;
        volumes[quad.inside as usize] += v;
        if quad.outside != OUTSIDE_LABEL {
            volumes[quad.outside as usize] -= v;
        }
    }
    volumes
}

/// Moves each particle's interface vertices along their normals, a few passes, so
/// that its volume returns to its voxel volume.
pub(crate) fn correct_volumes(
    net: &Net,
    pos: &mut [[f64; 3]],
    target: &[f64],
    centre: [f64; 3],
    frozen: &[bool],
    passes: usize,
) {
    // Vertices that may move: free, not on the boundary, not frozen by a back-off,
    // and on one particle's interface with the matrix (owned by that particle) or
    // on a contact between two particles (shared: its move is half the difference
    // of what the two need, along the normal from the inside one to the outside).
    let movers: Vec<Option<Mover>> = (0..net.len())
        .map(|v| match (net.kinds[v], net.parts[v], net.single_tag[v]) {
            (VertexKind::Free, 0, Some(FaceTag::Interface(l))) if !frozen[v] => Some(Mover::Own(l)),
            (VertexKind::Free, 0, Some(FaceTag::Contact(a, b))) if !frozen[v] => {
                Some(Mover::Shared {
                    inside: b,
                    outside: a,
                })
            }
            _ => None,
        })
        .collect();
    for _ in 0..passes {
        let triangles = triangulate(net, pos);
        let volumes = region_volumes(net, pos, &triangles, target.len() - 1, centre);
        let moves = volume_moves(pos, triangles.iter().copied(), &movers, &volumes, target);
        pos.par_iter_mut().enumerate().for_each(|(v, p)| {
            if let Some(m) = moves[v] {
                *p = net.constrain(v, [0, 1, 2].map(|k| p[k] + m[k]));
            }
        });
    }
}

/// Triangles that flipped against their voxel face or have no area.
fn flipped_triangles(reference: &[[f64; 3]], pos: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<u32> {
    triangles
        .par_iter()
        .enumerate()
        .filter(|(t, tri)| {
            let [a, b, c] = tri.map(|v| pos[v as usize]);
            let n = cross(sub(b, a), sub(c, a));
            let len = dot(n, n).sqrt();
            len == 0.0 || dot(n, reference[t / 2]) <= FLIP_COS * len
        })
        .map(|(t, _)| t as u32)
        .collect()
}

/// Backs off, round by round, the vertices of offending triangles and their
/// neighbours towards their anchors (halving their smoothing displacement, and
/// removing it in the last round), until no triangle is flipped or intersecting.
/// Returns the final triangles, the vertices touched and the rounds used.
pub(crate) fn back_off(
    net: &Net,
    pos: &mut [[f64; 3]],
    repair: &dyn SurfaceBackend,
) -> Result<(Vec<[u32; 3]>, Vec<u32>, usize)> {
    let smoothed = pos.to_vec();
    let reference: Vec<[f64; 3]> = (0..net.quads.len())
        .into_par_iter()
        .map(|q| net.anchor_normal(q))
        .collect();
    let mut weight: HashMap<u32, f64> = HashMap::new();
    for round in 0..=MAX_BACKOFF_ROUNDS {
        let triangles = triangulate(net, pos);
        let mut bad = flipped_triangles(&reference, pos, &triangles);
        bad.extend(repair.offending_triangles(pos, &triangles)?);
        if bad.is_empty() {
            let mut touched: Vec<u32> = weight.into_keys().collect();
            touched.sort_unstable();
            return Ok((triangles, touched, round));
        }
        if round == MAX_BACKOFF_ROUNDS {
            break;
        }
        let last = round + 1 == MAX_BACKOFF_ROUNDS;
        let mut touched: Vec<u32> = Vec::new();
        for &t in &bad {
            for &v in &net.quads[t as usize / 2].corners {
                touched.push(v);
                touched.extend_from_slice(net.neighbours(v as usize));
            }
        }
        touched.sort_unstable();
        touched.dedup();
        for v in touched {
            let w = weight.entry(v).or_insert(1.0);
            *w = if last { 0.0 } else { *w * 0.5 };
            let (a, s) = (net.anchors[v as usize], smoothed[v as usize]);
            let blended = [0, 1, 2].map(|k| a[k] + *w * (s[k] - a[k]));
            pos[v as usize] = net.project(v as usize, blended);
        }
    }
    Err(crate::error::Error::stage(
        "surface smoothing",
        format!(
            "triangles still flip or intersect after moving {} vertices back to the voxel surface",
            weight.len()
        ),
        "smooth less (`surface.iterations`, or `surface.smoothing` none) and report the input: the voxel surface itself should be valid",
    ))
}
