//! VTK XML unstructured grid output (through vtkio).

use std::path::Path;

use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataSet, UnstructuredGridPiece, Version,
    VertexNumbers, Vtk,
};

use crate::error::{Error, Result};
use crate::model::TetMesh;
use crate::shared::write_atomic;

/// Writes the tets as VTK XML UnstructuredGrid with the cell array `region`
/// (the region id: 1 matrix, l particle l).
pub fn write_vtu(path: &Path, mesh: &TetMesh) -> Result<()> {
    let points: Vec<f64> = mesh.points.iter().flatten().copied().collect();
    let connectivity: Vec<u64> = mesh.tets.iter().flatten().map(|&v| u64::from(v)).collect();
    let offsets: Vec<u64> = (1..=mesh.tets.len() as u64).map(|i| 4 * i).collect();
    let regions: Vec<i32> = mesh.tet_region.iter().map(|&r| r as i32).collect();
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        title: String::new(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(UnstructuredGridPiece {
            points: points.into(),
            cells: Cells {
                cell_verts: VertexNumbers::XML {
                    connectivity,
                    offsets,
                },
                types: vec![CellType::Tetra; mesh.tets.len()],
            },
            data: Attributes {
                point: vec![],
                cell: vec![Attribute::scalars("region", 1).with_data(regions)],
            },
        }),
    };
    let mut text = Vec::new();
    vtk.write_xml(&mut text)
        .map_err(|e| Error::output(path, std::io::Error::other(e.to_string())))?;
    write_atomic(path, |w| std::io::Write::write_all(w, &text))
}
