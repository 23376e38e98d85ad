//! Gmsh 2.2 ASCII output.

use std::io::Write;
use std::path::Path;

use crate::error::Result;
use crate::model::TetMesh;
use crate::shared::write_atomic;

/// Writes Gmsh 2.2 ASCII: `$PhysicalNames` with every region and face tag present,
/// tets (type 4) tagged by region id, triangles (type 2) tagged by face tag id; the
/// elementary tag equals the physical tag. Node ids are 1-based.
pub fn write_msh22(path: &Path, mesh: &TetMesh) -> Result<()> {
    let mut face_ids: Vec<u32> = mesh.face_tag.clone();
    face_ids.sort_unstable();
    face_ids.dedup();
    let mut region_ids: Vec<u32> = mesh.tet_region.clone();
    region_ids.sort_unstable();
    region_ids.dedup();
    write_atomic(path, |w| {
        writeln!(w, "$MeshFormat\n2.2 0 8\n$EndMeshFormat")?;
        writeln!(w, "$PhysicalNames\n{}", face_ids.len() + region_ids.len())?;
        for &id in &face_ids {
            let name = mesh
                .tags
                .face_name(id)
                .map_or_else(|| format!("face_{id}"), str::to_string);
            writeln!(w, "2 {id} \"{name}\"")?;
        }
        for &id in &region_ids {
            let name = mesh
                .tags
                .region_name(id)
                .map_or_else(|| format!("region_{id}"), str::to_string);
            writeln!(w, "3 {id} \"{name}\"")?;
        }
        writeln!(w, "$EndPhysicalNames")?;
        writeln!(w, "$Nodes\n{}", mesh.points.len())?;
        for (i, p) in mesh.points.iter().enumerate() {
            writeln!(w, "{} {:.17e} {:.17e} {:.17e}", i + 1, p[0], p[1], p[2])?;
        }
        writeln!(w, "$EndNodes")?;
        writeln!(w, "$Elements\n{}", mesh.faces.len() + mesh.tets.len())?;
        let mut id = 1usize;
        for (f, &tag) in mesh.faces.iter().zip(&mesh.face_tag) {
            writeln!(
                w,
                "{id} 2 2 {tag} {tag} {} {} {}",
                f[0] + 1,
                f[1] + 1,
                f[2] + 1
            )?;
            id += 1;
        }
        for (t, &region) in mesh.tets.iter().zip(&mesh.tet_region) {
            writeln!(
                w,
                "{id} 4 2 {region} {region} {} {} {} {}",
                t[0] + 1,
                t[1] + 1,
                t[2] + 1,
                t[3] + 1
            )?;
            id += 1;
        }
        writeln!(w, "$EndElements")
    })
}
