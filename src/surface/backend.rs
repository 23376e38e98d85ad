//! What the surface stage asks of a geometry backend (CGAL's in [`super::cgal`]): exact
//! intersection checks of triangle soups and remeshing of patches with fixed borders.
//! A trait so that the voxel-face extraction, valid by construction, runs without one.

use crate::error::{Error, Result};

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

/// The exact geometry the surface stage does not do itself.
pub trait SurfaceBackend: Sync {
    /// Every triangle that is degenerate or intersects another one, sorted, once.
    fn offending_triangles(&self, points: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u32>>;

    /// Remeshes each patch to `target_edge_length` (mm) with `iterations` rounds,
    /// its border edges and constrained points kept. Results in the order of `patches`.
    fn remesh_patches(
        &self,
        patches: &[PatchInput],
        target_edge_length: f64,
        iterations: u32,
    ) -> Result<Vec<RemeshedPatch>>;
}

/// The voxel faces need no check: they are valid by construction. Nothing remeshes.
pub(super) struct Unchecked;

impl SurfaceBackend for Unchecked {
    fn offending_triangles(&self, _: &[[f64; 3]], _: &[[u32; 3]]) -> Result<Vec<u32>> {
        Ok(Vec::new())
    }

    fn remesh_patches(&self, _: &[PatchInput], _: f64, _: u32) -> Result<Vec<RemeshedPatch>> {
        Err(Error::internal(
            "remeshing asked of the voxel-face extraction",
        ))
    }
}
