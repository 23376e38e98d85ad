//! VTK XML unstructured grid reader (through vtkio): tets (linear and quadratic,
//! corners kept) and a region id from the first cell array of these names:
//! `region` (tomomesh), `gmsh:physical`, `CellEntityIds`, `medit:ref`, `domains`,
//! `cell_tags`, `MaterialIds`; without one, a single region.

use std::path::Path;

use vtkio::model::{Attribute, CellType, DataSet, Piece, VertexNumbers, Vtk};

use super::{malformed, Soup};
use crate::error::{Error, Result};

pub(super) const REGION_ARRAYS: [&str; 7] = [
    "region",
    "gmsh:physical",
    "CellEntityIds",
    "medit:ref",
    "domains",
    "cell_tags",
    "MaterialIds",
];

pub(super) fn read(path: &Path) -> Result<Soup> {
    let vtk = Vtk::import(path).map_err(|e| {
        Error::input(
            path,
            format!("cannot read the VTU file: {e}"),
            "give a VTK XML UnstructuredGrid (.vtu) file",
        )
    })?;
    let DataSet::UnstructuredGrid { pieces, .. } = vtk.data else {
        return Err(Error::input(
            path,
            "is not an UnstructuredGrid",
            "give the tet mesh as a .vtu UnstructuredGrid",
        ));
    };
    let mut soup = Soup::default();
    for piece in pieces {
        let piece = match piece {
            Piece::Inline(p) => *p,
            other => other
                .into_loaded_piece_data(Some(path))
                .map_err(|e| malformed(path, format!("piece: {e}")))?,
        };
        let base = soup.points.len() as u32;
        let coords: Vec<f64> = piece
            .points
            .cast_into()
            .ok_or_else(|| malformed(path, "points are not numbers"))?;
        soup.points
            .extend(coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        let (connectivity, offsets) = match piece.cells.cell_verts {
            VertexNumbers::XML {
                connectivity,
                offsets,
            } => (connectivity, offsets),
            legacy @ VertexNumbers::Legacy { .. } => legacy.into_xml(),
        };
        let region_values: Option<Vec<f64>> = REGION_ARRAYS.iter().find_map(|name| {
            piece.data.cell.iter().find_map(|a| match a {
                Attribute::DataArray(d) if d.name == *name => d.data.cast_into::<f64>(),
                _ => None,
            })
        });
        if let Some(v) = &region_values {
            if v.len() != piece.cells.types.len() {
                return Err(malformed(
                    path,
                    "the region cell array's length is not the cell count",
                ));
            }
        }
        let mut start = 0usize;
        for (c, (&kind, &end)) in piece.cells.types.iter().zip(&offsets).enumerate() {
            let end = end as usize;
            if end > connectivity.len() || end < start {
                return Err(malformed(path, "cell offsets are out of range"));
            }
            if matches!(kind, CellType::Tetra | CellType::QuadraticTetra) && end - start >= 4 {
                let v = &connectivity[start..start + 4];
                soup.tets.push([0, 1, 2, 3].map(|k| base + v[k] as u32));
                let region = region_values.as_ref().map_or(1.0, |r| r[c]);
                soup.regions.push(region.max(0.0) as u32);
            }
            start = end;
        }
    }
    Ok(soup)
}
