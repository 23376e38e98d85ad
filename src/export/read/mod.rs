//! Mesh readers, for `compare`: the tets of a file with a region id per tet and the
//! region names the file carries. Faces are not read; `compare` derives interfaces
//! from the tets, so meshes from any workflow are judged alike.

mod abaqus;
mod gmsh;
mod medit;
mod vtu;
mod xdmf;

use std::collections::HashMap;
use std::path::Path;

use crate::error::{Error, Result};
use crate::model::{TagTable, TetMesh};
use crate::shared::tet_shape::orient_positive;

/// The formats [`read_mesh`] reads, by extension, as the messages list them.
pub const READ_EXTENSIONS: &str =
    ".msh (Gmsh 2.2 ASCII, 4.1 ASCII or binary), .vtu, .inp, .mesh (MEDIT), .xdmf (with its .h5)";

/// Reads the tet mesh in `path` (format from the extension, Gmsh version from the
/// header). Tets are oriented positively; higher-order tets keep their corners.
/// Region ids are the file's (Gmsh physical tags, MEDIT references, VTU/XDMF cell
/// data, Abaqus element sets named `matrix`/`particle_<l>` or numbered in order).
pub fn read_mesh(path: &Path) -> Result<TetMesh> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let bytes = || {
        std::fs::read(path).map_err(|e| {
            Error::input(
                path,
                format!("cannot read the mesh: {e}"),
                "check the path and its permissions",
            )
        })
    };
    let soup = match ext.as_str() {
        "msh" => gmsh::read(path, &bytes()?)?,
        "mesh" => medit::read(path, &text(path, bytes()?)?)?,
        "inp" => abaqus::read(path, &text(path, bytes()?)?)?,
        "vtu" => vtu::read(path)?,
        "xdmf" => xdmf::read(path, &text(path, bytes()?)?)?,
        _ => {
            return Err(Error::input(
                path,
                "is not a mesh format tomomesh reads",
                format!("give one of {READ_EXTENSIONS}"),
            ))
        }
    };
    soup.into_mesh(path)
}

fn text(path: &Path, bytes: Vec<u8>) -> Result<String> {
    String::from_utf8(bytes).map_err(|_| {
        Error::input(
            path,
            "is not a text file",
            "give the ASCII variant of this format",
        )
    })
}

/// A malformed-file error naming what was expected.
pub(super) fn malformed(path: &Path, problem: impl Into<String>) -> Error {
    Error::input(
        path,
        format!("malformed mesh file: {}", problem.into()),
        "check that the file is complete and written by a conforming writer",
    )
}

/// Tets as a file gives them, before checks: node indices into `points`.
#[derive(Default)]
pub(super) struct Soup {
    pub points: Vec<[f64; 3]>,
    pub tets: Vec<[u32; 4]>,
    pub regions: Vec<u32>,
    pub names: Vec<(u32, String)>,
}

impl Soup {
    fn into_mesh(mut self, path: &Path) -> Result<TetMesh> {
        if self.tets.is_empty() {
            return Err(Error::input(
                path,
                "holds no tetrahedra",
                "give a volume mesh; a surface mesh cannot be compared",
            ));
        }
        let n = self.points.len();
        if let Some(t) = self
            .tets
            .iter()
            .find(|t| t.iter().any(|&v| v as usize >= n))
        {
            return Err(malformed(
                path,
                format!("a tet refers to node {} of {n}", t.iter().max().unwrap()),
            ));
        }
        if self.points.iter().flatten().any(|c| !c.is_finite()) {
            return Err(malformed(path, "a node coordinate is not a finite number"));
        }
        for t in &mut self.tets {
            orient_positive(t, &self.points);
        }
        let mut ids = self.regions.clone();
        ids.sort_unstable();
        ids.dedup();
        let names: HashMap<u32, String> = self.names.into_iter().collect();
        let regions = ids
            .iter()
            .map(|&id| {
                let name = names
                    .get(&id)
                    .cloned()
                    .unwrap_or_else(|| format!("region_{id}"));
                (id, name)
            })
            .collect();
        Ok(TetMesh {
            points: self.points,
            tets: self.tets,
            tet_region: self.regions,
            faces: Vec::new(),
            face_tag: Vec::new(),
            tags: TagTable::named(regions, Vec::new()),
            sample: None,
        })
    }
}

/// Maps a file's node ids (any integers) to indices in order of appearance.
#[derive(Default)]
pub(super) struct NodeIds(HashMap<i64, u32>);

impl NodeIds {
    pub fn insert(&mut self, id: i64, index: usize) {
        self.0.insert(id, index as u32);
    }
    pub fn index(&self, path: &Path, id: i64) -> Result<u32> {
        self.0
            .get(&id)
            .copied()
            .ok_or_else(|| malformed(path, format!("an element refers to node {id}, not defined")))
    }
}
