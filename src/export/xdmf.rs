//! XDMF 3 + HDF5 output in the layout FEniCSx (dolfinx) reads and writes: the mesh
//! grid `mesh`, cell tags `cell_tags` (region ids) and facet tags `facet_tags` (face
//! tag ids), the heavy data in `OUT.h5` beside `OUT.xdmf`. A facet has one value:
//! its group, so `top` is every facet on the top plane; the particle behind a cut
//! facet is the region of its cell.

use std::io::Write;
use std::path::Path;

use ndarray::Array2;

use super::nodes::ElementNodes;
use crate::error::Result;
use crate::model::TetMesh;
use crate::shared::atomic::write_atomic_by_name;
use crate::shared::write_atomic;

/// Writes `path` (XDMF) and `path` with `.h5` (HDF5): geometry `/Mesh/mesh/geometry`
/// (f64, n x 3), topology `/Mesh/mesh/topology` (i64, tets x 4), and the tags as
/// dolfinx's `write_meshtags` lays them out (`/MeshTags/<name>/topology` and
/// `Values`, i32). The id-to-name tables go in `Information` elements of each tag
/// grid (`regions`, `face_tags`: `id name` pairs, one per line).
///
/// In dolfinx: `mesh = xdmf.read_mesh(name="mesh")`,
/// `xdmf.read_meshtags(mesh, name="cell_tags")`, then after
/// `mesh.topology.create_connectivity(2, 3)`, `read_meshtags(mesh, name="facet_tags")`.
///
/// Second order: `Tetrahedron_10` and `Triangle_6` topologies (VTK's node order,
/// which dolfinx reads).
pub(super) fn write_xdmf(path: &Path, mesh: &TetMesh, nodes: &ElementNodes) -> Result<()> {
    let (tet_topology, triangle_topology) = if nodes.quadratic() {
        ("Tetrahedron_10", "Triangle_6")
    } else {
        ("Tetrahedron", "Triangle")
    };
    let (per_tet, per_face) = (nodes.per_tet, nodes.per_face);
    let h5_path = path.with_extension("h5");
    let h5_name = h5_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    write_atomic_by_name(&h5_path, |tmp| {
        write_heavy_data(tmp, mesh, nodes).map_err(|e| std::io::Error::other(format!("HDF5: {e}")))
    })?;
    let (n, t, f) = (nodes.points.len(), mesh.tets.len(), mesh.faces.len());
    let groups: Vec<(u32, String)> = (mesh.tags.faces.iter())
        .filter(|(id, _)| !mesh.tags.is_subset(*id))
        .cloned()
        .collect();
    write_atomic(path, |w| {
        write!(
            w,
            r#"<?xml version="1.0"?>
<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>
<Xdmf Version="3.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <Domain>
    <Grid Name="mesh" GridType="Uniform">
      <Topology TopologyType="{tet_topology}" NumberOfElements="{t}" NodesPerElement="{per_tet}">
        <DataItem Dimensions="{t} {per_tet}" NumberType="Int" Precision="8" Format="HDF">{h5}:/Mesh/mesh/topology</DataItem>
      </Topology>
      <Geometry GeometryType="XYZ">
        <DataItem Dimensions="{n} 3" NumberType="Float" Precision="8" Format="HDF">{h5}:/Mesh/mesh/geometry</DataItem>
      </Geometry>
    </Grid>
{cells}{facets}  </Domain>
</Xdmf>
"#,
            h5 = xml_escape(&h5_name),
            cells = tag_grid(&h5_name, "cell_tags", tet_topology, t, per_tet, "regions", &mesh.tags.regions),
            facets = tag_grid(&h5_name, "facet_tags", triangle_topology, f, per_face, "face_tags", &groups),
        )
    })
    .inspect_err(|_| {
        let _ = std::fs::remove_file(&h5_path);
    })
}

/// A tag grid as dolfinx's `write_meshtags` writes it (geometry shared with the mesh
/// grid), with the id-name table of the tags in an `Information` element.
fn tag_grid(
    h5: &str,
    name: &str,
    topology: &str,
    count: usize,
    per_element: usize,
    table_name: &str,
    table: &[(u32, String)],
) -> String {
    let h5 = xml_escape(h5);
    let names: Vec<String> = table.iter().map(|(id, n)| format!("{id} {n}")).collect();
    let names = xml_escape(&names.join("\n"));
    format!(
        r#"    <Grid Name="{name}" GridType="Uniform">
      <xi:include xpointer="xpointer(/Xdmf/Domain/Grid[@GridType='Uniform'][1]/Geometry)" />
      <Topology TopologyType="{topology}" NumberOfElements="{count}" NodesPerElement="{per_element}">
        <DataItem Dimensions="{count} {per_element}" NumberType="Int" Precision="8" Format="HDF">{h5}:/MeshTags/{name}/topology</DataItem>
      </Topology>
      <Attribute Name="{name}" AttributeType="Scalar" Center="Cell">
        <DataItem Dimensions="{count} 1" NumberType="Int" Precision="4" Format="HDF">{h5}:/MeshTags/{name}/Values</DataItem>
      </Attribute>
      <Information Name="{table_name}" Value="{names}" />
    </Grid>
"#
    )
}

fn xml_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('"', "&quot;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('\n', "&#10;")
}

fn write_heavy_data(path: &Path, mesh: &TetMesh, nodes: &ElementNodes) -> hdf5::Result<()> {
    let file = hdf5::File::create(path)?;
    let index = |v: &u32| i64::from(*v);
    let geometry = Array2::from_shape_vec(
        (nodes.points.len(), 3),
        nodes.points.iter().flatten().copied().collect(),
    )
    .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
    let tets = Array2::from_shape_vec(
        (nodes.tet_count(), nodes.per_tet),
        (0..nodes.tet_count())
            .flat_map(|t| nodes.tet(t))
            .map(index)
            .collect(),
    )
    .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
    let faces = Array2::from_shape_vec(
        (nodes.face_count(), nodes.per_face),
        (0..nodes.face_count())
            .flat_map(|f| nodes.face(f))
            .map(index)
            .collect(),
    )
    .map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
    // Values as (n, 1), the shape dolfinx writes and the only one it reads back.
    let column = |values: &[u32]| {
        Array2::from_shape_vec(
            (values.len(), 1),
            values.iter().map(|&v| v as i32).collect(),
        )
        .map_err(|e| hdf5::Error::from(e.to_string().as_str()))
    };
    let regions = column(&mesh.tet_region)?;
    let groups: Vec<u32> = mesh
        .face_tag
        .iter()
        .map(|&t| mesh.tags.group_of(t))
        .collect();
    let tags = column(&groups)?;
    let grid = file.create_group("Mesh")?.create_group("mesh")?;
    grid.new_dataset_builder()
        .with_data(&geometry)
        .create("geometry")?;
    grid.new_dataset_builder()
        .with_data(&tets)
        .create("topology")?;
    let tags_group = file.create_group("MeshTags")?;
    let cells = tags_group.create_group("cell_tags")?;
    cells
        .new_dataset_builder()
        .with_data(&tets)
        .create("topology")?;
    cells
        .new_dataset_builder()
        .with_data(&regions)
        .create("Values")?;
    let facets = tags_group.create_group("facet_tags")?;
    facets
        .new_dataset_builder()
        .with_data(&faces)
        .create("topology")?;
    facets
        .new_dataset_builder()
        .with_data(&tags)
        .create("Values")?;
    file.close()
}
