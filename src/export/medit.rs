//! MEDIT `.mesh` output (INRIA's format, read by MMG, CGAL, meshio and FreeFEM).

use std::io::Write;
use std::path::Path;

use crate::error::Result;
use crate::model::TetMesh;
use crate::shared::write_atomic;

/// Writes MEDIT `.mesh`, double precision (`MeshVersionFormatted 2`): vertices
/// (reference 0), the boundary and interface triangles with their face group's id
/// as reference (`top` for every face on the top plane), the tets with their region id. The format has no names: the JSON
/// summary or any other output gives the table.
pub fn write_medit(path: &Path, mesh: &TetMesh) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(w, "MeshVersionFormatted 2\n\nDimension 3\n")?;
        writeln!(w, "Vertices\n{}", mesh.points.len())?;
        for p in &mesh.points {
            writeln!(w, "{:.17e} {:.17e} {:.17e} 0", p[0], p[1], p[2])?;
        }
        writeln!(w, "\nTriangles\n{}", mesh.faces.len())?;
        for (f, &tag) in mesh.faces.iter().zip(&mesh.face_tag) {
            let group = mesh.tags.group_of(tag);
            writeln!(w, "{} {} {} {group}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        writeln!(w, "\nTetrahedra\n{}", mesh.tets.len())?;
        for (t, region) in mesh.tets.iter().zip(&mesh.tet_region) {
            writeln!(
                w,
                "{} {} {} {} {region}",
                t[0] + 1,
                t[1] + 1,
                t[2] + 1,
                t[3] + 1
            )?;
        }
        writeln!(w, "\nEnd")
    })
}
