//! VTK XML image data (VTI) output of volumes.

use std::path::Path;

use ndarray::Array3;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, DataSet, Extent, ImageDataPiece, Piece, Version, Vtk,
};

use crate::error::{Error, Result};
use crate::model::Grid;

/// Sample types written to VTI point data.
pub trait VtiSample: Copy + 'static {
    #[doc(hidden)]
    fn buffer(values: Vec<Self>) -> vtkio::IOBuffer;
}

macro_rules! vti_sample {
    ($($t:ty),*) => {$(
        impl VtiSample for $t {
            fn buffer(values: Vec<Self>) -> vtkio::IOBuffer { values.into() }
        }
    )*};
}
vti_sample!(u8, u16, u32, f32);

/// Writes a volume as VTK ImageData (`.vti`, for ParaView), one point per voxel.
pub fn write_vti<T: VtiSample>(
    path: &Path,
    grid: &Grid,
    data: &Array3<T>,
    name: &str,
) -> Result<()> {
    let [nz, ny, nx] = grid.shape;
    // Array order [z, y, x] in C order is VTK's x-fastest point order.
    let values: Vec<T> = data.iter().copied().collect();
    let extent = Extent::Ranges([
        0..=(nx as i32 - 1),
        0..=(ny as i32 - 1),
        0..=(nz as i32 - 1),
    ]);
    let vtk = Vtk {
        version: Version::new_xml(1, 0),
        title: String::new(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::ImageData {
            extent: extent.clone(),
            origin: grid.origin.map(|v| v as f32),
            spacing: grid.spacing.map(|v| v as f32),
            meta: None,
            pieces: vec![Piece::Inline(Box::new(ImageDataPiece {
                extent,
                data: Attributes {
                    point: vec![Attribute::scalars(name, 1).with_data(T::buffer(values))],
                    cell: vec![],
                },
            }))],
        },
    };
    let mut text = Vec::new();
    vtk.write_xml(&mut text)
        .map_err(|e| Error::output(path, std::io::Error::other(e.to_string())))?;
    crate::shared::write_atomic(path, |w| std::io::Write::write_all(w, &text))
}
