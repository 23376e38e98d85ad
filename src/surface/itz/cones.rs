//! The matrix's faces at each vertex, grouped into cones: the pieces of matrix
//! that meet at the vertex. Where a particle touches the sample surface or another
//! particle's matrix only along an edge or at a vertex, the matrix is there in two
//! or more pieces, and each needs an offset of its own.

use std::collections::HashMap;

use super::scaled;
use crate::error::{Error, Result};
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{SurfaceComplex, MATRIX_LABEL};
use crate::shared::components::UnionFind;

/// A face and one of its edges (or corners): `(t, k)`.
type Slot = (usize, usize);

/// No cone: a corner of a face that does not bound the matrix.
pub(super) const NO_CONE: u32 = u32::MAX;

/// Cones of matrix faces, by face corner.
pub(super) struct Cones {
    /// Per face corner (`3 t + k`): the cone it is in, or [`NO_CONE`].
    pub corner_cone: Vec<u32>,
    /// Per face edge (`3 t + k`, from corner `k` to `k + 1`) of a matrix face: the
    /// matrix face across that edge within the same piece of matrix.
    pub across: Vec<u32>,
    pub count: usize,
}

/// Groups the corners of the matrix faces (those with the matrix on one side)
/// into cones: two faces on an edge that bound the same piece of matrix there are
/// in the same cones at both its ends.
pub(super) fn matrix_cones(complex: &SurfaceComplex) -> Result<Cones> {
    let bounds_matrix = |t: usize| {
        complex.triangles[t].inside == MATRIX_LABEL || complex.triangles[t].outside == MATRIX_LABEL
    };
    let mut on_edge: HashMap<(u32, u32), Vec<(usize, usize)>> = HashMap::new();
    for (t, tri) in complex.triangles.iter().enumerate() {
        if !bounds_matrix(t) {
            continue;
        }
        for k in 0..3 {
            let (a, b) = (tri.vertices[k], tri.vertices[(k + 1) % 3]);
            on_edge
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((t, k));
        }
    }
    let n = complex.triangles.len();
    let mut corners = UnionFind::new(3 * n);
    let mut across = vec![u32::MAX; 3 * n];
    let mut edges: Vec<_> = on_edge.into_iter().collect();
    edges.sort_unstable_by_key(|e| e.0);
    for ((a, b), faces) in edges {
        for (f, g) in pairs_around(complex, a, b, &faces)? {
            across[3 * f.0 + f.1] = g.0 as u32;
            across[3 * g.0 + g.1] = f.0 as u32;
            for v in [a, b] {
                corners.union(corner_of(complex, f.0, v), corner_of(complex, g.0, v));
            }
        }
    }
    join_around_touches(complex, &bounds_matrix, &mut corners);
    let mut corner_cone = vec![NO_CONE; 3 * n];
    let mut cone_of_root: HashMap<usize, u32> = HashMap::new();
    for t in (0..n).filter(|&t| bounds_matrix(t)) {
        for k in 0..3 {
            let root = corners.find(3 * t + k);
            let next = cone_of_root.len() as u32;
            corner_cone[3 * t + k] = *cone_of_root.entry(root).or_insert(next);
        }
    }
    Ok(Cones {
        corner_cone,
        across,
        count: cone_of_root.len(),
    })
}

/// Joins the cones at a vertex where bodies touch at that vertex only (two
/// particles, or a particle and the sample surface, meeting at a point): there
/// the faces at the vertex fall into pieces that share no edge, and the matrix
/// around each piece is one and the same. Such a piece has one cone of matrix
/// around it; the cones of all such pieces at the vertex are joined.
fn join_around_touches(
    complex: &SurfaceComplex,
    bounds_matrix: &impl Fn(usize) -> bool,
    corners: &mut UnionFind,
) {
    let mut at_vertex: Vec<Vec<usize>> = vec![Vec::new(); complex.vertices.len()];
    for (t, tri) in complex.triangles.iter().enumerate() {
        for &v in &tri.vertices {
            at_vertex[v as usize].push(t);
        }
    }
    for (v, faces) in at_vertex.iter().enumerate() {
        if faces.len() < 2 {
            continue;
        }
        let v = v as u32;
        // Pieces of the faces at v: joined where two share an edge from v.
        let mut pieces = UnionFind::new(faces.len());
        let mut by_other: HashMap<u32, usize> = HashMap::new();
        for (i, &t) in faces.iter().enumerate() {
            for &x in complex.triangles[t].vertices.iter().filter(|&&x| x != v) {
                match by_other.get(&x) {
                    Some(&j) => pieces.union(i, j),
                    None => {
                        by_other.insert(x, i);
                    }
                }
            }
        }
        let mut cones_of_piece: HashMap<usize, Vec<usize>> = HashMap::new();
        for (i, &t) in faces.iter().enumerate() {
            if bounds_matrix(t) {
                let cone = corners.find(corner_of(complex, t, v));
                let list = cones_of_piece.entry(pieces.find(i)).or_default();
                if !list.contains(&cone) {
                    list.push(cone);
                }
            }
        }
        if cones_of_piece.len() < 2 {
            continue;
        }
        let mut lone: Vec<usize> = cones_of_piece
            .values()
            .filter(|cones| cones.len() == 1)
            .map(|cones| cones[0])
            .collect();
        lone.sort_unstable();
        for pair in lone.windows(2) {
            corners.union(pair[0], pair[1]);
        }
    }
}

/// The corner index (`3 t + k`) of vertex `v` in face `t`.
fn corner_of(complex: &SurfaceComplex, t: usize, v: u32) -> usize {
    let k = complex.triangles[t]
        .vertices
        .iter()
        .position(|&x| x == v)
        .expect("the vertex is a corner of the face");
    3 * t + k
}

/// The matrix faces on edge `(a, b)` paired across each piece of matrix around the
/// edge: two faces pair at once; more (the matrix pinched along the edge) are
/// sorted by angle about the edge and each is paired with its neighbour on its
/// matrix side. Where the sides do not alternate around the edge (faces almost on
/// top of each other, in a thin wedge of matrix between touching grains), the
/// matrix around the edge is taken as one piece: its vertices' offsets then see all
/// those faces, and are thinned or given up where they cross something.
fn pairs_around(
    complex: &SurfaceComplex,
    a: u32,
    b: u32,
    faces: &[Slot],
) -> Result<Vec<(Slot, Slot)>> {
    if faces.len() == 2 {
        return Ok(vec![(faces[0], faces[1])]);
    }
    let at = |v: u32| complex.vertices[v as usize];
    let inconsistent = || {
        let p = at(a);
        Error::internal(format!(
            "the matrix around the edge at ({:.3}, {:.3}, {:.3}) mm has {} faces that do not pair up",
            p[0],
            p[1],
            p[2],
            faces.len()
        ))
    };
    if faces.len() % 2 != 0 {
        return Err(inconsistent());
    }
    let axis = sub(at(b), at(a));
    let axis = scaled(axis, 1.0 / norm(axis));
    let x = perpendicular(axis);
    let y = cross(axis, x);
    // Per face: its angle about the edge, and whether the matrix is on the side
    // of increasing angle.
    let mut around: Vec<(f64, (usize, usize), bool)> = faces
        .iter()
        .map(|&(t, k)| {
            let tri = &complex.triangles[t];
            let c = tri.vertices[(k + 2) % 3];
            let u = sub(at(c), at(a));
            let u = sub(u, scaled(axis, dot(u, axis)));
            let angle = dot(u, y).atan2(dot(u, x));
            let [p, q, r] = tri.vertices.map(at);
            let normal = cross(sub(q, p), sub(r, p));
            let turning = cross(axis, u);
            let ccw_region = if dot(turning, normal) > 0.0 {
                tri.outside
            } else {
                tri.inside
            };
            (angle, (t, k), ccw_region == MATRIX_LABEL)
        })
        .collect();
    around.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.cmp(&q.1)));
    let m = around.len();
    let mut pairs = Vec::with_capacity(m / 2);
    for i in 0..m {
        let next = (i + 1) % m;
        match (around[i].2, around[next].2) {
            (true, false) => pairs.push((around[i].1, around[next].1)),
            (false, true) => {}
            _ => return Ok(faces.windows(2).map(|w| (w[0], w[1])).collect()),
        }
    }
    Ok(pairs)
}

/// A unit vector perpendicular to the unit vector `v`.
fn perpendicular(v: [f64; 3]) -> [f64; 3] {
    let other = if v[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let p = cross(v, other);
    scaled(p, 1.0 / norm(p))
}
