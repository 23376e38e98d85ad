//! Safe wrapper over the CGAL checks.

mod ffi;

use crate::error::{Error, Result};

/// What CGAL found wrong with a triangle soup.
#[derive(Debug, Clone, Default)]
pub struct IntersectionReport {
    /// Intersecting triangle pairs (indices, smaller first, sorted), at most the
    /// number asked for.
    pub pairs: Vec<(u32, u32)>,
    /// All intersecting pairs, including those not listed.
    pub count: u64,
    /// Triangles whose three corners are collinear.
    pub degenerate: Vec<u32>,
}

/// Finds degenerate triangles and pairs of triangles that meet anywhere other than
/// at the vertices and edges they share by index. Works on non-manifold soups.
///
/// Large soups are checked in parallel: triangles go to z slabs by their z range
/// (a pair that intersects overlaps in z, so some slab holds both), each slab is
/// one CGAL call, and pairs found in two slabs are counted once.
pub fn check_triangle_soup(
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    max_reported: usize,
) -> Result<IntersectionReport> {
    use rayon::prelude::*;
    let flat_points: Vec<f64> = points.iter().flatten().copied().collect();
    let slabs = if triangles.len() < 100_000 {
        1
    } else {
        2 * rayon::current_num_threads()
    };
    let z_range = |t: &[u32; 3]| {
        let z = t.map(|v| points[v as usize][2]);
        (z[0].min(z[1]).min(z[2]), z[0].max(z[1]).max(z[2]))
    };
    // Slab bounds at quantiles of the triangles' lowest z, so slabs hold similar counts.
    let mut lows: Vec<f64> = triangles.iter().map(|t| z_range(t).0).collect();
    lows.sort_unstable_by(f64::total_cmp);
    let bounds: Vec<f64> = (1..slabs).map(|k| lows[k * lows.len() / slabs]).collect();
    let members: Vec<Vec<u32>> = (0..slabs)
        .into_par_iter()
        .map(|k| {
            let lo = if k == 0 {
                f64::NEG_INFINITY
            } else {
                bounds[k - 1]
            };
            let hi = if k + 1 == slabs {
                f64::INFINITY
            } else {
                bounds[k]
            };
            (0..triangles.len() as u32)
                .filter(|&t| {
                    let (a, b) = z_range(&triangles[t as usize]);
                    b >= lo && a <= hi
                })
                .collect()
        })
        .collect();
    // Per slab: intersecting pairs and degenerate triangles, in global indices.
    type SlabFindings = (Vec<(u32, u32)>, Vec<u32>);
    let results: Vec<Result<SlabFindings>> = members
        .par_iter()
        .map(|ids| {
            let flat_tris: Vec<u32> = ids.iter().flat_map(|&t| triangles[t as usize]).collect();
            let out = ffi::bridge::cgal_check_triangle_soup(&flat_points, &flat_tris, u64::MAX)
                .map_err(|e| Error::Backend {
                    backend: "CGAL",
                    reason: e.what().to_string(),
                    details: String::new(),
                })?;
            let global = |local: u32| ids[local as usize];
            let pairs = out
                .intersecting_pairs
                .chunks_exact(2)
                .map(|p| {
                    let (a, b) = (global(p[0]), global(p[1]));
                    (a.min(b), a.max(b))
                })
                .collect();
            Ok((pairs, out.degenerate.into_iter().map(global).collect()))
        })
        .collect();
    let mut pairs = Vec::new();
    let mut degenerate = Vec::new();
    for r in results {
        let (p, d) = r?;
        pairs.extend(p);
        degenerate.extend(d);
    }
    pairs.sort_unstable();
    pairs.dedup();
    degenerate.sort_unstable();
    degenerate.dedup();
    let count = pairs.len() as u64;
    pairs.truncate(max_reported);
    Ok(IntersectionReport {
        pairs,
        count,
        degenerate,
    })
}

/// Points, triangles and the kept input vertex of each point.
pub type RemeshedPatchParts = (Vec<[f64; 3]>, Vec<[u32; 3]>, Vec<Option<u32>>);

/// Every triangle that is degenerate or intersects another one: what the surface
/// stage must back off.
pub fn offending_triangles(points: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u32>> {
    let report = check_triangle_soup(points, triangles, usize::MAX)?;
    let mut offending = report.degenerate;
    offending.extend(report.pairs.iter().flat_map(|&(a, b)| [a, b]));
    offending.sort_unstable();
    offending.dedup();
    Ok(offending)
}

/// CGAL isotropic remeshing of one consistently oriented patch to a target edge
/// length. Border edges and `constrained` vertices are neither moved, split nor
/// collapsed; every border edge must be shorter than 4/3 of the target. Returns the
/// vertex positions, the triangles, and per vertex the input vertex it still is
/// (same position) or `None` for a new or moved vertex.
pub fn remesh_patch(
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    constrained: &[bool],
    target_edge_length: f64,
    iterations: u32,
) -> Result<RemeshedPatchParts> {
    let flat_points: Vec<f64> = points.iter().flatten().copied().collect();
    let flat_tris: Vec<u32> = triangles.iter().flatten().copied().collect();
    let flags: Vec<u8> = constrained.iter().map(|&c| u8::from(c)).collect();
    let out = ffi::bridge::cgal_remesh_patch(
        &flat_points,
        &flat_tris,
        &flags,
        target_edge_length,
        iterations,
    )
    .map_err(|e| Error::Backend {
        backend: "CGAL",
        reason: e.what().to_string(),
        details: String::new(),
    })?;
    Ok((
        out.points
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect(),
        out.triangles
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
        out.kept.iter().map(|&k| u32::try_from(k).ok()).collect(),
    ))
}
