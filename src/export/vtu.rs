//! VTK XML unstructured grid output (through vtkio): the tets with their region and
//! quality, and beside them the boundary and interface triangles with their tags.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataSet, UnstructuredGridPiece, Version,
    VertexNumbers, Vtk,
};

use super::nodes::ElementNodes;
use crate::error::{Error, Result};
use crate::model::TetMesh;
use crate::shared::tet_shape::{dihedral_range, radius_ratio};
use crate::shared::write_atomic;

/// Where [`write_vtu`] puts the faces of the mesh written at `path`: `<stem>_faces.vtu`.
pub fn faces_path(path: &Path) -> PathBuf {
    beside(path, "faces")
}

/// `<stem>_<what>.vtu` beside `path`.
fn beside(path: &Path, what: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!("{stem}_{what}.vtu"))
}

/// Writes the tets as VTK XML UnstructuredGrid with the cell arrays `region` (the
/// region id: 1 matrix, l particle l), `min_dihedral_deg`, `max_dihedral_deg` and
/// `radius_ratio`; and [`faces_path`] with the triangles and the cell arrays `tag`
/// (the face's group: `top` for every face on the top plane) and `patch` (its own
/// tag: `particle_<l>_cut_top` for a particle's face there; names in the JSON
/// summary). Second-order elements are VTK's
/// quadratic tets and triangles; the quality arrays are of the corner tets. Cohesive
/// wedges go to [`cohesive_path`] (VTK wedges with the same `tag` and `patch`
/// arrays), on the split mesh's points as the tets and faces are.
pub(super) fn write_vtu(path: &Path, mesh: &TetMesh, nodes: &ElementNodes) -> Result<()> {
    let (tet_type, triangle_type) = if nodes.quadratic() {
        (CellType::QuadraticTetra, CellType::QuadraticTriangle)
    } else {
        (CellType::Tetra, CellType::Triangle)
    };
    let shapes: Vec<(f64, f64, f64)> = mesh
        .tets
        .par_iter()
        .map(|t| {
            let p = t.map(|v| mesh.points[v as usize]);
            let (lo, hi) = dihedral_range(p);
            (lo, hi, radius_ratio(p))
        })
        .collect();
    let regions: Vec<i32> = mesh.tet_region.iter().map(|&r| r as i32).collect();
    let tets = grid(
        nodes,
        (0..nodes.tet_count()).flat_map(|t| nodes.tet(t)),
        nodes.per_tet as u64,
        tet_type,
        vec![
            Attribute::scalars("region", 1).with_data(regions),
            Attribute::scalars("min_dihedral_deg", 1)
                .with_data(shapes.iter().map(|s| s.0).collect::<Vec<f64>>()),
            Attribute::scalars("max_dihedral_deg", 1)
                .with_data(shapes.iter().map(|s| s.1).collect::<Vec<f64>>()),
            Attribute::scalars("radius_ratio", 1)
                .with_data(shapes.iter().map(|s| s.2).collect::<Vec<f64>>()),
        ],
    );
    let groups: Vec<i32> = (mesh.face_tag.iter())
        .map(|&t| mesh.tags.group_of(t) as i32)
        .collect();
    let patches: Vec<i32> = mesh.face_tag.iter().map(|&t| t as i32).collect();
    let faces = grid(
        nodes,
        (0..nodes.face_count()).flat_map(|f| nodes.face(f)),
        nodes.per_face as u64,
        triangle_type,
        vec![
            Attribute::scalars("tag", 1).with_data(groups),
            Attribute::scalars("patch", 1).with_data(patches),
        ],
    );
    let faces_file = faces_path(path);
    write_xml(&faces_file, faces)?;
    let (wedges, wedge_tags) = nodes.wedges();
    let cohesive_file = cohesive_path(path);
    if !wedges.is_empty() {
        // VTK's wedge has its base's normal pointing away from the top: ours
        // reversed, both triangles.
        let vtk_order: Vec<u32> = wedges
            .iter()
            .flat_map(|w| [w[0], w[2], w[1], w[3], w[5], w[4]])
            .collect();
        let cohesive = grid(
            nodes,
            vtk_order.iter(),
            6,
            CellType::Wedge,
            vec![
                Attribute::scalars("tag", 1).with_data(
                    wedge_tags
                        .iter()
                        .map(|&t| mesh.tags.group_of(t) as i32)
                        .collect::<Vec<i32>>(),
                ),
                Attribute::scalars("patch", 1)
                    .with_data(wedge_tags.iter().map(|&t| t as i32).collect::<Vec<i32>>()),
            ],
        );
        write_xml(&cohesive_file, cohesive).inspect_err(|_| {
            let _ = std::fs::remove_file(&faces_file);
        })?;
    }
    write_xml(path, tets).inspect_err(|_| {
        let _ = std::fs::remove_file(&faces_file);
        let _ = std::fs::remove_file(&cohesive_file);
    })
}

/// Where [`write_vtu`] puts the cohesive wedges of the mesh written at `path`:
/// `<stem>_cohesive.vtu`.
pub fn cohesive_path(path: &Path) -> PathBuf {
    beside(path, "cohesive")
}

fn grid<'a>(
    nodes: &ElementNodes,
    vertices: impl Iterator<Item = &'a u32>,
    per_cell: u64,
    cell_type: CellType,
    cell_data: Vec<Attribute>,
) -> Vtk {
    let connectivity: Vec<u64> = vertices.map(|&v| u64::from(v)).collect();
    let cells = connectivity.len() as u64 / per_cell;
    Vtk {
        version: Version::new_xml(1, 0),
        title: String::new(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(UnstructuredGridPiece {
            points: nodes
                .points
                .iter()
                .flatten()
                .copied()
                .collect::<Vec<f64>>()
                .into(),
            cells: Cells {
                cell_verts: VertexNumbers::XML {
                    connectivity,
                    offsets: (1..=cells).map(|i| per_cell * i).collect(),
                },
                types: vec![cell_type; cells as usize],
            },
            data: Attributes {
                point: vec![],
                cell: cell_data,
            },
        }),
    }
}

fn write_xml(path: &Path, vtk: Vtk) -> Result<()> {
    let mut text = Vec::new();
    vtk.write_xml(&mut text)
        .map_err(|e| Error::output(path, std::io::Error::other(e.to_string())))?;
    write_atomic(path, |w| std::io::Write::write_all(w, &text))
}
