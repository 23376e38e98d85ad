//! The export stage ([`write`]): mesh and surface writers, one file per format.
//! Every writer goes through a temporary file renamed into place.

mod abaqus;
mod cohesive;
mod dem;
mod medit;
mod msh;
mod msh41;
mod nodes;
mod read;
mod sides;
mod surface;
mod vtu;
mod xdmf;

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::TetMesh;

use abaqus::write_abaqus;
pub use cohesive::{split as split_for_cohesive, CohesiveFaces, CohesiveSplit};
pub use dem::{
    particle_clumps, particle_inertia, write_clumps, write_dem, write_region_stls, Clump,
    ParticleInertia, DEM_DENSITY_KG_M3,
};
pub use medit::write_medit;
use msh::{write_msh22, GmshIds};
use msh41::write_msh41;
pub use read::{read_mesh, READ_EXTENSIONS};
pub use surface::{complex_tags, mesh_surface, write_particle_stls, write_ply};
use vtu::write_vtu;
use xdmf::write_xdmf;

/// A tet mesh file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MeshFormat {
    /// Gmsh 2.2 ASCII, with physical names for every region and face tag.
    #[serde(rename = "msh22", alias = "msh")]
    Msh22,
    /// Gmsh 4.1 ASCII: entities per region and face tag, physical groups.
    #[serde(rename = "msh41")]
    Msh41,
    /// Gmsh 4.1 binary (little-endian), the same content.
    #[serde(rename = "msh41b")]
    Msh41Binary,
    /// VTK XML unstructured grid with the cell arrays `region` and the tet quality,
    /// and the triangles with their `tag` beside it (`OUT_faces.vtu`).
    #[serde(rename = "vtu")]
    Vtu,
    /// Abaqus / CalculiX input: nodes, C3D4 elements, element sets per region, node
    /// sets and element-based surfaces per face tag.
    #[serde(rename = "inp", alias = "abaqus")]
    Abaqus,
    /// MEDIT `.mesh`: region and face tag ids as references.
    #[serde(rename = "mesh", alias = "medit")]
    Medit,
    /// XDMF + HDF5 for FEniCSx: the mesh, cell tags (regions) and facet tags
    /// (`OUT.xdmf` and its heavy data `OUT.h5`, which dolfinx expects beside it).
    #[serde(rename = "xdmf")]
    Xdmf,
    /// DEM: per particle its equivalent-volume sphere and inertia (`OUT_spheres.csv`)
    /// and the spheres as a LIGGGHTS `read_data` file (`OUT_spheres.data`, SI units).
    #[serde(rename = "dem")]
    Dem,
    /// One closed STL per particle region (`OUT_stl/particle_<l>.stl`).
    #[serde(rename = "stl")]
    Stl,
    /// The boundary and interface faces as binary PLY with the regions on both sides
    /// and the tag of each (`OUT_surface.ply`, as `tomomesh surface` writes it).
    #[serde(rename = "ply")]
    Ply,
}

impl MeshFormat {
    pub const ALL: [MeshFormat; 10] = [
        MeshFormat::Msh22,
        MeshFormat::Msh41,
        MeshFormat::Msh41Binary,
        MeshFormat::Vtu,
        MeshFormat::Abaqus,
        MeshFormat::Medit,
        MeshFormat::Xdmf,
        MeshFormat::Dem,
        MeshFormat::Stl,
        MeshFormat::Ply,
    ];

    /// The name the command line's `--format` and the summary use.
    pub fn name(self) -> &'static str {
        match self {
            MeshFormat::Msh22 => "msh",
            MeshFormat::Msh41 => "msh41",
            MeshFormat::Msh41Binary => "msh41b",
            MeshFormat::Vtu => "vtu",
            MeshFormat::Abaqus => "inp",
            MeshFormat::Medit => "mesh",
            MeshFormat::Xdmf => "xdmf",
            MeshFormat::Dem => "dem",
            MeshFormat::Stl => "stl",
            MeshFormat::Ply => "ply",
        }
    }

    /// The format of a name as `--format`, the job file or the summary spell it.
    pub fn from_name(name: &str) -> Option<MeshFormat> {
        match name.to_ascii_lowercase().as_str() {
            "msh" | "msh22" => Some(MeshFormat::Msh22),
            "msh41" => Some(MeshFormat::Msh41),
            "msh41b" => Some(MeshFormat::Msh41Binary),
            "vtu" => Some(MeshFormat::Vtu),
            "inp" | "abaqus" => Some(MeshFormat::Abaqus),
            "mesh" | "medit" => Some(MeshFormat::Medit),
            "xdmf" => Some(MeshFormat::Xdmf),
            "dem" => Some(MeshFormat::Dem),
            "stl" => Some(MeshFormat::Stl),
            "ply" => Some(MeshFormat::Ply),
            _ => None,
        }
    }

    /// The format a file name's extension says (`.msh` is Gmsh 2.2).
    pub fn from_path(path: &Path) -> Option<MeshFormat> {
        MeshFormat::from_name(path.extension()?.to_str()?)
    }

    fn is_gmsh(self) -> bool {
        matches!(
            self,
            MeshFormat::Msh22 | MeshFormat::Msh41 | MeshFormat::Msh41Binary
        )
    }
}

/// Parameters of the export stage (the `[export]` table of a job file).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportOptions {
    /// The mesh formats written (default msh22 and vtu; also msh41, msh41b, inp,
    /// mesh, xdmf, dem, stl). The first Gmsh format goes to the output path itself,
    /// the others beside it (see [`output_paths`]).
    pub formats: Vec<MeshFormat>,
    /// Element order: 1 (4-node tets, default) or 2 (10-node tets, mid-side nodes on
    /// the analytic sample cylinder where an edge lies on it) in the Gmsh, VTU,
    /// Abaqus and XDMF files; MEDIT is written at order 1 only, DEM and STL outputs
    /// are of the corners.
    pub order: u8,
    /// With `dem`: also a multi-sphere (clump) approximation of every particle
    /// with at most this many spheres (`OUT_clumps.csv`); 0 (default) for none.
    pub clump_spheres: usize,
    /// The share of a particle's volume its clump must cover before the sphere
    /// count runs out (default 0.9).
    pub clump_coverage: f64,
    /// Zero-thickness cohesive elements on these faces (default none): `COH3D6`
    /// in Abaqus, 6-node prisms in Gmsh 2.2, VTK wedges beside the VTU, on a mesh
    /// whose nodes are duplicated across them (see [`CohesiveSplit`]).
    pub cohesive: CohesiveFaces,
    /// Gmsh files: number the face groups after the regions (`top` is then the
    /// largest region id + 1, and so on), for readers that key physical names by
    /// id alone, whatever their dimension (Akantu). Default false: the ids of the
    /// tag table, as in every other format.
    pub gmsh_unique_ids: bool,
    /// With a mesh written to files: the HTML report beside it (default true;
    /// `OUT.html`, or `REPORT.html` in each scan's folder of a job file).
    pub report: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            formats: vec![MeshFormat::Msh22, MeshFormat::Vtu],
            order: 1,
            clump_spheres: 0,
            clump_coverage: 0.9,
            cohesive: CohesiveFaces::None,
            gmsh_unique_ids: false,
            report: true,
        }
    }
}

impl ExportOptions {
    /// Checks the options on their own, before any work: the order, the clumps,
    /// and formats that cannot carry what is asked.
    pub fn validate(&self) -> Result<()> {
        if self.formats.is_empty() {
            return Err(Error::parameter(
                "no mesh format to write",
                "list at least one format in `export.formats`, e.g. [\"msh22\", \"vtu\"]",
            ));
        }
        if !matches!(self.order, 1 | 2) {
            return Err(Error::parameter(
                format!("element order {} is not 1 or 2", self.order),
                "give `export.order` 1 (4-node tets) or 2 (10-node tets)",
            ));
        }
        if self.clump_spheres > 0 {
            if !self.formats.contains(&MeshFormat::Dem) {
                return Err(Error::parameter(
                    "clumps (`export.clump_spheres`) come with the DEM output",
                    "add `dem` to the formats, or set `export.clump_spheres` to 0",
                ));
            }
            if !(self.clump_coverage > 0.0 && self.clump_coverage <= 1.0) {
                return Err(Error::parameter(
                    format!(
                        "`export.clump_coverage` {} is not in (0, 1]",
                        self.clump_coverage
                    ),
                    "give the share of each particle's volume to cover, e.g. 0.9",
                ));
            }
        }
        if self.order == 2 && self.formats.contains(&MeshFormat::Medit) {
            return Err(Error::parameter(
                "second-order tets are not written in MEDIT",
                "drop `mesh` from the formats, or write order 1",
            ));
        }
        if self.cohesive != CohesiveFaces::None {
            if self.order != 1 {
                return Err(Error::parameter(
                    "cohesive elements (`export.cohesive`) are linear 6-node wedges, written with 4-node tets only",
                    "set `export.order` to 1, or `export.cohesive` to none",
                ));
            }
            let cannot: Vec<&str> = self
                .formats
                .iter()
                .filter(|f| {
                    matches!(
                        f,
                        MeshFormat::Msh41
                            | MeshFormat::Msh41Binary
                            | MeshFormat::Xdmf
                            | MeshFormat::Medit
                    )
                })
                .map(|f| f.name())
                .collect();
            if !cannot.is_empty() {
                return Err(Error::parameter(
                    format!(
                        "cohesive elements are not written in {}: dolfinx reads one cell type per XDMF mesh, and tomomesh writes the prisms in Gmsh 2.2 only",
                        cannot.join(", ")
                    ),
                    "write them with `msh`, `inp` or `vtu`, or set `export.cohesive` to none",
                ));
            }
        }
        Ok(())
    }
}

/// Where each of `formats` is written for the output path `output`: the first Gmsh
/// format at `output` itself, another Gmsh version beside it as `<stem>_v22.msh`,
/// `<stem>_v41.msh` or `<stem>_v41b.msh`, the rest with their own extension.
pub fn output_paths(output: &Path, formats: &[MeshFormat]) -> Vec<(MeshFormat, PathBuf)> {
    let first_gmsh = formats.iter().copied().find(|f| f.is_gmsh());
    let stem = output
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let beside = |suffix: &str| output.with_file_name(format!("{stem}{suffix}"));
    formats
        .iter()
        .map(|&format| {
            let path = match format {
                f if Some(f) == first_gmsh => output.to_path_buf(),
                MeshFormat::Msh22 => beside("_v22.msh"),
                MeshFormat::Msh41 => beside("_v41.msh"),
                MeshFormat::Msh41Binary => beside("_v41b.msh"),
                MeshFormat::Vtu => output.with_extension("vtu"),
                MeshFormat::Abaqus => output.with_extension("inp"),
                MeshFormat::Medit => output.with_extension("mesh"),
                MeshFormat::Xdmf => output.with_extension("xdmf"),
                MeshFormat::Dem => beside("_spheres.csv"),
                MeshFormat::Stl => beside("_stl"),
                MeshFormat::Ply => beside("_surface.ply"),
            };
            (format, path)
        })
        .collect()
}

/// The export stage: writes `mesh` in every format of `options`, returns the files.
pub fn write(mesh: &TetMesh, options: &ExportOptions, output: &Path) -> Result<Vec<PathBuf>> {
    options.validate()?;
    let mut formats: Vec<MeshFormat> = Vec::with_capacity(options.formats.len());
    for &f in &options.formats {
        if !formats.contains(&f) {
            formats.push(f);
        }
    }
    let targets = output_paths(output, &formats);
    for (i, (format, path)) in targets.iter().enumerate() {
        if let Some((other, _)) = targets[..i].iter().find(|(_, p)| p == path) {
            return Err(Error::parameter(
                format!(
                    "{} and {} would both be written to {}",
                    other.name(),
                    format.name(),
                    path.display()
                ),
                "give the output path a Gmsh extension (.msh), or write the formats to separate paths",
            ));
        }
    }
    // The element nodes (second order, or split for cohesive elements) are made
    // once for every format that takes them.
    let takes_nodes = |f: &MeshFormat| {
        matches!(
            f,
            MeshFormat::Msh22
                | MeshFormat::Msh41
                | MeshFormat::Msh41Binary
                | MeshFormat::Vtu
                | MeshFormat::Abaqus
                | MeshFormat::Xdmf
        )
    };
    let nodes = match (formats.iter().any(takes_nodes), options.cohesive) {
        (false, _) => None,
        (true, CohesiveFaces::None) => Some(nodes::ElementNodes::new(mesh, options.order)?),
        (true, which) => Some(nodes::ElementNodes::cohesive(mesh, which)),
    };
    // The formats are written side by side (each through its own temporary
    // file); the list of files keeps their order.
    let per_format: Vec<Result<Vec<PathBuf>>> = targets
        .into_par_iter()
        .map(|(format, path)| write_one(mesh, options, nodes.as_ref(), format, path))
        .collect();
    let mut written = Vec::new();
    for files in per_format {
        written.extend(files?);
    }
    Ok(written)
}

/// Writes one format of [`write`] (with the element nodes it made, for the
/// formats that take them); returns the files it wrote.
fn write_one(
    mesh: &TetMesh,
    options: &ExportOptions,
    nodes: Option<&nodes::ElementNodes>,
    format: MeshFormat,
    path: PathBuf,
) -> Result<Vec<PathBuf>> {
    if format == MeshFormat::Stl {
        return write_region_stls(&path, mesh);
    }
    let ids = GmshIds::new(mesh, options.gmsh_unique_ids);
    match (format, nodes) {
        (MeshFormat::Msh22, Some(n)) => write_msh22(&path, mesh, n, ids)?,
        (MeshFormat::Msh41, Some(n)) => write_msh41(&path, mesh, n, false, ids)?,
        (MeshFormat::Msh41Binary, Some(n)) => write_msh41(&path, mesh, n, true, ids)?,
        (MeshFormat::Vtu, Some(n)) => write_vtu(&path, mesh, n)?,
        (MeshFormat::Abaqus, Some(n)) => write_abaqus(&path, mesh, n)?,
        (MeshFormat::Xdmf, Some(n)) => write_xdmf(&path, mesh, n)?,
        // The others of the mesh itself (validate refused those that cannot
        // carry cohesive elements).
        _ => write_format_order(mesh, format, options.order, &path)?,
    }
    let mut written = Vec::new();
    match format {
        MeshFormat::Xdmf => written.push(path.with_extension("h5")),
        MeshFormat::Vtu => {
            written.push(vtu::faces_path(&path));
            if options.cohesive != CohesiveFaces::None {
                written.push(vtu::cohesive_path(&path));
            }
        }
        MeshFormat::Dem => {
            written.push(dem::liggghts_path(&path));
            if options.clump_spheres > 0 {
                let clumps = particle_clumps(mesh, options.clump_spheres, options.clump_coverage);
                let clumps_path = dem::clumps_path(&path);
                write_clumps(&clumps_path, &clumps)?;
                written.push(clumps_path);
            }
        }
        _ => {}
    }
    written.push(path);
    Ok(written)
}

/// Writes `mesh` in `format` at exactly `path`, 4-node tets.
pub fn write_format(mesh: &TetMesh, format: MeshFormat, path: &Path) -> Result<()> {
    write_format_order(mesh, format, 1, path)
}

/// Writes `mesh` in `format` at exactly `path`, elements of `order` 1 or 2 (see
/// [`ExportOptions::order`]).
pub fn write_format_order(
    mesh: &TetMesh,
    format: MeshFormat,
    order: u8,
    path: &Path,
) -> Result<()> {
    let nodes = || nodes::ElementNodes::new(mesh, order);
    match format {
        MeshFormat::Msh22 => write_msh22(path, mesh, &nodes()?, GmshIds::default()),
        MeshFormat::Msh41 => write_msh41(path, mesh, &nodes()?, false, GmshIds::default()),
        MeshFormat::Msh41Binary => write_msh41(path, mesh, &nodes()?, true, GmshIds::default()),
        MeshFormat::Vtu => write_vtu(path, mesh, &nodes()?),
        MeshFormat::Abaqus => write_abaqus(path, mesh, &nodes()?),
        MeshFormat::Xdmf => write_xdmf(path, mesh, &nodes()?),
        MeshFormat::Medit if order == 2 => Err(Error::parameter(
            "second-order tets are not written in MEDIT",
            "write MEDIT at order 1",
        )),
        MeshFormat::Medit => write_medit(path, mesh),
        // Of the corners, at any order.
        MeshFormat::Dem => write_dem(path, mesh),
        MeshFormat::Stl => write_region_stls(path, mesh).map(|_| ()),
        MeshFormat::Ply => write_ply(path, &mesh_surface(mesh)?),
    }
}
