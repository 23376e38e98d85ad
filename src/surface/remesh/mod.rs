//! Remeshing of the smoothed complex, patch by patch: to graded sizes (`sizing`,
//! `graded`) or to one target edge length.
//!
//! A patch is every triangle of one tag on one part of the sample boundary. Each
//! patch is remeshed on its own (graded: our remesher; uniform: CGAL isotropic
//! remeshing, through the stage's `SurfaceBackend`) with its border, the junction
//! curves, kept exactly: patches that share a curve
//! still share every vertex and edge of it, so the complex stays conforming. New
//! vertices on the sample boundary are projected back onto the analytic surface,
//! particle volumes are corrected again along the normals, and the result is checked
//! like the smoothed complex; if the check fails, the smoothed complex is kept.

use std::collections::{BTreeMap, BTreeSet};

use rayon::prelude::*;
use serde::Serialize;

use super::backend::{PatchInput, RemeshedPatch, SurfaceBackend};
use super::graded;
use super::net::{Net, Parts, VertexKind};
use super::patch::PatchTriangle;
use super::sizing::{self, SizingOptions, SizingReport};
use crate::error::Result;
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{FaceTag, SampleShape, MATRIX_LABEL, OUTSIDE_LABEL};

mod assemble;
mod options;
mod pass;
#[cfg(test)]
mod tests;
mod volume;

use assemble::{assemble, Assembled, PlacedPatch};
pub use options::{RemeshMode, RemeshOptions};
use pass::{Outcome, Pass};
use volume::{correct_volumes, keep_clear_of_sample, movable_vertices, region_volumes};

/// What remeshing did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RemeshReport {
    /// The edge length asked for and the one used (raised to 3/4 of the longest
    /// held edge, at a junction or a held vertex, which cannot be split).
    pub target_edge_length_mm: f64,
    pub used_edge_length_mm: f64,
    /// The sizing field of the graded remeshing (then the used edge length is its
    /// median), None for the uniform one.
    pub sizing: Option<SizingReport>,
    pub patches: usize,
    /// Junction-curve vertices removed by the resampling before remeshing.
    pub junction_vertices_removed: usize,
    /// 0 when every junction curve was resampled; 1 when the curves around the
    /// patches put back kept their vertices (resampling them had left a particle's
    /// volume off or triangles intersecting); 2 when no curve was resampled.
    pub junction_resampling_retries: u32,
    /// Patches put back to their smoothed triangles because their remeshed ones
    /// intersected another patch, and their tags.
    pub patches_kept_smoothed: usize,
    /// Graded patches kept smoothed only around their intersecting triangles.
    pub patches_put_back_locally: usize,
    #[serde(skip)]
    pub kept_smoothed_tags: Vec<FaceTag>,
    pub triangles_before: usize,
    pub triangles_after: usize,
    /// Interface vertices moved inward to keep clear of the sample surface: those
    /// nearer it than 0.35 of their mean edge (by at most half a voxel).
    pub vertices_kept_clear_of_sample: usize,
    /// Largest |volume - voxel volume| / voxel volume over particles, after the
    /// volume correction of the remeshed surface.
    pub max_particle_volume_error: f64,
    /// Why the remeshed complex was not kept, if it was not.
    pub failed: Option<String>,
}

pub(crate) struct Remeshed {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<PatchTriangle>,
    /// New id of every input vertex that is still there (`u32::MAX` if gone).
    pub new_ids: Vec<u32>,
    pub report: RemeshReport,
}

/// The smoothed complex the remeshing starts from.
pub(crate) struct SmoothedComplex<'a> {
    pub net: &'a Net,
    pub positions: &'a [[f64; 3]],
    pub triangles: &'a [[u32; 3]],
    /// Every region's voxel volume, which the remeshed particles keep.
    pub voxel_volume: &'a [f64],
    /// Voxel edge, mm.
    pub voxel: f64,
}

/// Remeshes `complex` as `options` ask; None when they ask for no remeshing.
pub(crate) fn remesh(
    complex: &SmoothedComplex,
    options: &RemeshOptions,
    repair: &dyn SurfaceBackend,
) -> Result<Option<Remeshed>> {
    let SmoothedComplex {
        net,
        positions,
        triangles,
        voxel_volume,
        voxel,
    } = *complex;
    let Some((target, sizing)) = options.mode.target(voxel) else {
        return Ok(None);
    };
    let (iterations, resample_junctions) = (options.iterations, options.resample_junctions);
    let triangles = patch_triangles(net, triangles);
    let triangles_before = triangles.len();
    let constrained: Vec<bool> = (0..net.len())
        .map(|v| net.kinds[v] != VertexKind::Free || net.single_tag[v].is_none())
        .collect();
    // The graded sizes, on the smoothed complex, before the curves are resampled
    // to them.
    let graded_sizes = sizing.map(|options| {
        graded_sizes(
            net,
            positions,
            &triangles,
            &constrained,
            options,
            voxel,
            resample_junctions,
        )
    });
    let pass = Pass {
        net,
        positions,
        constrained: &constrained,
        target,
        iterations,
        voxel_volume,
        voxel,
        graded_sizes: graded_sizes.as_ref(),
        repair,
        triangles_before,
    };
    if !resample_junctions {
        return Ok(Some(pass.run(triangles, 0, None)?.remeshed));
    }
    // Every curve resampled first. Where that leaves a particle's volume off or
    // triangles intersecting (a patch put back then has the collapsed curves, not
    // its smoothed triangles), the curves around the patches put back keep their
    // vertices in a second try; if that fails too, no curve is resampled.
    let size_at = |v: u32| {
        graded_sizes
            .as_ref()
            .map_or(target, |(size, _)| size[v as usize])
    };
    let mut held = vec![false; positions.len()];
    let mut previous: Option<Outcome> = None;
    for retries in 0..2 {
        let (resampled, removed) =
            super::junctions::resample(net, positions, triangles.clone(), &size_at, &held);
        let mut outcome = pass.run(resampled, removed, previous.as_ref())?;
        let report = &mut outcome.remeshed.report;
        report.junction_resampling_retries = retries;
        if report.failed.is_none() && report.max_particle_volume_error <= VOLUME_TOLERANCE {
            return Ok(Some(outcome.remeshed));
        }
        let put_back: BTreeSet<(FaceTag, Parts)> = outcome
            .keys
            .iter()
            .zip(&outcome.reverted)
            .filter(|(_, &r)| r)
            .map(|(key, _)| *key)
            .collect();
        for t in triangles
            .iter()
            .filter(|t| put_back.contains(&t.patch_key()))
        {
            for v in t.vertices {
                held[v as usize] = true;
            }
        }
        previous = Some(outcome);
    }
    // The sizes at curve vertices are then their curve edges' lengths again.
    let keep_curves = RemeshOptions {
        resample_junctions: false,
        ..options.clone()
    };
    let Some(mut remeshed) = remesh(complex, &keep_curves, repair)? else {
        unreachable!("the mode is the same");
    };
    remeshed.report.junction_resampling_retries = 2;
    Ok(Some(remeshed))
}

/// The smoothed complex's triangles (two per voxel quad) with their quad's sides,
/// tag and sample parts.
fn patch_triangles(net: &Net, triangles: &[[u32; 3]]) -> Vec<PatchTriangle> {
    triangles
        .iter()
        .enumerate()
        .map(|(t, &vertices)| {
            let q = t / 2;
            let quad = &net.quads[q];
            PatchTriangle {
                vertices,
                inside: quad.inside,
                outside: quad.outside,
                tag: quad.tag,
                parts: net.quad_parts[q],
                patch: 0,
            }
        })
        .collect()
}

/// The graded sizes at the smoothed complex's vertices, before the curves are
/// resampled to them.
fn graded_sizes(
    net: &Net,
    positions: &[[f64; 3]],
    triangles: &[PatchTriangle],
    constrained: &[bool],
    options: &SizingOptions,
    voxel: f64,
    resample_junctions: bool,
) -> (Vec<f64>, SizingReport) {
    let mut patch_ids: BTreeMap<(FaceTag, Parts), u32> = BTreeMap::new();
    for t in triangles {
        let next = patch_ids.len() as u32;
        patch_ids.entry(t.patch_key()).or_insert(next);
    }
    let patch_of: Vec<u32> = triangles
        .iter()
        .map(|t| patch_ids[&t.patch_key()])
        .collect();
    let sides: Vec<(u32, u32)> = triangles.iter().map(|t| (t.inside, t.outside)).collect();
    let flat: Vec<[u32; 3]> = triangles.iter().map(|t| t.vertices).collect();
    let on_curve = |v: usize| resample_junctions && net.kinds[v] == VertexKind::Curve;
    sizing::sizes(
        positions,
        &flat,
        &patch_of,
        &sides,
        constrained,
        &on_curve,
        options,
        voxel,
    )
}

const MAX_REVERT_ROUNDS: usize = 6;
/// Smoothed vertices within this many sizes of an intersecting triangle's are
/// held when a graded patch is put back locally.
const LOCAL_PUT_BACK_SIZES: f64 = 2.0;
/// Largest relative particle volume change remeshing may leave.
const VOLUME_TOLERANCE: f64 = 0.005;
