//! Safe wrapper over the CGAL checks.

mod ffi;

use crate::error::{Error, Result};

/// What CGAL found wrong with a triangle soup.
#[derive(Debug, Clone, Default)]
pub struct IntersectionReport {
    /// Intersecting triangle pairs (indices), at most the number asked for.
    pub pairs: Vec<(u32, u32)>,
    /// All intersecting pairs, including those not listed.
    pub count: u64,
    /// Triangles whose three corners are collinear.
    pub degenerate: Vec<u32>,
}

/// Finds degenerate triangles and pairs of triangles that meet anywhere other than
/// at the vertices and edges they share by index. Works on non-manifold soups.
pub fn check_triangle_soup(
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    max_reported: usize,
) -> Result<IntersectionReport> {
    let flat_points: Vec<f64> = points.iter().flatten().copied().collect();
    let flat_tris: Vec<u32> = triangles.iter().flatten().copied().collect();
    let out = ffi::bridge::cgal_check_triangle_soup(&flat_points, &flat_tris, max_reported as u64)
        .map_err(|e| Error::Backend {
            backend: "CGAL",
            reason: e.what().to_string(),
            details: String::new(),
        })?;
    Ok(IntersectionReport {
        pairs: out
            .intersecting_pairs
            .chunks_exact(2)
            .map(|p| (p[0], p[1]))
            .collect(),
        count: out.intersecting_count,
        degenerate: out.degenerate,
    })
}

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
