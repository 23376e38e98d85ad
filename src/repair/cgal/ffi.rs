//! The CGAL bridge. Private: the safe API is in `super`.
#![allow(unsafe_code)]

#[cxx::bridge(namespace = "tomomesh")]
pub(super) mod bridge {
    struct SoupCheck {
        /// Pairs of intersecting triangle indices, flattened, at most `max_reported`.
        intersecting_pairs: Vec<u32>,
        intersecting_count: u64,
        degenerate: Vec<u32>,
    }

    struct RemeshedPatch {
        /// Flattened coordinates of the remeshed patch's vertices.
        points: Vec<f64>,
        triangles: Vec<u32>,
        /// Per vertex: the input vertex it still is (kept in place), or -1 for a
        /// new or moved vertex.
        kept: Vec<i64>,
    }

    unsafe extern "C++" {
        include!("cgal/bridge.h");

        fn cgal_check_triangle_soup(
            points: &[f64],
            triangles: &[u32],
            max_reported: u64,
        ) -> Result<SoupCheck>;

        fn cgal_remesh_patch(
            points: &[f64],
            triangles: &[u32],
            constrained: &[u8],
            target_edge_length: f64,
            iterations: u32,
        ) -> Result<RemeshedPatch>;
    }
}
