//! Gmsh 2.2 ASCII output.

use std::io::Write;
use std::path::Path;

use super::nodes::{ElementNodes, GMSH_TET10};
use crate::error::Result;
use crate::model::TetMesh;
use crate::shared::write_atomic;

/// How face groups are numbered as Gmsh physical groups: as the tag table's ids
/// (the default), or after the regions' ids, for readers that key physical names
/// by id alone whatever their dimension (Akantu), where `interface_2` (id 4) and
/// `particle_4` would be one name.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct GmshIds {
    /// Added to every face group's id.
    pub face_offset: u32,
}

impl GmshIds {
    pub(super) fn new(mesh: &TetMesh, unique: bool) -> GmshIds {
        let regions = mesh.tags.regions.iter().map(|r| r.0).max().unwrap_or(0);
        GmshIds {
            face_offset: if unique { regions } else { 0 },
        }
    }

    /// The first id after every region's and face group's, for the cohesive
    /// prisms' volume groups.
    fn cohesive_base(self, mesh: &TetMesh) -> u32 {
        let regions = mesh.tags.regions.iter().map(|r| r.0).max().unwrap_or(0);
        let faces = mesh.tags.faces.iter().map(|f| f.0).max().unwrap_or(0);
        if self.face_offset > 0 {
            regions + faces
        } else {
            regions
        }
    }
}

/// Gmsh element types of a triangle and a tet with `nodes`' order, and the
/// position in our node list of each node Gmsh lists.
pub(super) fn gmsh_types(nodes: &ElementNodes) -> (i32, i32, &'static [usize]) {
    if nodes.quadratic() {
        (9, 11, &GMSH_TET10)
    } else {
        (2, 4, &GMSH_TET10[..4])
    }
}

/// Writes Gmsh 2.2 ASCII: `$PhysicalNames` with every region and face group present,
/// tets (type 4, or 11 with 10 nodes) tagged by region id, triangles (type 2, or 9)
/// by their group (`top` for every face on the top plane, see
/// [`crate::model::TagTable::group_of`]). An element has one physical tag in this
/// version, so the cut subsets are not physical groups here: a triangle's
/// elementary tag is its own face id (`particle_<l>_cut_top`'s for a particle's
/// face on the top), a tet's its region id. Node ids are 1-based. Cohesive
/// wedges are 6-node prisms (type 6) in a volume group `cohesive_<tag>` per face
/// tag, numbered after the regions (the largest region id plus the tag id), their
/// elementary tag the face tag id.
pub(super) fn write_msh22(
    path: &Path,
    mesh: &TetMesh,
    nodes: &ElementNodes,
    ids: GmshIds,
) -> Result<()> {
    let (triangle_type, tet_type, tet_order) = gmsh_types(nodes);
    let mut face_ids: Vec<u32> = mesh
        .face_tag
        .iter()
        .map(|&t| mesh.tags.group_of(t))
        .collect();
    face_ids.sort_unstable();
    face_ids.dedup();
    let mut region_ids: Vec<u32> = mesh.tet_region.clone();
    region_ids.sort_unstable();
    region_ids.dedup();
    let (wedges, wedge_tags) = nodes.wedges();
    let mut cohesive_tags = wedge_tags.to_vec();
    cohesive_tags.sort_unstable();
    cohesive_tags.dedup();
    let cohesive_base = ids.cohesive_base(mesh);
    let offset = ids.face_offset;
    write_atomic(path, |w| {
        writeln!(w, "$MeshFormat\n2.2 0 8\n$EndMeshFormat")?;
        writeln!(
            w,
            "$PhysicalNames\n{}",
            face_ids.len() + region_ids.len() + cohesive_tags.len()
        )?;
        for &id in &face_ids {
            let name = mesh
                .tags
                .face_name(id)
                .map_or_else(|| format!("face_{id}"), str::to_string);
            writeln!(w, "2 {} \"{name}\"", id + offset)?;
        }
        for &id in &region_ids {
            let name = mesh
                .tags
                .region_name(id)
                .map_or_else(|| format!("region_{id}"), str::to_string);
            writeln!(w, "3 {id} \"{name}\"")?;
        }
        for &tag in &cohesive_tags {
            writeln!(
                w,
                "3 {} \"cohesive_{}\"",
                cohesive_base + tag,
                mesh.tags.face_name(tag).unwrap_or("face")
            )?;
        }
        writeln!(w, "$EndPhysicalNames")?;
        writeln!(w, "$Nodes\n{}", nodes.points.len())?;
        for (i, p) in nodes.points.iter().enumerate() {
            writeln!(w, "{} {:.17e} {:.17e} {:.17e}", i + 1, p[0], p[1], p[2])?;
        }
        writeln!(w, "$EndNodes")?;
        writeln!(
            w,
            "$Elements\n{}",
            mesh.faces.len() + mesh.tets.len() + wedges.len()
        )?;
        let mut id = 1usize;
        for (f, &tag) in mesh.face_tag.iter().enumerate() {
            let group = mesh.tags.group_of(tag);
            write!(w, "{id} {triangle_type} 2 {} {tag}", group + offset)?;
            for &n in nodes.face(f) {
                write!(w, " {}", n + 1)?;
            }
            writeln!(w)?;
            id += 1;
        }
        for (t, &region) in mesh.tet_region.iter().enumerate() {
            write!(w, "{id} {tet_type} 2 {region} {region}")?;
            let tet = nodes.tet(t);
            for &k in tet_order {
                write!(w, " {}", tet[k] + 1)?;
            }
            writeln!(w)?;
            id += 1;
        }
        for (wedge, &tag) in wedges.iter().zip(wedge_tags) {
            write!(w, "{id} 6 2 {} {tag}", cohesive_base + tag)?;
            for &n in wedge {
                write!(w, " {}", n + 1)?;
            }
            writeln!(w)?;
            id += 1;
        }
        writeln!(w, "$EndElements")
    })
}
