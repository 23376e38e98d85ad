//! Multi-label voxel-face extraction, the topology of multi-label surface nets.
//!
//! Every face between two voxels of different labels becomes one quad whose corners
//! are voxel corners; in surface nets these corners are the cell vertices, which the
//! smoother then moves within their cell. Each interface therefore exists exactly
//! once, is shared by its two regions, and the unsmoothed complex is closed and free
//! of intersections by construction.
//!
//! Corner planes are processed in parallel: a corner is a vertex when the eight
//! voxels around it are not all equal; vertices are numbered in raster order of the
//! corners (z, then y, then x), so the output does not depend on the thread count.

use ndarray::ArrayView3;
use rayon::prelude::*;

use crate::model::{FaceTag, LabelVolume, SampleFace, MATRIX_LABEL, OUTSIDE_LABEL};

/// One voxel face between two labels. Corners are ordered so that the normal (right-
/// hand rule, in world coordinates) points from `inside` to `outside`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Quad {
    pub corners: [u32; 4],
    pub inside: u32,
    pub outside: u32,
    pub tag: FaceTag,
    /// Axis of the normal (0 z, 1 y, 2 x) and whether it points along +axis.
    pub axis: u8,
    pub positive: bool,
}

/// The voxel-face complex: vertex positions as corner indices `[z, y, x]` (corner k
/// of an axis lies half a voxel before voxel k's centre) and quads.
pub(crate) struct VoxelFaces {
    pub corners: Vec<[u32; 3]>,
    pub quads: Vec<Quad>,
}

/// The tag of a face between `inside` and `outside` (outside < inside, or 0) whose
/// outward normal points along `axis` (0 z, 1 y, 2 x) with sign `positive`.
fn face_tag(inside: u32, outside: u32, axis: usize, positive: bool) -> FaceTag {
    match (inside, outside) {
        (l, OUTSIDE_LABEL) => match (axis, positive) {
            (0, true) => SampleFace::Top,
            (0, false) => SampleFace::Bottom,
            _ => SampleFace::Lateral,
        }
        .tag_of(l),
        (l, MATRIX_LABEL) => FaceTag::Interface(l),
        (b, a) => FaceTag::Contact(a, b),
    }
}

/// Voxel plane `z` with a border of `OUTSIDE_LABEL`: `(ny + 2) x (nx + 2)`, voxel
/// `[y, x]` at `(y + 1) * (nx + 2) + x + 1`; all outside beyond the volume.
fn padded_plane(data: &ArrayView3<u32>, z: i64) -> Vec<u32> {
    let (nz, ny, nx) = data.dim();
    let width = nx + 2;
    let mut plane = vec![OUTSIDE_LABEL; (ny + 2) * width];
    if z >= 0 && (z as usize) < nz {
        for y in 0..ny {
            let row = &mut plane[(y + 1) * width + 1..(y + 1) * width + 1 + nx];
            for (out, &l) in row
                .iter_mut()
                .zip(data.slice(ndarray::s![z as usize, y, ..]))
            {
                *out = l;
            }
        }
    }
    plane
}

/// Vertex numbers local to corner plane `cz` (`u32::MAX` where none) and the
/// vertices' corner indices, from the padded voxel planes `cz - 1` and `cz`. A
/// corner is a vertex when the eight voxels around it are not all equal.
fn plane_vertices(
    below: &[u32],
    above: &[u32],
    cz: u32,
    ny: usize,
    nx: usize,
) -> (Vec<u32>, Vec<[u32; 3]>) {
    let width = nx + 2;
    let mut ids = vec![u32::MAX; (ny + 1) * (nx + 1)];
    let mut corners = Vec::new();
    for cy in 0..=ny {
        // Corner (cy, cx) touches padded voxels (cy..cy+1, cx..cx+1) in both planes.
        let r0 = cy * width;
        let r1 = r0 + width;
        for cx in 0..=nx {
            let first = below[r0 + cx];
            let differs = below[r0 + cx + 1] != first
                || below[r1 + cx] != first
                || below[r1 + cx + 1] != first
                || above[r0 + cx] != first
                || above[r0 + cx + 1] != first
                || above[r1 + cx] != first
                || above[r1 + cx + 1] != first;
            if differs {
                ids[cy * (nx + 1) + cx] = corners.len() as u32;
                corners.push([cz, cy as u32, cx as u32]);
            }
        }
    }
    (ids, corners)
}

/// Extracts every face between different labels (the outside padding included).
pub(crate) fn voxel_faces(labels: &LabelVolume) -> VoxelFaces {
    let data = labels.data.view();
    let (nz, ny, nx) = data.dim();
    let width = nx + 2;
    let row = nx + 1;
    // Pass 1: vertices of every corner plane, in parallel, then global offsets.
    // Runs of consecutive planes per task, so each padded plane is built once per run.
    let run = (nz + 1).div_ceil(4 * rayon::current_num_threads()).max(1);
    let planes: Vec<(Vec<u32>, Vec<[u32; 3]>)> = (0..=nz as i64)
        .step_by(run)
        .collect::<Vec<_>>()
        .into_par_iter()
        .flat_map_iter(|first| {
            let last = (first + run as i64).min(nz as i64 + 1);
            let mut below = padded_plane(&data, first - 1);
            (first..last).map(move |cz| {
                let above = padded_plane(&data, cz);
                let out = plane_vertices(&below, &above, cz as u32, ny, nx);
                below = above;
                out
            })
        })
        .collect();
    let mut offsets = Vec::with_capacity(planes.len());
    let mut total = 0u32;
    for (_, corners) in &planes {
        offsets.push(total);
        total += corners.len() as u32;
    }
    let id = |c: [i64; 3]| -> u32 {
        let (ids, _) = &planes[c[0] as usize];
        let local = ids[c[1] as usize * row + c[2] as usize];
        debug_assert_ne!(local, u32::MAX, "a face corner is always a vertex");
        offsets[c[0] as usize] + local
    };
    // Pass 2: faces of voxel plane z with its +1 neighbours along each axis, in
    // parallel; voxel plane -1 is the outside padding below the volume.
    let per_plane: Vec<Vec<Quad>> = (-1..nz as i64)
        .step_by(run)
        .collect::<Vec<_>>()
        .into_par_iter()
        .flat_map_iter(|first| {
            let last = (first + run as i64).min(nz as i64);
            let mut here = padded_plane(&data, first);
            (first..last).map(move |z| {
                let next = padded_plane(&data, z + 1);
                let mut quads = Vec::new();
                for py in 0..=ny {
                    for px in 0..=nx {
                        let at = py * width + px;
                        let a = here[at];
                        let neighbours = [next[at], here[at + width], here[at + 1]];
                        for (axis, &b) in neighbours.iter().enumerate() {
                            if a == b {
                                continue;
                            }
                            let (y, x) = (py as i64 - 1, px as i64 - 1);
                            let d = [(axis == 0) as i64, (axis == 1) as i64, (axis == 2) as i64];
                            // Voxel v spans corners v..v+1, so this face starts at corner
                            // v + d and spans the other two axes, in index directions
                            // (u, w) whose world cross product is +axis.
                            let c0 = [z + d[0], y + d[1], x + d[2]];
                            let (u, w) = match axis {
                                0 => ([0, 0, 1], [0, 1, 0]),
                                1 => ([1, 0, 0], [0, 0, 1]),
                                _ => ([0, 1, 0], [1, 0, 0]),
                            };
                            let add =
                                |c: [i64; 3], e: [i64; 3]| [c[0] + e[0], c[1] + e[1], c[2] + e[2]];
                            let ring = [c0, add(c0, u), add(add(c0, u), w), add(c0, w)].map(id);
                            let (inside, outside) =
                                if b == OUTSIDE_LABEL || (a != OUTSIDE_LABEL && a > b) {
                                    (a, b)
                                } else {
                                    (b, a)
                                };
                            let positive = inside == a;
                            let corners = if positive {
                                ring
                            } else {
                                [ring[0], ring[3], ring[2], ring[1]]
                            };
                            quads.push(Quad {
                                corners,
                                inside,
                                outside,
                                tag: face_tag(inside, outside, axis, positive),
                                axis: axis as u8,
                                positive,
                            });
                        }
                    }
                }
                here = next;
                quads
            })
        })
        .collect();
    let mut corners = Vec::with_capacity(total as usize);
    for (_, c) in planes {
        corners.extend(c);
    }
    VoxelFaces {
        corners,
        quads: per_plane.concat(),
    }
}
