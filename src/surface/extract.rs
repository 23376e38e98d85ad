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

use crate::model::{FaceTag, LabelVolume, MATRIX_LABEL, OUTSIDE_LABEL};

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
        (MATRIX_LABEL, OUTSIDE_LABEL) => match (axis, positive) {
            (0, true) => FaceTag::Top,
            (0, false) => FaceTag::Bottom,
            _ => FaceTag::Lateral,
        },
        (l, OUTSIDE_LABEL) => FaceTag::Cut(l),
        (l, MATRIX_LABEL) => FaceTag::Interface(l),
        (b, a) => FaceTag::Contact(a, b),
    }
}

/// Label at a voxel index, `OUTSIDE_LABEL` beyond the volume.
#[inline]
fn label_at(data: &ArrayView3<u32>, z: i64, y: i64, x: i64) -> u32 {
    let (nz, ny, nx) = data.dim();
    if z < 0 || y < 0 || x < 0 || z >= nz as i64 || y >= ny as i64 || x >= nx as i64 {
        OUTSIDE_LABEL
    } else {
        data[[z as usize, y as usize, x as usize]]
    }
}

/// Whether corner `[cz, cy, cx]` is a vertex: the eight voxels around it differ.
#[inline]
fn corner_used(data: &ArrayView3<u32>, cz: i64, cy: i64, cx: i64) -> bool {
    let first = label_at(data, cz - 1, cy - 1, cx - 1);
    for dz in -1..=0 {
        for dy in -1..=0 {
            for dx in -1..=0 {
                if label_at(data, cz + dz, cy + dy, cx + dx) != first {
                    return true;
                }
            }
        }
    }
    false
}

/// Local vertex numbers of one corner plane (`u32::MAX` where no vertex).
fn plane_ids(data: &ArrayView3<u32>, cz: i64) -> (Vec<u32>, Vec<[u32; 3]>) {
    let (_, ny, nx) = data.dim();
    let mut ids = vec![u32::MAX; (ny + 1) * (nx + 1)];
    let mut corners = Vec::new();
    for cy in 0..=ny {
        for cx in 0..=nx {
            if corner_used(data, cz, cy as i64, cx as i64) {
                ids[cy * (nx + 1) + cx] = corners.len() as u32;
                corners.push([cz as u32, cy as u32, cx as u32]);
            }
        }
    }
    (ids, corners)
}

/// Extracts every face between different labels (the outside padding included).
pub(crate) fn voxel_faces(labels: &LabelVolume) -> VoxelFaces {
    let data = labels.data.view();
    let (nz, ny, nx) = data.dim();
    let row = nx + 1;
    // Pass 1: vertices of every corner plane, in parallel, then global offsets.
    let planes: Vec<(Vec<u32>, Vec<[u32; 3]>)> = (0..=nz as i64)
        .into_par_iter()
        .map(|cz| plane_ids(&data, cz))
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
    // Pass 2: faces of voxel plane z (with their +1 neighbours), in parallel.
    let per_plane: Vec<Vec<Quad>> = (-1..nz as i64)
        .into_par_iter()
        .map(|z| {
            let mut quads = Vec::new();
            for y in -1..ny as i64 {
                for x in -1..nx as i64 {
                    let a = label_at(&data, z, y, x);
                    for axis in 0..3usize {
                        let d = [(axis == 0) as i64, (axis == 1) as i64, (axis == 2) as i64];
                        let b = label_at(&data, z + d[0], y + d[1], x + d[2]);
                        if a == b {
                            continue;
                        }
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
            quads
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
