//! The ITZ's prisms put into the hole the volume mesher left for them (see
//! `surface::add_itz`): three tets each (fewer where it thinned to nothing), cut
//! as its faces on the walls are, so that the layer is conformal with the
//! particles, the matrix and itself.

use std::collections::HashSet;

use super::orient_positive;
use crate::error::{Error, Result};
use crate::model::{ItzShell, SurfaceComplex, TetMesh};

/// Adds the layer's tets (region `itz.label`) to `mesh`, and the complex's faces
/// the mesher left out (the layer's strips on the sample surface have no tet of
/// its on either side). Returns how many tets it added.
pub(super) fn fill_itz(
    mesh: &mut TetMesh,
    complex: &SurfaceComplex,
    itz: &ItzShell,
) -> Result<usize> {
    let n = complex.vertices.len();
    // The prisms name the complex's vertices: the mesher keeps them first and in
    // order (TetGen with -Y adds no point on a surface).
    if mesh.points.len() < n || mesh.points[..n] != complex.vertices[..] {
        return Err(Error::internal(
            "the volume mesher renumbered the surface vertices, so the ITZ's prisms cannot be put in",
        ));
    }
    let first = mesh.tets.len();
    for prism in &itz.prisms {
        for tet in ItzShell::prism_tets(*prism) {
            mesh.tets.push(tet);
            mesh.tet_region.push(itz.label);
        }
    }
    let key = |mut f: [u32; 3]| {
        f.sort_unstable();
        f
    };
    let present: HashSet<[u32; 3]> = mesh.faces.iter().map(|&f| key(f)).collect();
    for tri in &complex.triangles {
        if !present.contains(&key(tri.vertices)) {
            let id = mesh.tags.face_id(tri.tag).ok_or_else(|| {
                Error::internal(format!(
                    "the ITZ face tag {:?} is not in the mesh's table",
                    tri.tag
                ))
            })?;
            mesh.faces.push(tri.vertices);
            mesh.face_tag.push(id);
        }
    }
    orient_positive(mesh);
    Ok(mesh.tets.len() - first)
}
