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

/// The topology of one region's boundary: how many connected bodies it has, its
/// genus when it is a closed 2-manifold, and where it is not one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct BodyTopology {
    /// Connected pieces of the boundary (one for a body without cavities).
    pub bodies: usize,
    /// Edges not shared by exactly two of its triangles.
    pub non_manifold_edges: usize,
    /// Vertices whose triangles do not form one disk around them.
    pub non_manifold_vertices: usize,
    /// Handles: (2 bodies - Euler characteristic) / 2, when the boundary is a
    /// closed 2-manifold.
    pub genus: Option<u32>,
}

/// [`BodyTopology`] of the boundary made of `triangles` (vertex indices).
pub fn body_topology(triangles: &[[u32; 3]]) -> BodyTopology {
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    // Per vertex, the edges of its link: the opposite side of each triangle at it.
    let mut links: HashMap<u32, Vec<(u32, u32)>> = HashMap::new();
    for &[a, b, c] in triangles {
        for (u, v, w) in [(a, b, c), (b, c, a), (c, a, b)] {
            *edges.entry((u.min(v), u.max(v))).or_default() += 1;
            links.entry(u).or_default().push((v, w));
        }
    }
    let non_manifold_edges = edges.values().filter(|&&n| n != 2).count();
    let non_manifold_vertices = links.values().filter(|link| !is_one_cycle(link)).count();
    // Bodies: vertices joined by the triangles' edges.
    let mut parent: HashMap<u32, u32> = links.keys().map(|&v| (v, v)).collect();
    fn root(parent: &mut HashMap<u32, u32>, mut v: u32) -> u32 {
        while parent[&v] != v {
            let up = parent[&parent[&v]];
            parent.insert(v, up);
            v = up;
        }
        v
    }
    for &(u, v) in edges.keys() {
        let (ru, rv) = (root(&mut parent, u), root(&mut parent, v));
        if ru != rv {
            parent.insert(ru.max(rv), ru.min(rv));
        }
    }
    let vertices: Vec<u32> = parent.keys().copied().collect();
    let bodies = vertices
        .into_iter()
        .filter(|&v| root(&mut parent, v) == v)
        .count();
    let euler = links.len() as i64 - edges.len() as i64 + triangles.len() as i64;
    let closed_manifold = non_manifold_edges == 0 && non_manifold_vertices == 0;
    let genus = (closed_manifold && (2 * bodies as i64 - euler) >= 0)
        .then(|| ((2 * bodies as i64 - euler) / 2) as u32);
    BodyTopology {
        bodies,
        non_manifold_edges,
        non_manifold_vertices,
        genus,
    }
}

/// Whether the link edges around a vertex form one cycle: every neighbour on two of
/// them, all joined.
fn is_one_cycle(link: &[(u32, u32)]) -> bool {
    let mut degree: HashMap<u32, Vec<u32>> = HashMap::new();
    for &(a, b) in link {
        degree.entry(a).or_default().push(b);
        degree.entry(b).or_default().push(a);
    }
    if degree.values().any(|n| n.len() != 2) {
        return false;
    }
    let Some(&start) = degree.keys().min() else {
        return false;
    };
    let (mut previous, mut current, mut steps) = (start, degree[&start][0], 1);
    while current != start {
        let next = &degree[&current];
        let step = if next[0] == previous { next[1] } else { next[0] };
        (previous, current) = (current, step);
        steps += 1;
        if steps > degree.len() {
            return false;
        }
    }
    steps == degree.len()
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
