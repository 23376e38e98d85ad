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

    unsafe extern "C++" {
        include!("cgal/bridge.h");

        fn cgal_check_triangle_soup(
            points: &[f64],
            triangles: &[u32],
            max_reported: u64,
        ) -> Result<SoupCheck>;
    }
}
