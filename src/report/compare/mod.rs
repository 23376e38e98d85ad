//! `compare`: two tet meshes of one sample (from any workflow) held against each
//! other. Particles are matched by overlap on a common grid; interfaces are compared
//! by distance, sampled on one and measured to the other's triangles; volumes,
//! centroids and tet quality come from the tets themselves.

use std::collections::HashMap;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::model::mesh_math::{bounding_box, cross, dot, sub};
use crate::model::TetMesh;
use crate::shared::raster::CellGrid;
use crate::shared::tet_shape::dihedral_range;

mod interface_distance;
mod matching;
mod particles;

use interface_distance::interface_distance;
use matching::{classify, matched_pairs, Overlaps};
use particles::{face_map, find_particles, rasterise, side, FaceSides, Particles};

/// How particles are found in a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ParticleSplit {
    /// Each non-matrix region is a particle, unless the mesh has only one: then its
    /// connected pieces are (a mesh that puts every aggregate in one region, as the
    /// seed's MATLAB workflow does).
    Auto,
    /// Each face-connected piece of a non-matrix region is a particle.
    Components,
    /// Each non-matrix region is a particle.
    Regions,
}

/// Parameters of [`compare`].
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Edge of the common grid's cells in mm; `None`: the longest side of the two
    /// meshes' bounding box over 160.
    pub grid_step_mm: Option<f64>,
    /// Least intersection over union for two particles to count as matched 1:1.
    pub min_iou: f64,
    pub split: ParticleSplit,
    /// B's coordinates are multiplied by this, then `offset_b_mm` is added: for a
    /// mesh in other units (1000 for metres, the voxel size for voxel units) or frame.
    pub scale_b: f64,
    pub offset_b_mm: [f64; 3],
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            grid_step_mm: None,
            min_iou: 0.5,
            split: ParticleSplit::Auto,
            scale_b: 1.0,
            offset_b_mm: [0.0; 3],
        }
    }
}

/// Bin edges (degrees) of the minimum-dihedral histograms.
pub const DIHEDRAL_BINS: [f64; 10] = [0.0, 1.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0];

/// One mesh as `compare` sees it.
#[derive(Debug, Clone, Serialize)]
pub struct MeshSide {
    pub nodes: usize,
    pub tets: usize,
    pub regions: usize,
    /// The region taken as matrix: the one named `matrix`, else the largest.
    pub matrix_region: u32,
    pub matrix_region_name: String,
    /// Whether particles are the connected pieces of regions.
    pub particles_from_components: bool,
    pub particles: usize,
    /// Bounding box (B's after `scale_b` and `offset_b_mm`).
    pub bbox_min_mm: [f64; 3],
    pub bbox_max_mm: [f64; 3],
    pub volume_mm3: f64,
    /// Particle volume over total volume.
    pub aggregate_fraction: f64,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    /// Tets per bin of [`DIHEDRAL_BINS`] (the last bin is open).
    pub min_dihedral_histogram: Vec<usize>,
}

/// A particle of A matched 1:1 with one of B.
#[derive(Debug, Clone, Serialize)]
pub struct ParticlePair {
    /// Region ids (and, for particles split by connectivity, piece numbers from 0).
    pub region_a: u32,
    pub piece_a: u32,
    pub region_b: u32,
    pub piece_b: u32,
    pub volume_a_mm3: f64,
    pub volume_b_mm3: f64,
    /// (B - A) / A.
    pub volume_difference: f64,
    pub centroid_distance_mm: f64,
    pub iou: f64,
}

/// How the particles of one side relate to the other's.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MatchCounts {
    /// Matched 1:1 (mutual best overlap, IoU at least `min_iou`).
    pub matched: usize,
    /// Whose larger part lies in a particle of the other mesh that also holds the
    /// larger part of another of this side's particles.
    pub merged: usize,
    /// Holding the larger part of two or more of the other mesh's particles.
    pub split: usize,
    /// None of the above (mostly matrix in the other mesh, or a poor overlap).
    pub unmatched: usize,
}

/// Distances between the two meshes' interfaces (faces between matrix and
/// particles and between particles), in mm.
#[derive(Debug, Clone, Serialize)]
pub struct InterfaceDistance {
    pub hausdorff_mm: f64,
    /// Area-weighted mean, averaged over the two directions.
    pub mean_mm: f64,
    pub a_to_b_max_mm: f64,
    pub b_to_a_max_mm: f64,
    pub a_to_b_mean_mm: f64,
    pub b_to_a_mean_mm: f64,
    pub samples_a: usize,
    pub samples_b: usize,
}

/// The result of [`compare`]; its top-level fields are the keys scripts read.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Share of A's particles matched 1:1 in B.
    pub matched_fraction: f64,
    pub aggregate_fraction_a: f64,
    pub aggregate_fraction_b: f64,
    /// `None` when the frames differ (see `frames_differ`): not measured.
    pub interface_hausdorff_mm: Option<f64>,
    pub interface_mean_mm: Option<f64>,
    /// (B - A) / A of the total volume.
    pub total_volume_difference: f64,
    /// Of matched pairs: the median and largest |volume difference|, centroid
    /// distance, and the median and smallest IoU.
    pub median_abs_volume_difference: f64,
    pub max_abs_volume_difference: f64,
    pub median_centroid_distance_mm: f64,
    pub max_centroid_distance_mm: f64,
    pub median_iou: f64,
    pub min_iou: f64,
    /// IoU of the union of all particles (the aggregate phase) on the grid.
    pub aggregate_iou: f64,
    pub grid_step_mm: f64,
    /// The two meshes' bounding boxes share less than half of the smaller one: they
    /// are likely in different units or frames (see `scale_b`, `offset_b_mm`).
    pub frames_differ: bool,
    pub a: MeshSide,
    pub b: MeshSide,
    pub matches_a: MatchCounts,
    pub matches_b: MatchCounts,
    pub interface: Option<InterfaceDistance>,
    pub pairs: Vec<ParticlePair>,
    pub dihedral_bins_deg: Vec<f64>,
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Whether two boxes share less than half of the smaller one's volume.
fn boxes_differ(a: ([f64; 3], [f64; 3]), b: ([f64; 3], [f64; 3])) -> bool {
    let volume =
        |lo: [f64; 3], hi: [f64; 3]| (0..3).map(|k| (hi[k] - lo[k]).max(0.0)).product::<f64>();
    let shared = volume(
        [0, 1, 2].map(|k| a.0[k].max(b.0[k])),
        [0, 1, 2].map(|k| a.1[k].min(b.1[k])),
    );
    shared < 0.5 * volume(a.0, a.1).min(volume(b.0, b.1))
}

/// The options' own checks, before any work.
fn validate(options: &CompareOptions) -> Result<()> {
    if !(options.scale_b > 0.0 && options.scale_b.is_finite())
        || options.offset_b_mm.iter().any(|c| !c.is_finite())
    {
        return Err(Error::parameter(
            format!(
                "B's scale {} and offset {:?} mm are not a positive factor and finite numbers",
                options.scale_b, options.offset_b_mm
            ),
            "give e.g. a scale of 1000 for a mesh in metres",
        ));
    }
    if !(options.min_iou > 0.0 && options.min_iou <= 1.0) {
        return Err(Error::parameter(
            format!(
                "the least IoU for a match, {}, is not in (0, 1]",
                options.min_iou
            ),
            "give e.g. 0.5",
        ));
    }
    Ok(())
}

/// The grid both meshes are rasterised on: their joint bounding box in cells of
/// `step_mm` (default: a 160th of its longest side).
fn common_grid(a: &TetMesh, b: &TetMesh, step_mm: Option<f64>) -> Result<CellGrid> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in a.points.iter().chain(&b.points) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let longest = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let step = step_mm.unwrap_or(longest / 160.0);
    if !(step > 0.0 && step.is_finite()) {
        return Err(Error::parameter(
            format!("grid step {step} mm is not positive"),
            "give a grid step in mm, e.g. 0.25",
        ));
    }
    let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / step).ceil() as usize).max(1));
    let cells = dims.iter().product::<usize>();
    if cells > 1 << 30 {
        return Err(Error::parameter(
            format!("a grid step of {step} mm makes {cells} cells"),
            "give a coarser grid step",
        ));
    }
    Ok(CellGrid {
        min: lo,
        step,
        dims,
    })
}

/// Holds mesh `b` against mesh `a` (see the module's description).
pub fn compare(a: &TetMesh, b: &TetMesh, options: &CompareOptions) -> Result<Comparison> {
    validate(options)?;
    let moved;
    let b = if options.scale_b != 1.0 || options.offset_b_mm != [0.0; 3] {
        let mut m = b.clone();
        for p in &mut m.points {
            *p = [0, 1, 2].map(|k| p[k] * options.scale_b + options.offset_b_mm[k]);
        }
        moved = m;
        &moved
    } else {
        b
    };
    let faces_a = face_map(a);
    let faces_b = face_map(b);
    let pa = find_particles(a, options.split, &faces_a);
    let pb = find_particles(b, options.split, &faces_b);

    let grid = common_grid(a, b, options.grid_step_mm)?;
    let step = grid.step;
    let grid_a = rasterise(&grid, a, &pa);
    let grid_b = rasterise(&grid, b, &pb);
    let overlaps = Overlaps::new(&grid_a, &grid_b, pa.keys.len(), pb.keys.len());
    let (agg_shared, agg_union) =
        grid_a
            .iter()
            .zip(&grid_b)
            .fold((0u64, 0u64), |(s, u), (&x, &y)| {
                (
                    s + u64::from(x >= 2 && y >= 2),
                    u + u64::from(x >= 2 || y >= 2),
                )
            });

    let best_a = overlaps.best(true);
    let best_b = overlaps.best(false);
    let (pairs, matched_a, matched_b) =
        matched_pairs(&overlaps, &best_a, &best_b, (&pa, &pb), options.min_iou);
    let matches_a = classify(
        &best_a,
        &best_b,
        &overlaps.size_a,
        &overlaps.size_b,
        &matched_a,
    );
    let matches_b = classify(
        &best_b,
        &best_a,
        &overlaps.size_b,
        &overlaps.size_a,
        &matched_b,
    );

    let side_a = side(a, &pa);
    let side_b = side(b, &pb);
    let frames_differ = boxes_differ(
        (side_a.bbox_min_mm, side_a.bbox_max_mm),
        (side_b.bbox_min_mm, side_b.bbox_max_mm),
    );
    // Distances between meshes in different frames measure the frames, not the
    // interfaces (and take long): left out.
    let interface =
        (!frames_differ).then(|| interface_distance((a, &pa, &faces_a), (b, &pb, &faces_b), step));

    let mut vol: Vec<f64> = pairs.iter().map(|p| p.volume_difference.abs()).collect();
    let mut dist: Vec<f64> = pairs.iter().map(|p| p.centroid_distance_mm).collect();
    let mut ious: Vec<f64> = pairs.iter().map(|p| p.iou).collect();
    Ok(Comparison {
        matched_fraction: if pa.keys.is_empty() {
            1.0
        } else {
            matches_a.matched as f64 / pa.keys.len() as f64
        },
        aggregate_fraction_a: side_a.aggregate_fraction,
        aggregate_fraction_b: side_b.aggregate_fraction,
        interface_hausdorff_mm: interface.as_ref().map(|i| i.hausdorff_mm),
        interface_mean_mm: interface.as_ref().map(|i| i.mean_mm),
        total_volume_difference: (side_b.volume_mm3 - side_a.volume_mm3) / side_a.volume_mm3,
        max_abs_volume_difference: vol.iter().copied().fold(0.0, f64::max),
        median_abs_volume_difference: median(&mut vol),
        max_centroid_distance_mm: dist.iter().copied().fold(0.0, f64::max),
        median_centroid_distance_mm: median(&mut dist),
        min_iou: ious
            .iter()
            .copied()
            .fold(if ious.is_empty() { 0.0 } else { 1.0 }, f64::min),
        median_iou: median(&mut ious),
        aggregate_iou: if agg_union > 0 {
            agg_shared as f64 / agg_union as f64
        } else {
            1.0
        },
        grid_step_mm: step,
        frames_differ,
        a: side_a,
        b: side_b,
        matches_a,
        matches_b,
        interface,
        pairs,
        dihedral_bins_deg: DIHEDRAL_BINS.to_vec(),
    })
}
