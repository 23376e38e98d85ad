//! The topology of a region's boundary given as triangles: its bodies, whether it
//! is a closed 2-manifold and its genus. The surface stage reports it per particle
//! of the complex, the mesh stage per region of the tets.

use std::collections::HashMap;

use serde::Serialize;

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
        let step = if next[0] == previous {
            next[1]
        } else {
            next[0]
        };
        (previous, current) = (current, step);
        steps += 1;
        if steps > degree.len() {
            return false;
        }
    }
    steps == degree.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The boundary of a set of unit voxels as triangles, two per exposed face
    /// (corners numbered on a grid of side `n + 1`).
    fn voxel_boundary(voxels: &[[u32; 3]], n: u32) -> Vec<[u32; 3]> {
        let id = |p: [u32; 3]| (p[0] * (n + 1) + p[1]) * (n + 1) + p[2];
        let filled = |p: [i64; 3]| {
            voxels
                .iter()
                .any(|v| (0..3).all(|k| i64::from(v[k]) == p[k]))
        };
        let mut triangles = Vec::new();
        for v in voxels {
            for axis in 0..3 {
                for side in [0u32, 1] {
                    let mut across = v.map(i64::from);
                    across[axis] += if side == 1 { 1 } else { -1 };
                    if filled(across) {
                        continue;
                    }
                    let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
                    let corner = |du: u32, dw: u32| {
                        let mut c = *v;
                        c[axis] += side;
                        c[u] += du;
                        c[w] += dw;
                        id(c)
                    };
                    let q = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                    triangles.push([q[0], q[1], q[2]]);
                    triangles.push([q[0], q[2], q[3]]);
                }
            }
        }
        triangles
    }

    #[test]
    fn a_cube_is_one_body_of_genus_zero() {
        let t = body_topology(&voxel_boundary(&[[0, 0, 0], [1, 0, 0]], 3));
        assert_eq!(
            t,
            BodyTopology {
                bodies: 1,
                non_manifold_edges: 0,
                non_manifold_vertices: 0,
                genus: Some(0)
            }
        );
    }

    #[test]
    fn a_ring_of_voxels_has_genus_one() {
        let ring: Vec<[u32; 3]> = (0..3)
            .flat_map(|x| (0..3).map(move |y| [x, y, 0]))
            .filter(|&v| v != [1, 1, 0])
            .collect();
        let t = body_topology(&voxel_boundary(&ring, 4));
        assert_eq!((t.bodies, t.genus), (1, Some(1)));
    }

    #[test]
    fn voxels_touching_along_an_edge_or_at_a_corner_are_not_a_manifold() {
        let edge = body_topology(&voxel_boundary(&[[0, 0, 0], [1, 1, 0]], 3));
        assert_eq!((edge.non_manifold_edges, edge.genus), (1, None));
        assert_eq!(edge.non_manifold_vertices, 2);
        let corner = body_topology(&voxel_boundary(&[[0, 0, 0], [1, 1, 1]], 3));
        assert_eq!(corner.non_manifold_edges, 0);
        assert_eq!((corner.non_manifold_vertices, corner.genus), (1, None));
    }

    #[test]
    fn apart_voxels_are_two_bodies() {
        let t = body_topology(&voxel_boundary(&[[0, 0, 0], [2, 0, 0]], 3));
        assert_eq!((t.bodies, t.genus), (2, Some(0)));
    }
}
