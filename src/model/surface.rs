//! The surface complex: every boundary and interface once, with the labels on both
//! sides and a tag.

use super::FaceTag;

/// One triangle of a surface complex. Its normal (right-hand rule) points from
/// `inside` to `outside`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceTriangle {
    pub vertices: [u32; 3],
    pub inside: u32,
    pub outside: u32,
    pub tag: FaceTag,
}

/// All boundary and interface surfaces of a labelled sample, each interface once.
#[derive(Debug, Clone, Default)]
pub struct SurfaceComplex {
    /// World coordinates `(x, y, z)` in mm.
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<SurfaceTriangle>,
    /// For every region label, one point strictly inside it (world coordinates).
    pub region_seeds: Vec<(u32, [f64; 3])>,
    /// Junction curves (where three or more regions, or two boundary parts, meet)
    /// as polylines of vertex ids; a closed curve repeats its first vertex.
    pub junctions: Vec<Vec<u32>>,
    /// Labels from this one on are pores, not particles (None: no pores).
    pub first_pore_label: Option<u32>,
    /// The interfacial transition zone, when one was asked for: a region the volume
    /// mesher leaves empty and the mesh stage fills with its prisms.
    pub itz: Option<ItzShell>,
}

/// A layer of given thickness around every particle on the matrix side, between
/// each particle/matrix triangle (`Interface(l)`, now particle/ITZ) and its offset
/// (`ItzMortar(l)`, ITZ/matrix), which share their vertex order.
#[derive(Debug, Clone, Default)]
pub struct ItzShell {
    /// The region label of the layer (after every particle and pore label).
    pub label: u32,
    /// Per interface triangle: its three vertices on the particle, then their
    /// offsets into the matrix in the same order.
    pub prisms: Vec<[u32; 6]>,
    /// A point inside every prism, for the volume mesher to leave the layer
    /// empty (TetGen's holes).
    pub holes: Vec<[f64; 3]>,
}

impl ItzShell {
    /// The three tets of a prism (`[a, b, c]` and its offsets `[d, e, f]`, `d`
    /// over `a`) as positions in `prism`, each quad side cut along the diagonal
    /// from its smallest vertex index, so that two prisms or a prism and a face
    /// sharing a quad cut it the same way (Dompierre et al., 1999). Orientation
    /// is not fixed.
    pub fn prism_split(prism: [u32; 6]) -> [[usize; 4]; 3] {
        let lowest = (0..6).min_by_key(|&k| (prism[k], k)).expect("six corners");
        // Renumber so that the lowest corner is 0: rotate the triangles, and swap
        // them where the lowest corner is an offset.
        let (r, flip) = (lowest % 3, lowest >= 3);
        let v: [usize; 6] = std::array::from_fn(|k| {
            let (tri, i) = (k / 3, (k % 3 + r) % 3);
            let tri = if flip { 1 - tri } else { tri };
            3 * tri + i
        });
        let id = |k: usize| prism[v[k]];
        if id(1).min(id(5)) < id(2).min(id(4)) {
            [
                [v[0], v[1], v[2], v[5]],
                [v[0], v[1], v[5], v[4]],
                [v[0], v[4], v[5], v[3]],
            ]
        } else {
            [
                [v[0], v[1], v[2], v[4]],
                [v[0], v[4], v[2], v[5]],
                [v[0], v[4], v[5], v[3]],
            ]
        }
    }

    /// The tets of a prism (see [`ItzShell::prism_split`]) that are tets: where
    /// an offset is its vertex itself (the layer thinned to nothing there), the
    /// prism is a pyramid or a tet and the tets that repeat a vertex go.
    pub fn prism_tets(prism: [u32; 6]) -> impl Iterator<Item = [u32; 4]> {
        Self::prism_split(prism)
            .into_iter()
            .map(move |t| t.map(|k| prism[k]))
            .filter(|t| (0..4).all(|i| (i + 1..4).all(|j| t[i] != t[j])))
    }

    /// The two triangles of the quad `[a, b, c, d]` (in cyclic order), cut along
    /// the diagonal from its smallest vertex index as [`ItzShell::prism_tets`] cuts it.
    pub fn quad_triangles(q: [u32; 4]) -> [[u32; 3]; 2] {
        if q[0].min(q[2]) < q[1].min(q[3]) {
            [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
        } else {
            [[q[0], q[1], q[3]], [q[1], q[2], q[3]]]
        }
    }
}
