//! Particle volumes after remeshing: the vertices that may move, the clearance of
//! interfaces from the sample surface, and the correction along the normals.

use super::*;
use crate::surface::volume_moves::{volume_moves, Mover};

/// The particle whose interface with the matrix alone a free vertex lies on.
pub(super) fn movable_vertices(
    n: usize,
    fixed: &[bool],
    triangles: &[PatchTriangle],
    frozen: &[bool],
) -> Vec<Option<u32>> {
    // None: unseen; Some(Some(l)): only Interface(l); Some(None): anything else.
    let mut seen: Vec<Option<Option<u32>>> = vec![None; n];
    for t in triangles {
        let own = match (t.tag, t.parts) {
            (FaceTag::Interface(l), 0) if !frozen[t.patch as usize] => Some(l),
            _ => None,
        };
        for v in t.vertices {
            let s = &mut seen[v as usize];
            *s = match *s {
                None => Some(own),
                Some(prev) if prev == own => Some(own),
                _ => Some(None),
            };
        }
    }
    seen.iter()
        .zip(fixed)
        .map(|(s, &f)| if f { None } else { s.flatten() })
        .collect()
}

/// Volume enclosed by each label's triangles (index = label).
pub(super) fn region_volumes(
    positions: &[[f64; 3]],
    triangles: &[PatchTriangle],
    labels: usize,
) -> Vec<f64> {
    let centre = positions
        .iter()
        .fold([0.0; 3], |a, p| [a[0] + p[0], a[1] + p[1], a[2] + p[2]])
        .map(|c| c / positions.len().max(1) as f64);
    let mut volumes = vec![0.0; labels];
    for t in triangles {
        let [a, b, c] = t.vertices.map(|v| sub(positions[v as usize], centre));
        let v = dot(a, cross(b, c)) / 6.0;
        volumes[t.inside as usize] += v;
        if t.outside != OUTSIDE_LABEL {
            volumes[t.outside as usize] -= v;
        }
    }
    volumes
}

/// A movable vertex closer to the sample surface than this many of its mean edge
/// lengths (but not on it) is moved inward to that depth. Where a particle grazes
/// the sample surface its interface runs within a fraction of a voxel of it, over
/// cut and lateral triangles that alternate; the tets squeezed between would be
/// flat whatever the mesher does. At this depth an interface triangle rises from
/// the sample surface at about 20 degrees or more.
pub(super) const SAMPLE_CLEARANCE_EDGES: f64 = 0.35;
/// The farthest such a move goes, in voxels: the interface stays near its voxels.
pub(super) const MAX_CLEARANCE_MOVE_VOX: f64 = 0.5;

/// Moves every movable vertex inside the sample to [`SAMPLE_CLEARANCE_EDGES`] of its
/// mean edge length from the sample surface, if it is nearer (by at most
/// [`MAX_CLEARANCE_MOVE_VOX`]); returns each vertex's clearance (0 for the others)
/// and how many moved.
pub(super) fn keep_clear_of_sample(
    positions: &mut [[f64; 3]],
    triangles: &[PatchTriangle],
    movable: &[Option<u32>],
    sample: Option<&SampleShape>,
    voxel: f64,
) -> (Vec<f64>, usize) {
    let mut clearance = vec![0.0; positions.len()];
    let Some(sample) = sample else {
        return (clearance, 0);
    };
    let mut edge_sum = vec![0.0f64; positions.len()];
    let mut edges = vec![0u32; positions.len()];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t.vertices[k] as usize, t.vertices[(k + 1) % 3] as usize);
            let length = norm(sub(positions[a], positions[b]));
            for v in [a, b] {
                edge_sum[v] += length;
                edges[v] += 1;
            }
        }
    }
    let mut moved = 0;
    for v in 0..positions.len() {
        if movable[v].is_none() || edges[v] == 0 {
            continue;
        }
        let depth = sample.depth(positions[v]);
        if depth < 0.0 {
            continue;
        }
        let wanted = SAMPLE_CLEARANCE_EDGES * edge_sum[v] / f64::from(edges[v]);
        clearance[v] = wanted.min(depth + MAX_CLEARANCE_MOVE_VOX * voxel);
        if depth < clearance[v] {
            positions[v] = sample.moved_inside(positions[v], clearance[v]);
            moved += 1;
        }
    }
    (clearance, moved)
}

/// Moves the movable vertices of each particle along their normals so that its
/// volume returns to its voxel volume (a few passes). A move may not bring a vertex
/// nearer the sample surface than its `clearance` (or than it is, if nearer): an
/// interface pushed across the sample surface would enclose a sliver of matrix
/// outside the sample, and one near it would squeeze flat tets.
pub(super) fn correct_volumes(
    positions: &mut [[f64; 3]],
    triangles: &[PatchTriangle],
    movable: &[Option<u32>],
    clearance: &[f64],
    target: &[f64],
    sample: Option<&SampleShape>,
) {
    let movers: Vec<Option<Mover>> = movable.iter().map(|m| m.map(Mover::Own)).collect();
    for _ in 0..4 {
        let volumes = region_volumes(positions, triangles, target.len());
        let vertices = triangles.iter().map(|t| t.vertices);
        let moves = volume_moves(positions, vertices, &movers, &volumes, target);
        for (v, m) in moves.iter().enumerate() {
            let Some(m) = m else { continue };
            let moved = [0, 1, 2].map(|k| positions[v][k] + m[k]);
            if let Some(s) = sample {
                let depth = s.depth(moved);
                if depth < s.depth(positions[v]) && depth < clearance[v] {
                    continue;
                }
            }
            positions[v] = moved;
        }
    }
}
