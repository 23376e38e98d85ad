//! Checks of a surface complex: closed regions, degenerate and duplicated triangles,
//! and (through CGAL) intersecting pairs.

use std::collections::HashMap;

use serde::Serialize;

use super::cgal;
use crate::error::Result;
use crate::model::SurfaceComplex;

/// Structural and geometric checks of a surface complex.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ComplexCheck {
    pub triangles: usize,
    pub vertices: usize,
    /// Regions whose boundary has an edge without a matching opposite edge.
    pub open_regions: Vec<u32>,
    /// Triangles with repeated vertex indices or zero area.
    pub degenerate_triangles: usize,
    /// Pairs of triangles with the same three vertices.
    pub duplicated_triangles: usize,
    /// Pairs of triangles that intersect away from shared vertices and edges.
    pub self_intersections: u64,
    /// Up to ten intersecting pairs, for the error message.
    #[serde(skip)]
    pub intersecting_pairs: Vec<(u32, u32)>,
}

impl ComplexCheck {
    pub fn is_valid(&self) -> bool {
        self.open_regions.is_empty()
            && self.degenerate_triangles == 0
            && self.duplicated_triangles == 0
            && self.self_intersections == 0
    }
}

/// Checks that every region is closed (each boundary edge, oriented outward from the
/// region, is matched by the opposite edge: this holds for non-manifold boundaries
/// too), that no triangle is degenerate or duplicated, and, through CGAL, that no
/// two triangles intersect.
pub fn check_complex(complex: &SurfaceComplex) -> Result<ComplexCheck> {
    let mut check = check_topology(complex);
    let tris: Vec<[u32; 3]> = complex.triangles.iter().map(|t| t.vertices).collect();
    let report = cgal::check_triangle_soup(&complex.vertices, &tris, 10)?;
    check.degenerate_triangles = report.degenerate.len();
    check.self_intersections = report.count;
    check.intersecting_pairs = report.pairs;
    Ok(check)
}

/// The checks of [`check_complex`] that need no geometry: closed regions, no
/// duplicated triangles, no triangle repeating a vertex (counted as degenerate).
/// For a complex whose geometry the surface stage has just checked with CGAL.
pub fn check_topology(complex: &SurfaceComplex) -> ComplexCheck {
    let mut repeated = 0;
    let mut edge_balance: HashMap<(u32, u32, u32), i32> = HashMap::new();
    let mut seen: HashMap<[u32; 3], usize> = HashMap::new();
    let mut duplicated = 0;
    for tri in &complex.triangles {
        let v = tri.vertices;
        if v[0] == v[1] || v[1] == v[2] || v[0] == v[2] {
            repeated += 1;
            continue;
        }
        let mut key = v;
        key.sort_unstable();
        let count = seen.entry(key).or_insert(0);
        *count += 1;
        if *count > 1 {
            duplicated += 1;
        }
        for (label, sign) in [(tri.inside, 1), (tri.outside, -1)] {
            if label == crate::model::OUTSIDE_LABEL {
                continue;
            }
            for k in 0..3 {
                let (a, b) = (v[k], v[(k + 1) % 3]);
                let (key, s) = if a < b {
                    ((label, a, b), sign)
                } else {
                    ((label, b, a), -sign)
                };
                *edge_balance.entry(key).or_insert(0) += s;
            }
        }
    }
    let mut open_regions: Vec<u32> = edge_balance
        .iter()
        .filter(|(_, &balance)| balance != 0)
        .map(|(&(label, _, _), _)| label)
        .collect();
    open_regions.sort_unstable();
    open_regions.dedup();

    ComplexCheck {
        triangles: complex.triangles.len(),
        vertices: complex.vertices.len(),
        open_regions,
        degenerate_triangles: repeated,
        duplicated_triangles: duplicated,
        self_intersections: 0,
        intersecting_pairs: Vec::new(),
    }
}
