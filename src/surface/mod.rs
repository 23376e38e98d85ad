//! Multi-label surface extraction: from a label volume to one conforming complex.
//!
//! This first extractor emits the voxel faces between different labels ("cuberille"):
//! every interface exists exactly once and is shared by its two regions, surfaces
//! meet only along shared grid edges and vertices, so the complex is closed and free
//! of intersections by construction, and each region's enclosed volume equals its
//! voxel volume exactly. Non-manifold edges (diagonal voxel contacts) are allowed in a
//! TetGen PLC. Smoothing and remeshing will build on this complex.

use std::collections::HashMap;

use crate::labelling::{components_by, Connectivity};
use crate::model::{
    FaceTag, LabelVolume, SurfaceComplex, SurfaceTriangle, MATRIX_LABEL, OUTSIDE_LABEL,
};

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

/// Extracts the voxel-face surface complex of `labels`, with one seed point per
/// 6-connected component of every label (TetGen floods regions from seeds).
pub fn extract_voxel_faces(labels: &LabelVolume) -> SurfaceComplex {
    let (nz, ny, nx) = labels.data.dim();
    let grid = labels.grid;
    let at = |z: i64, y: i64, x: i64| -> u32 {
        if z < 0 || y < 0 || x < 0 || z >= nz as i64 || y >= ny as i64 || x >= nx as i64 {
            OUTSIDE_LABEL
        } else {
            labels.data[[z as usize, y as usize, x as usize]]
        }
    };
    let mut complex = SurfaceComplex::default();
    let mut corner_index: HashMap<[u32; 3], u32> = HashMap::new();
    let mut corner = |c: [u32; 3], complex: &mut SurfaceComplex| -> u32 {
        *corner_index.entry(c).or_insert_with(|| {
            complex.vertices.push(grid.world_f([
                c[0] as f64 - 0.5,
                c[1] as f64 - 0.5,
                c[2] as f64 - 0.5,
            ]));
            complex.vertices.len() as u32 - 1
        })
    };
    // Faces between voxel v and its neighbour at +1 along each axis, including the
    // outside padding at index -1.
    for z in -1..nz as i64 {
        for y in -1..ny as i64 {
            for x in -1..nx as i64 {
                let a = at(z, y, x);
                for axis in 0..3 {
                    let d = [(axis == 0) as i64, (axis == 1) as i64, (axis == 2) as i64];
                    let b = at(z + d[0], y + d[1], x + d[2]);
                    if a == b {
                        continue;
                    }
                    // Voxel v spans grid corners v..v+1 (corner k sits at index k - 0.5),
                    // so this face starts at corner v + d and spans the other two axes.
                    let c0 = [(z + d[0]) as u32, (y + d[1]) as u32, (x + d[2]) as u32];
                    // Index directions (u, w) whose world cross product is +axis.
                    let (u, w) = match axis {
                        0 => ([0, 0, 1], [0, 1, 0]),
                        1 => ([1, 0, 0], [0, 0, 1]),
                        _ => ([0, 1, 0], [1, 0, 0]),
                    };
                    let add = |c: [u32; 3], e: [u32; 3]| [c[0] + e[0], c[1] + e[1], c[2] + e[2]];
                    let quad = [c0, add(c0, u), add(add(c0, u), w), add(c0, w)];
                    // In this order the quad's normal points along +axis.
                    let (inside, outside) = if b == OUTSIDE_LABEL || (a != OUTSIDE_LABEL && a > b) {
                        (a, b)
                    } else {
                        (b, a)
                    };
                    let normal_positive = inside == a;
                    let tag = face_tag(inside, outside, axis, normal_positive);
                    let ids = quad.map(|c| corner(c, &mut complex));
                    let tris = if normal_positive {
                        [[ids[0], ids[1], ids[2]], [ids[0], ids[2], ids[3]]]
                    } else {
                        [[ids[0], ids[2], ids[1]], [ids[0], ids[3], ids[2]]]
                    };
                    for vertices in tris {
                        complex.triangles.push(SurfaceTriangle {
                            vertices,
                            inside,
                            outside,
                            tag,
                        });
                    }
                }
            }
        }
    }
    complex.region_seeds = region_seeds(labels);
    complex
}

/// One voxel centre per 6-connected component of every label except the outside.
fn region_seeds(labels: &LabelVolume) -> Vec<(u32, [f64; 3])> {
    let comps = components_by(
        &labels.data,
        Connectivity::Six,
        |l| l != OUTSIDE_LABEL,
        |a, b| a == b,
    );
    let mut seen = vec![false; comps.count as usize + 1];
    let mut seeds = Vec::new();
    for ((z, y, x), &c) in comps.ids.indexed_iter() {
        if c != 0 && !seen[c as usize] {
            seen[c as usize] = true;
            seeds.push((labels.data[[z, y, x]], labels.grid.world([z, y, x])));
        }
    }
    seeds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::mesh_math::{cross, dot};
    use crate::model::Grid;
    use ndarray::Array3;

    /// Volume enclosed by the triangles oriented outward from `label`.
    fn enclosed_volume(c: &SurfaceComplex, label: u32) -> f64 {
        c.triangles
            .iter()
            .map(|t| {
                let [a, b, d] = t.vertices.map(|v| c.vertices[v as usize]);
                let v = dot(a, cross(b, d)) / 6.0;
                if t.inside == label {
                    v
                } else if t.outside == label {
                    -v
                } else {
                    0.0
                }
            })
            .sum()
    }

    #[test]
    fn every_region_encloses_its_voxel_volume_with_outward_normals() {
        let mut data = Array3::from_elem((6, 5, 7), 1u32);
        data[[0, 0, 0]] = 0;
        data[[2, 2, 2]] = 2;
        data[[2, 2, 3]] = 2;
        data[[3, 3, 3]] = 3; // diagonal to particle 2
        data[[3, 2, 3]] = 4; // touches 2 and 3
        data[[5, 4, 6]] = 5; // cut by the volume's corner
        let grid = Grid {
            shape: [6, 5, 7],
            spacing: [0.5, 0.7, 1.1],
            origin: [1.0, -2.0, 3.0],
        };
        let labels = LabelVolume::new(grid, data.clone());
        let c = extract_voxel_faces(&labels);
        for label in 1..=5u32 {
            let voxels = data.iter().filter(|&&l| l == label).count() as f64;
            let v = enclosed_volume(&c, label);
            assert!(
                (v - voxels * grid.voxel_volume()).abs() < 1e-9,
                "label {label}: {v}"
            );
        }
        let tags: std::collections::BTreeSet<_> = c.triangles.iter().map(|t| t.tag).collect();
        for expected in [
            FaceTag::Top,
            FaceTag::Bottom,
            FaceTag::Lateral,
            FaceTag::Interface(2),
            FaceTag::Contact(2, 4),
            FaceTag::Contact(3, 4),
            FaceTag::Cut(5),
        ] {
            assert!(tags.contains(&expected), "{expected:?} missing");
        }
        assert!(
            !tags.contains(&FaceTag::Contact(2, 3)),
            "diagonal voxels share no face"
        );
        // One seed per component: matrix, particles 2..5.
        assert_eq!(c.region_seeds.len(), 5);
    }
}
