//! Interface distances: each mesh's interfaces sampled at the grid step and measured
//! to the other's triangles.

use super::*;
use crate::shared::buckets::BucketGrid;
use crate::shared::triangle_search::TriangleSearch;

/// Interface triangles of a mesh: faces between tets of different particles
/// (the matrix counts as one), as point triples.
pub(super) fn interfaces(
    mesh: &TetMesh,
    particles: &Particles,
    faces: &FaceSides,
) -> Vec<[[f64; 3]; 3]> {
    let mut out: Vec<([u32; 3], [[f64; 3]; 3])> = faces
        .iter()
        .filter(|(_, &(a, b))| {
            b != u32::MAX && particles.of_tet[a as usize] != particles.of_tet[b as usize]
        })
        .map(|(f, _)| (*f, f.map(|v| mesh.points[v as usize])))
        .collect();
    out.sort_unstable_by_key(|(f, _)| *f);
    out.into_iter().map(|(_, t)| t).collect()
}

/// Interface triangles searched for the closest point (see [`TriangleSearch`]),
/// in buckets of about `cell` mm (at most 256 along an axis).
pub(super) fn triangle_search(triangles: &[[[f64; 3]; 3]], cell: f64) -> TriangleSearch {
    let points: Vec<[f64; 3]> = triangles.iter().flatten().copied().collect();
    TriangleSearch::new(triangles.to_vec(), BucketGrid::over(&points, cell, 256))
}

/// Points on each triangle at spacing at most `spacing` (a barycentric lattice),
/// each with its share of the triangle's area.
pub(super) fn samples(triangles: &[[[f64; 3]; 3]], spacing: f64) -> Vec<([f64; 3], f64)> {
    let mut out = Vec::new();
    for t in triangles {
        let edge = |i: usize, j: usize| {
            let d = sub(t[i], t[j]);
            dot(d, d).sqrt()
        };
        let longest = edge(0, 1).max(edge(1, 2)).max(edge(2, 0));
        let n = ((longest / spacing).ceil() as usize).clamp(1, 64);
        let area = 0.5 * {
            let c = cross(sub(t[1], t[0]), sub(t[2], t[0]));
            dot(c, c).sqrt()
        };
        let count = (n + 1) * (n + 2) / 2;
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let w = 1.0 - u - v;
                let p = [0, 1, 2].map(|k| w * t[0][k] + u * t[1][k] + v * t[2][k]);
                out.push((p, area / count as f64));
            }
        }
    }
    out
}

/// Max and area-weighted mean distance from samples of `from` to `to`.
pub(super) fn directed(from: &[([f64; 3], f64)], to: &TriangleSearch) -> (f64, f64) {
    let d: Option<Vec<f64>> = from
        .par_iter()
        .map(|(p, _)| to.closest(*p).map(|c| c.distance))
        .collect();
    let d = match d {
        Some(d) if !d.is_empty() => d,
        _ => return (0.0, 0.0),
    };
    let max = d.iter().copied().fold(0.0, f64::max);
    let weight: f64 = from.iter().map(|s| s.1).sum();
    let mean =
        d.iter().zip(from).map(|(d, s)| d * s.1).sum::<f64>() / weight.max(f64::MIN_POSITIVE);
    (max, mean)
}

/// The distances between the two meshes' interfaces, sampled at `step`.
pub(super) fn interface_distance(
    (a, pa, faces_a): (&TetMesh, &Particles, &FaceSides),
    (b, pb, faces_b): (&TetMesh, &Particles, &FaceSides),
    step: f64,
) -> InterfaceDistance {
    let tri_a = interfaces(a, pa, faces_a);
    let tri_b = interfaces(b, pb, faces_b);
    // Samples at the grid step: the Hausdorff distance is then exact to ~step / 2.
    let spacing = step;
    let (samples_a, samples_b) = (samples(&tri_a, spacing), samples(&tri_b, spacing));
    let (grid_tri_a, grid_tri_b) = (
        triangle_search(&tri_a, step * 2.0),
        triangle_search(&tri_b, step * 2.0),
    );
    let (ab_max, ab_mean) = directed(&samples_a, &grid_tri_b);
    let (ba_max, ba_mean) = directed(&samples_b, &grid_tri_a);
    InterfaceDistance {
        hausdorff_mm: ab_max.max(ba_max),
        mean_mm: 0.5 * (ab_mean + ba_mean),
        a_to_b_max_mm: ab_max,
        b_to_a_max_mm: ba_max,
        a_to_b_mean_mm: ab_mean,
        b_to_a_mean_mm: ba_mean,
        samples_a: samples_a.len(),
        samples_b: samples_b.len(),
    }
}
