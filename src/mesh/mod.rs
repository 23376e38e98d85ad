//! The mesh stage ([`mesh`]): volume meshing of a surface complex, behind the
//! [`TetMesher`] trait, and the quality of the result.

mod improve;
mod quality;
pub mod tetgen;

pub use improve::{improve, ImproveOptions, ImproveReport};
pub use quality::{
    dihedral_range, mesh_quality, mesh_quality_with, radius_ratio, MeshQuality, QualityBound,
    WorstTet,
};

use crate::error::{Error, Result};
use crate::model::{SurfaceComplex, TetMesh};

/// Options common to the mesh backends.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MeshOptions {
    /// Upper bound on a tet's circumradius / shortest edge (TetGen `-q`), default 1.5.
    pub max_radius_edge_ratio: f64,
    /// Lower bound on dihedral angles TetGen aims for, degrees, default 10.
    pub min_dihedral_deg: f64,
    /// Upper bound on tet volume in mm^3 (TetGen `-a`). `None`: no bound here; the
    /// pipeline then uses a regular tet with edges of 3 voxels.
    pub max_tet_volume: Option<f64>,
    /// Keep the surface triangles as they are (TetGen `-Y`): no point is added on a
    /// surface, so the mesh's boundary is exactly the complex (default true).
    /// Letting TetGen split the smoothed surfaces makes it refine without end
    /// into the thin matrix wedges between touching particles (measured on the
    /// 128^3 demo: over 15 min and 11 M tets, against 40-60 s and 2.8 M tets).
    pub preserve_surface: bool,
    /// TetGen's mesh optimisation level (`-O`, 0-10, all operations): higher
    /// removes more slivers, at some cost in time (default 2, TetGen's own).
    pub optimization_level: u8,
    /// Sliver removal after the mesher, surfaces untouched (see [`improve`]).
    pub improve: ImproveOptions,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions {
            max_radius_edge_ratio: 1.5,
            min_dihedral_deg: 10.0,
            max_tet_volume: None,
            preserve_surface: true,
            optimization_level: 2,
            improve: ImproveOptions::default(),
        }
    }
}

/// A volume mesher: from a closed, non-intersecting surface complex to a tet mesh
/// with one region id per tet (the label of the region) and one tag per face.
pub trait TetMesher {
    fn name(&self) -> &'static str;
    fn mesh(&self, complex: &SurfaceComplex, options: &MeshOptions) -> Result<TetMesh>;
}

/// The mesh stage: checks the complex (the backends do not validate input) and
/// meshes it with `mesher`.
pub fn mesh(
    complex: &SurfaceComplex,
    options: &MeshOptions,
    mesher: &dyn TetMesher,
) -> Result<TetMesh> {
    validate_plc(complex, options)?;
    mesher.mesh(complex, options)
}

fn validate_plc(complex: &SurfaceComplex, options: &MeshOptions) -> Result<()> {
    // The surface stage guarantees these: a violation is a bug, not bad input.
    let invalid = |what: String| {
        Error::internal(format!(
            "the surface complex given to the mesher is invalid: {what}"
        ))
    };
    let n = complex.vertices.len();
    if complex.triangles.is_empty() {
        return Err(Error::stage(
            "mesh",
            "the surface complex has no triangles",
            "check that the sample mask is not empty",
        ));
    }
    if n > i32::MAX as usize || complex.triangles.len() > i32::MAX as usize {
        return Err(Error::stage(
            "mesh",
            "the surface complex is too large for TetGen's 32-bit indices",
            "downscale the labels or coarsen the surface",
        ));
    }
    if let Some(p) = complex
        .vertices
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(invalid(format!("vertex {p} has a non-finite coordinate")));
    }
    for (i, t) in complex.triangles.iter().enumerate() {
        if t.vertices.iter().any(|&v| v as usize >= n) {
            return Err(invalid(format!(
                "triangle {i} refers to a vertex beyond the {n} vertices"
            )));
        }
        if t.vertices[0] == t.vertices[1]
            || t.vertices[1] == t.vertices[2]
            || t.vertices[0] == t.vertices[2]
        {
            return Err(invalid(format!("triangle {i} repeats a vertex")));
        }
    }
    let mut labels: Vec<u32> = complex
        .triangles
        .iter()
        .flat_map(|t| [t.inside, t.outside])
        .filter(|&l| l != crate::model::OUTSIDE_LABEL)
        .collect();
    labels.sort_unstable();
    labels.dedup();
    for label in labels {
        if !complex.region_seeds.iter().any(|(l, _)| *l == label) {
            return Err(invalid(format!("region {label} has no seed point")));
        }
    }
    if options.max_radius_edge_ratio.is_nan() || options.max_radius_edge_ratio < 1.0 {
        return Err(Error::parameter(
            format!(
                "radius-edge ratio {} is below 1, which TetGen cannot reach",
                options.max_radius_edge_ratio
            ),
            "use a ratio of 1.2 or more (default 1.5)",
        ));
    }
    if options.optimization_level > 10 {
        return Err(Error::parameter(
            format!(
                "optimisation level {} is beyond TetGen's 10",
                options.optimization_level
            ),
            "use a level from 0 (none) to 10 (default 2)",
        ));
    }
    if let Some(v) = options.max_tet_volume {
        if v.is_nan() || v <= 0.0 || v.is_infinite() {
            return Err(Error::parameter(
                format!("maximum tet volume {v} mm^3 is not positive"),
                "give a positive volume in mm^3",
            ));
        }
    }
    Ok(())
}

/// Reorders tets so that every signed volume is non-negative.
pub(crate) fn orient_positive(mesh: &mut TetMesh) {
    for t in 0..mesh.tets.len() {
        if mesh.tet_volume(t) < 0.0 {
            mesh.tets[t].swap(2, 3);
        }
    }
}
