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
}
