//! The export stage ([`write`]): mesh and surface writers, one file per format.
//! Every writer goes through a temporary file renamed into place.

mod msh;
mod surface;
mod vtu;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::TetMesh;

pub use msh::write_msh22;
pub use surface::{complex_tags, write_particle_stls, write_ply};
pub use vtu::write_vtu;

/// A tet mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    /// Gmsh 2.2 ASCII, with physical names for every region and face tag.
    Msh22,
    /// VTK XML unstructured grid with the cell array `region`.
    Vtu,
}

impl MeshFormat {
    pub const ALL: [MeshFormat; 2] = [MeshFormat::Msh22, MeshFormat::Vtu];

    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Msh22 => "msh",
            MeshFormat::Vtu => "vtu",
        }
    }

    /// The format of a name as the job file (`msh22`) or the summary (`msh`) spells it.
    pub fn from_name(name: &str) -> Option<MeshFormat> {
        match name.to_ascii_lowercase().as_str() {
            "msh" | "msh22" => Some(MeshFormat::Msh22),
            "vtu" => Some(MeshFormat::Vtu),
            _ => None,
        }
    }

    /// The format a file name's extension says.
    pub fn from_path(path: &Path) -> Option<MeshFormat> {
        MeshFormat::from_name(path.extension()?.to_str()?)
    }
}

/// Parameters of the export stage (the `[export]` table of a job file).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportOptions {
    /// The mesh formats written (default msh22 and vtu). The Gmsh file is written to
    /// the output path itself, the others beside it with their own extension.
    pub formats: Vec<MeshFormat>,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            formats: vec![MeshFormat::Msh22, MeshFormat::Vtu],
        }
    }
}

/// Where `format` is written for the output path `output`.
pub fn output_path(output: &Path, format: MeshFormat) -> PathBuf {
    match format {
        MeshFormat::Msh22 => output.to_path_buf(),
        MeshFormat::Vtu => output.with_extension("vtu"),
    }
}

/// The export stage: writes `mesh` in every format of `options`, returns the files.
pub fn write(mesh: &TetMesh, options: &ExportOptions, output: &Path) -> Result<Vec<PathBuf>> {
    if options.formats.is_empty() {
        return Err(Error::parameter(
            "no mesh format to write",
            "list at least one format in `export.formats`, e.g. [\"msh22\", \"vtu\"]",
        ));
    }
    let mut written = Vec::with_capacity(options.formats.len());
    for &format in &options.formats {
        let path = output_path(output, format);
        write_format(mesh, format, &path)?;
        written.push(path);
    }
    Ok(written)
}

/// Writes `mesh` in `format` at exactly `path`.
pub fn write_format(mesh: &TetMesh, format: MeshFormat, path: &Path) -> Result<()> {
    match format {
        MeshFormat::Msh22 => write_msh22(path, mesh),
        MeshFormat::Vtu => write_vtu(path, mesh),
    }
}
