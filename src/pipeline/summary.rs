//! The summary of a mesh job: counts at every stage, quality, volumes, tags, times.

use serde::Serialize;

use super::{Labelled, LabellingReport};
use crate::mesh::{mesh_quality, MeshQuality};
use crate::model::{Grid, LabelVolume, TetMesh, MATRIX_LABEL};
use crate::repair::ComplexCheck;
use crate::surface::SurfaceReport;

/// Seconds spent in one stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// Per region: volume in the label image and in the mesh.
#[derive(Debug, Clone, Serialize)]
pub struct RegionVolume {
    pub id: u32,
    pub name: String,
    pub voxel_volume_mm3: f64,
    pub mesh_volume_mm3: f64,
}

/// Everything the job measured, written as the JSON summary.
#[derive(Debug, Clone, Serialize)]
pub struct MeshSummary {
    pub grid: Grid,
    #[serde(flatten)]
    pub labelling: LabellingReport,
    /// Particles that went into surface extraction (after sieving).
    pub particles_in: usize,
    /// Particles present as a region of their own in the mesh.
    pub particles_meshed: usize,
    pub downscale: usize,
    /// What extraction and smoothing did.
    pub surface_stage: SurfaceReport,
    /// The final checks of the complex that went to TetGen.
    pub surface: ComplexCheck,
    pub nodes: usize,
    pub tets: usize,
    pub boundary_faces: usize,
    pub regions: usize,
    pub quality: MeshQuality,
    pub sample_volume_mm3: f64,
    pub mesh_volume_mm3: f64,
    pub aggregate_volume_fraction: f64,
    pub region_volumes: Vec<RegionVolume>,
    pub face_tags: Vec<(u32, String)>,
    pub timings: Vec<StageTime>,
}

pub(super) fn summarize(
    labelled: &Labelled,
    meshed_labels: &LabelVolume,
    mesh: &TetMesh,
    surface_stage: SurfaceReport,
    surface: ComplexCheck,
    downscale: usize,
    timings: Vec<StageTime>,
) -> MeshSummary {
    let max_id = mesh.tet_region.iter().copied().max().unwrap_or(0) as usize;
    let mut mesh_volume = vec![0.0f64; max_id + 1];
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        mesh_volume[r as usize] += mesh.tet_volume(t);
    }
    let vv = meshed_labels.grid.voxel_volume();
    let mut voxel_count =
        vec![0u64; max_id.max(meshed_labels.data.iter().copied().max().unwrap_or(0) as usize) + 1];
    meshed_labels
        .data
        .iter()
        .for_each(|&l| voxel_count[l as usize] += 1);
    let region_volumes: Vec<RegionVolume> = mesh
        .tags
        .regions
        .iter()
        .map(|(id, name)| RegionVolume {
            id: *id,
            name: name.clone(),
            voxel_volume_mm3: voxel_count[*id as usize] as f64 * vv,
            mesh_volume_mm3: mesh_volume.get(*id as usize).copied().unwrap_or(0.0),
        })
        .collect();
    let particles_meshed = region_volumes
        .iter()
        .filter(|r| r.id > MATRIX_LABEL && r.mesh_volume_mm3 > 0.0)
        .count();
    let mesh_volume_total: f64 = mesh_volume.iter().sum();
    let particle_volume: f64 = region_volumes
        .iter()
        .filter(|r| r.id > MATRIX_LABEL)
        .map(|r| r.mesh_volume_mm3)
        .sum();
    MeshSummary {
        grid: labelled.labels.grid,
        labelling: labelled.report.clone(),
        particles_in: labelled.measures.len(),
        particles_meshed,
        downscale: downscale.max(1),
        surface_stage,
        surface,
        nodes: mesh.points.len(),
        tets: mesh.tets.len(),
        boundary_faces: mesh.faces.len(),
        regions: region_volumes.len(),
        quality: mesh_quality(mesh),
        sample_volume_mm3: labelled.report.imaging.sample.volume(),
        mesh_volume_mm3: mesh_volume_total,
        aggregate_volume_fraction: particle_volume / mesh_volume_total.max(f64::MIN_POSITIVE),
        region_volumes,
        face_tags: mesh.tags.faces.clone(),
        timings,
    }
}
