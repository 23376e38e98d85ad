//! The summary of a mesh job: counts at every stage, quality, volumes, tags, times.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Labelled, LabellingReport};
use crate::labelling::PoreMode;
use crate::mesh::{mesh_quality, ImproveReport, MeshQuality, RegionBody};
use crate::model::{Grid, LabelVolume, TetMesh, MATRIX_LABEL};
use crate::surface::ComplexCheck;
use crate::surface::{ItzReport, SurfaceReport};

/// Seconds spent in one stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
    /// The largest resident memory of the process, or of a TetGen or CGAL child,
    /// from its start to the stage's end, MB (None where the system does not say):
    /// a stage's own peak where it is the largest so far.
    pub peak_mb: Option<f64>,
}

impl StageTime {
    /// `stage`, which took `seconds` and has just ended.
    pub fn ended(stage: impl Into<String>, seconds: f64) -> StageTime {
        StageTime {
            stage: stage.into(),
            seconds,
            peak_mb: crate::shared::memory::peak_resident_bytes().map(|b| b as f64 / 1e6),
        }
    }
}

/// Reading the scan's file: its size and how long it took.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct ReadTime {
    pub megabytes: f64,
    pub seconds: f64,
    pub megabytes_per_second: f64,
}

/// Per region: volume in the label image and in the mesh.
#[derive(Debug, Clone, Serialize)]
pub struct RegionVolume {
    pub id: u32,
    pub name: String,
    pub voxel_volume_mm3: f64,
    pub mesh_volume_mm3: f64,
}

/// The distribution of per-particle relative volume errors |mesh - voxels| / voxels.
#[derive(Debug, Clone, Default, Serialize)]
pub struct VolumeErrors {
    pub median: f64,
    pub p90: f64,
    pub worst: f64,
    /// The region with the worst error (0 when there is no particle).
    pub worst_region: u32,
}

impl VolumeErrors {
    fn of<'a>(regions: impl Iterator<Item = &'a RegionVolume>) -> VolumeErrors {
        let mut errors: Vec<(f64, u32)> = regions
            .filter(|r| r.id > MATRIX_LABEL && r.voxel_volume_mm3 > 0.0)
            .map(|r| {
                (
                    (r.mesh_volume_mm3 - r.voxel_volume_mm3).abs() / r.voxel_volume_mm3,
                    r.id,
                )
            })
            .collect();
        if errors.is_empty() {
            return VolumeErrors::default();
        }
        errors.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let at = |q: f64| errors[(q * (errors.len() - 1) as f64).round() as usize].0;
        let (worst, worst_region) = errors[errors.len() - 1];
        VolumeErrors {
            median: at(0.5),
            p90: at(0.9),
            worst,
            worst_region,
        }
    }
}

/// The pores, when they are a phase of their own (holes or regions).
#[derive(Debug, Clone, Serialize)]
pub struct PoreSummary {
    pub mode: PoreMode,
    /// Pores labelled (above the pore cutoff).
    pub labelled: usize,
    /// Pores present in the mesh: as a region, or as a hole.
    pub meshed: usize,
    /// Pore volume over the sample's (mesh and holes), and in the labels.
    pub volume_fraction: f64,
    pub label_volume_fraction: f64,
    /// How far each pore's volume in the mesh (its region, or the hole it leaves) is
    /// from its voxel volume.
    pub volume_errors: VolumeErrors,
    /// Each pore: voxel volume and mesh (region or hole) volume.
    pub volumes: Vec<RegionVolume>,
}

/// Everything the job measured, written as the JSON summary.
#[derive(Debug, Clone, Serialize)]
pub struct MeshSummary {
    /// The scan file meshed (None: a scan given in memory).
    pub scan: Option<std::path::PathBuf>,
    /// Reading it, to f32 values (None: a scan given in memory).
    pub read: Option<ReadTime>,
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
    /// Tets of cavities the surfaces sealed off, which no region seed reached: they
    /// took the label their faces give.
    pub pocket_tets_relabelled: usize,
    /// What the sliver removal after the mesher did.
    pub improvement: ImproveReport,
    pub quality: MeshQuality,
    pub sample_volume_mm3: f64,
    pub mesh_volume_mm3: f64,
    pub aggregate_volume_fraction: f64,
    /// The same fraction in the labels that were meshed.
    pub label_aggregate_volume_fraction: f64,
    /// How far each particle's mesh volume is from its voxel volume.
    pub particle_volume_errors: VolumeErrors,
    /// None: pores are matrix.
    pub pores: Option<PoreSummary>,
    pub region_volumes: Vec<RegionVolume>,
    /// Every particle's and pore's boundary in the mesh: one closed manifold body
    /// and its genus, or where it is not one.
    pub region_bodies: Vec<RegionBody>,
    pub face_tags: Vec<(u32, String)>,
    /// None: no ITZ was asked for.
    pub itz: Option<ItzSummary>,
    pub timings: Vec<StageTime>,
    /// The job's parameters as a job file (TOML).
    pub parameters: String,
    /// What the HTML report draws beyond this summary (None: `export.report` off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub figures: Option<crate::report::Figures>,
}

/// The reports of the stages after labelling.
pub(super) struct MeshStages {
    pub surface_stage: SurfaceReport,
    pub surface: ComplexCheck,
    pub pocket_tets_relabelled: usize,
    pub improvement: ImproveReport,
    /// With pores as holes: each pore's hole volume (mm^3).
    pub pore_holes: Option<BTreeMap<u32, f64>>,
    /// The ITZ the surface stage added, if asked for.
    pub itz: Option<ItzReport>,
}

pub(super) fn summarize(
    labelled: &Labelled,
    meshed_labels: &LabelVolume,
    mesh: &TetMesh,
    stages: MeshStages,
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
    let first_pore = labelled.first_pore_label();
    let itz_label = mesh.tags.itz();
    // The ITZ's label comes after every pore's: neither pore nor particle.
    let is_pore = |l: u32| first_pore.is_some_and(|f| l >= f) || Some(l) == itz_label;
    let particles_meshed = region_volumes
        .iter()
        .filter(|r| r.id > MATRIX_LABEL && !is_pore(r.id) && r.mesh_volume_mm3 > 0.0)
        .count();
    let pore_volumes = pore_volumes(labelled, &stages, &mesh_volume, &voxel_count, vv);
    let hole_volume: f64 = stages.pore_holes.iter().flat_map(|h| h.values()).sum();
    let mesh_volume_total: f64 = mesh_volume.iter().sum();
    let sample_volume_meshed = mesh_volume_total + hole_volume;
    let label_pores: u64 = labelled
        .measures
        .pores
        .iter()
        .map(|m| voxel_count.get(m.label as usize).copied().unwrap_or(0))
        .sum();
    let label_sample: u64 = voxel_count.iter().skip(MATRIX_LABEL as usize).sum();
    let label_particles =
        label_sample - label_pores - voxel_count.get(MATRIX_LABEL as usize).copied().unwrap_or(0);
    let particle_volume: f64 = region_volumes
        .iter()
        .filter(|r| r.id > MATRIX_LABEL && !is_pore(r.id))
        .map(|r| r.mesh_volume_mm3)
        .sum();
    let pores = labelled.report.labels.pores.is_some().then(|| PoreSummary {
        mode: if stages.pore_holes.is_some() {
            PoreMode::Void
        } else {
            PoreMode::Region
        },
        labelled: pore_volumes.len(),
        meshed: pore_volumes
            .iter()
            .filter(|p| p.mesh_volume_mm3 > 0.0)
            .count(),
        volume_fraction: pore_volumes.iter().map(|p| p.mesh_volume_mm3).sum::<f64>()
            / sample_volume_meshed.max(f64::MIN_POSITIVE),
        label_volume_fraction: label_pores as f64 / label_sample.max(1) as f64,
        volume_errors: VolumeErrors::of(pore_volumes.iter()),
        volumes: pore_volumes,
    });
    MeshSummary {
        scan: None,
        read: None,
        grid: labelled.labels.grid,
        labelling: labelled.report.clone(),
        particles_in: labelled.measures.particles.len(),
        particles_meshed,
        downscale: downscale.max(1),
        surface_stage: stages.surface_stage,
        surface: stages.surface,
        nodes: mesh.points.len(),
        tets: mesh.tets.len(),
        boundary_faces: mesh.faces.len(),
        regions: region_volumes.len(),
        pocket_tets_relabelled: stages.pocket_tets_relabelled,
        improvement: stages.improvement,
        quality: mesh_quality(mesh),
        sample_volume_mm3: labelled.report.imaging.sample.volume(),
        mesh_volume_mm3: mesh_volume_total,
        aggregate_volume_fraction: particle_volume / sample_volume_meshed.max(f64::MIN_POSITIVE),
        label_aggregate_volume_fraction: label_particles as f64 / label_sample.max(1) as f64,
        particle_volume_errors: VolumeErrors::of(region_volumes.iter().filter(|r| !is_pore(r.id))),
        pores,
        region_volumes,
        region_bodies: crate::mesh::region_bodies(mesh),
        face_tags: mesh.tags.faces.clone(),
        itz: stages.itz.map(|layer| ItzSummary::of(mesh, layer)),
        timings,
        parameters: String::new(),
        figures: None,
    }
}

/// Each pore's voxel volume and its volume in the mesh: its region's, or with
/// pores as holes the hole it leaves.
fn pore_volumes(
    labelled: &Labelled,
    stages: &MeshStages,
    mesh_volume: &[f64],
    voxel_count: &[u64],
    vv: f64,
) -> Vec<RegionVolume> {
    labelled
        .measures
        .pores
        .iter()
        .map(|m| {
            let in_mesh = match &stages.pore_holes {
                Some(holes) => holes.get(&m.label).copied().unwrap_or(0.0),
                None => mesh_volume.get(m.label as usize).copied().unwrap_or(0.0),
            };
            RegionVolume {
                id: m.label,
                name: format!("pore_{}", m.label),
                voxel_volume_mm3: voxel_count.get(m.label as usize).copied().unwrap_or(0) as f64
                    * vv,
                mesh_volume_mm3: in_mesh,
            }
        })
        .collect()
}

/// The ITZ: the layer the surface stage built, and its tets in the mesh, which are
/// flat where the layer is thinner than the elements around it and so are kept
/// out of the quality bound (`quality` is that of every other tet).
#[derive(Debug, Clone, Serialize)]
pub struct ItzSummary {
    #[serde(flatten)]
    pub layer: ItzReport,
    pub tets: usize,
    pub mesh_volume_mm3: f64,
    /// The mesh volume against the thickness times the mean of the layer's two
    /// areas, relative.
    pub volume_error: f64,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
}

impl ItzSummary {
    fn of(mesh: &TetMesh, layer: ItzReport) -> ItzSummary {
        let label = mesh.tags.itz();
        let mut summary = ItzSummary {
            tets: 0,
            mesh_volume_mm3: 0.0,
            volume_error: 0.0,
            min_dihedral_deg: f64::INFINITY,
            max_dihedral_deg: 0.0,
            layer,
        };
        for (t, tet) in mesh.tets.iter().enumerate() {
            if Some(mesh.tet_region[t]) != label {
                continue;
            }
            summary.tets += 1;
            summary.mesh_volume_mm3 += mesh.tet_volume(t);
            let (lo, hi) = crate::mesh::dihedral_range(tet.map(|v| mesh.points[v as usize]));
            summary.min_dihedral_deg = summary.min_dihedral_deg.min(lo);
            summary.max_dihedral_deg = summary.max_dihedral_deg.max(hi);
        }
        summary.volume_error = summary.mesh_volume_mm3
            / summary.layer.expected_volume_mm3.max(f64::MIN_POSITIVE)
            - 1.0;
        summary
    }
}
