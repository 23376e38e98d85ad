//! The surface complex (every boundary and interface once, with the labels on both
//! sides and a tag) and the interface the surface stage reaches its repair backend by.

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

/// One patch to remesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PatchInput {
    pub points: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Per point: it must stay where it is (the patch's border, junction curves).
    pub fixed: Vec<bool>,
}

/// A remeshed patch.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RemeshedPatch {
    pub points: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Per point: the input point it still is (same position), None for a new or
    /// moved one.
    pub source: Vec<Option<u32>>,
}

/// What the surface stage needs from a repair backend (CGAL's, in `repair`): exact
/// intersection checks of triangle soups and remeshing of patches with fixed borders.
/// An interface here so that the surface stage does not depend on the repair stage.
pub trait SurfaceRepair: Sync {
    /// Every triangle that is degenerate or intersects another one, sorted, once.
    fn offending_triangles(
        &self,
        points: &[[f64; 3]],
        triangles: &[[u32; 3]],
    ) -> crate::error::Result<Vec<u32>>;

    /// Remeshes each patch to `target_edge_length` (mm) with `iterations` rounds,
    /// its border edges and constrained points kept. Results in the order of `patches`.
    fn remesh_patches(
        &self,
        patches: &[PatchInput],
        target_edge_length: f64,
        iterations: u32,
    ) -> crate::error::Result<Vec<RemeshedPatch>>;
}
