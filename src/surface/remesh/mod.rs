//! Remeshing of the smoothed complex, patch by patch: to graded sizes (`sizing`,
//! `graded`) or to one target edge length.
//!
//! A patch is every triangle of one tag on one part of the sample boundary. Each
//! patch is remeshed on its own (graded: our remesher; uniform: CGAL isotropic
//! remeshing, through the stage's `SurfaceRepair`) with its border, the junction
//! curves, kept exactly: patches that share a curve
//! still share every vertex and edge of it, so the complex stays conforming. New
//! vertices on the sample boundary are projected back onto the analytic surface,
//! particle volumes are corrected again along the normals, and the result is checked
//! like the smoothed complex; if the check fails, the smoothed complex is kept.

use std::collections::{BTreeMap, BTreeSet};

use rayon::prelude::*;
use serde::Serialize;

use super::graded;
use super::net::{Net, Parts, VertexKind};
use super::patch::PatchTriangle;
use super::sizing::{self, SizingReport};
use crate::error::Result;
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{
    FaceTag, PatchInput, RemeshedPatch, SampleShape, SurfaceRepair, MATRIX_LABEL, OUTSIDE_LABEL,
};

mod assemble;
mod options;
#[cfg(test)]
mod tests;
mod volume;

use assemble::{assemble, Assembled, PlacedPatch};
pub use options::{RemeshMode, RemeshOptions};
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
    repair: &dyn SurfaceRepair,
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
    let triangles: Vec<PatchTriangle> = triangles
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
        .collect();
    let triangles_before = triangles.len();
    let constrained: Vec<bool> = (0..net.len())
        .map(|v| net.kinds[v] != VertexKind::Free || net.single_tag[v].is_none())
        .collect();
    // The graded sizes, on the smoothed complex, before the curves are resampled
    // to them.
    let graded_sizes = sizing.map(|options| {
        let mut patch_ids: BTreeMap<(FaceTag, Parts), u32> = BTreeMap::new();
        for t in &triangles {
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
            &constrained,
            &on_curve,
            options,
            voxel,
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

/// What every remeshing pass shares.
struct Pass<'a> {
    net: &'a Net,
    positions: &'a [[f64; 3]],
    constrained: &'a [bool],
    target: f64,
    iterations: u32,
    voxel_volume: &'a [f64],
    voxel: f64,
    graded_sizes: Option<&'a (Vec<f64>, SizingReport)>,
    repair: &'a dyn SurfaceRepair,
    triangles_before: usize,
}

/// One pass's result, and what the next pass may reuse: a patch whose input is
/// the same (same vertices, triangles, held vertices, edge length) remeshes the
/// same, so it is not remeshed again.
struct Outcome {
    remeshed: Remeshed,
    keys: Vec<(FaceTag, Parts)>,
    reverted: Vec<bool>,
    used: f64,
    inputs: Vec<PatchInput>,
    globals: Vec<Vec<u32>>,
    results: Vec<PlacedPatch>,
}

impl Pass<'_> {
    /// Remeshes every patch of `triangles`, then puts patches back to these
    /// triangles until nothing intersects and every particle's volume is kept.
    fn run(
        &self,
        triangles: Vec<PatchTriangle>,
        junction_vertices_removed: usize,
        previous: Option<&Outcome>,
    ) -> Result<Outcome> {
        let (net, positions, constrained) = (self.net, self.positions, self.constrained);
        let (target, iterations, voxel_volume) = (self.target, self.iterations, self.voxel_volume);
        let triangles_before = self.triangles_before;
        // Held edges (junctions, and every edge at a held vertex) cannot be split: the
        // target may not be below 3/4 of the longest, or CGAL's refinement may not end.
        let longest_held = triangles
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t.vertices[k], t.vertices[(k + 1) % 3])))
            .filter(|&(a, b)| constrained[a as usize] || constrained[b as usize])
            .map(|(a, b)| norm(sub(positions[a as usize], positions[b as usize])))
            .fold(0.0, f64::max);
        let mut used = target.max(0.76 * longest_held);
        if let Some((_, report)) = self.graded_sizes {
            used = report.median_mm;
        }
        let mut patches: BTreeMap<(FaceTag, Parts), Vec<usize>> = BTreeMap::new();
        for (t, tri) in triangles.iter().enumerate() {
            patches.entry(tri.patch_key()).or_default().push(t);
        }
        let patch_list: Vec<(&(FaceTag, Parts), &Vec<usize>)> = patches.iter().collect();
        let keys: Vec<(FaceTag, Parts)> = patches.keys().copied().collect();
        // Per patch: its vertices in a local numbering, and the global id of each.
        let (inputs, globals): (Vec<PatchInput>, Vec<Vec<u32>>) = patch_list
            .par_iter()
            .map(|(_, members)| {
                let mut local: BTreeMap<u32, u32> = BTreeMap::new();
                let mut global = Vec::new();
                let mut tris = Vec::with_capacity(members.len());
                for &t in members.iter() {
                    tris.push(triangles[t].vertices.map(|v| {
                        *local.entry(v).or_insert_with(|| {
                            global.push(v);
                            global.len() as u32 - 1
                        })
                    }));
                }
                let pts: Vec<[f64; 3]> = global.iter().map(|&v| positions[v as usize]).collect();
                let fixed: Vec<bool> = global.iter().map(|&v| constrained[v as usize]).collect();
                let input = PatchInput {
                    points: pts,
                    triangles: tris,
                    fixed,
                };
                (input, global)
            })
            .unzip();
        let reusable = |p: usize| {
            previous.is_some_and(|o| {
                o.keys == keys
                    && o.used == used
                    && o.inputs[p] == inputs[p]
                    && o.globals[p] == globals[p]
            })
        };
        let fresh: Vec<usize> = (0..inputs.len()).filter(|&p| !reusable(p)).collect();
        let remeshed: Vec<RemeshedPatch> = match self.graded_sizes {
            None => {
                let fresh_inputs: Vec<PatchInput> =
                    fresh.iter().map(|&p| inputs[p].clone()).collect();
                self.repair
                    .remesh_patches(&fresh_inputs, used, iterations)?
            }
            Some((size, _)) => fresh
                .par_iter()
                .map(|&p| {
                    let input = &inputs[p];
                    let local: Vec<f64> = globals[p].iter().map(|&v| size[v as usize]).collect();
                    graded::remesh_patch(
                        &input.points,
                        &input.triangles,
                        &input.fixed,
                        &local,
                        iterations,
                    )
                })
                .collect(),
        };
        let mut fresh_results = fresh.iter().zip(remeshed).map(|(&p, mut remeshed)| {
            super::caps::flip_caps(&remeshed.points, &mut remeshed.triangles);
            PlacedPatch {
                remeshed,
                globals: globals[p].clone(),
            }
        });
        let results: Vec<PlacedPatch> = (0..inputs.len())
            .map(|p| match previous {
                Some(o) if reusable(p) => o.results[p].clone(),
                _ => fresh_results.next().expect("one result per fresh patch"),
            })
            .collect();
        // Patches whose remeshed triangles intersect another's go back to their
        // smoothed triangles (their borders are the same, so the complex stays
        // conforming), round by round, until the check passes.
        let mut reverted = vec![false; patch_list.len()];
        // Graded patches go back to their smoothed triangles only around the
        // triangles that intersect at first (remeshed again with the smoothed
        // vertices there held); all of a patch only if that still intersects.
        let mut placed = results.clone();
        let mut put_back_locally = vec![false; patch_list.len()];
        // Patches put back that still intersect: the volume correction pushed their
        // smoothed vertices into a neighbour, so it leaves them alone from then on.
        let mut frozen = vec![false; patch_list.len()];
        let report_of = |reverted: &[bool], put_back_locally: &[bool]| RemeshReport {
            target_edge_length_mm: target,
            used_edge_length_mm: used,
            sizing: self.graded_sizes.map(|(_, report)| report.clone()),
            patches: patch_list.len(),
            junction_vertices_removed,
            junction_resampling_retries: 0,
            patches_kept_smoothed: reverted.iter().filter(|&&r| r).count(),
            patches_put_back_locally: put_back_locally
                .iter()
                .zip(reverted)
                .filter(|(&l, &r)| l && !r)
                .count(),
            kept_smoothed_tags: Vec::new(),
            triangles_before,
            triangles_after: triangles_before,
            vertices_kept_clear_of_sample: 0,
            max_particle_volume_error: f64::NAN,
            failed: None,
        };
        let mut accepted = None;
        for round in 0..=MAX_REVERT_ROUNDS {
            let assembled = assemble(
                net,
                positions,
                constrained,
                &triangles,
                &patch_list,
                &placed,
                &reverted,
            );
            let Assembled {
                positions: mut out_positions,
                fixed,
                triangles: out_triangles,
                mut new_ids,
            } = assembled;
            new_ids.truncate(positions.len());
            let movable = movable_vertices(out_positions.len(), &fixed, &out_triangles, &frozen);
            let (clearance, kept_clear) = keep_clear_of_sample(
                &mut out_positions,
                &out_triangles,
                &movable,
                net.shape.as_ref(),
                self.voxel,
            );
            correct_volumes(
                &mut out_positions,
                &out_triangles,
                &movable,
                &clearance,
                voxel_volume,
                net.shape.as_ref(),
            );
            let flat: Vec<[u32; 3]> = out_triangles.iter().map(|t| t.vertices).collect();
            let mut bad = self.repair.offending_triangles(&out_positions, &flat)?;
            bad.extend(
                flat.iter()
                    .enumerate()
                    .filter(|(_, t)| t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
                    .map(|(i, _)| i as u32),
            );
            let volumes = region_volumes(&out_positions, &out_triangles, voxel_volume.len());
            let volume_error = |l: usize| (volumes[l] - voxel_volume[l]).abs() / voxel_volume[l];
            if bad.is_empty() {
                // A particle whose volume the correction could not restore (its movable
                // vertices were all frozen, or it has none: a particle inside another)
                // gets its smoothed patches back.
                let off: Vec<bool> = (0..voxel_volume.len())
                    .map(|l| {
                        l > MATRIX_LABEL as usize
                            && voxel_volume[l] > 0.0
                            && volume_error(l) > VOLUME_TOLERANCE
                    })
                    .collect();
                let to_revert: BTreeSet<usize> = out_triangles
                    .iter()
                    .filter(|t| off[t.inside as usize] || off[t.outside as usize])
                    .map(|t| t.patch as usize)
                    .filter(|&p| !reverted[p])
                    .collect();
                if !to_revert.is_empty() && round < MAX_REVERT_ROUNDS {
                    for p in to_revert {
                        reverted[p] = true;
                    }
                    continue;
                }
                let max_particle_volume_error = (2..voxel_volume.len())
                    .filter(|&l| voxel_volume[l] > 0.0)
                    .map(volume_error)
                    .fold(0.0, f64::max);
                let report = RemeshReport {
                    kept_smoothed_tags: patch_list
                        .iter()
                        .zip(&reverted)
                        .filter(|(_, &r)| r)
                        .map(|((key, _), _)| key.0)
                        .collect(),
                    triangles_after: out_triangles.len(),
                    vertices_kept_clear_of_sample: kept_clear,
                    max_particle_volume_error,
                    ..report_of(&reverted, &put_back_locally)
                };
                accepted = Some(Remeshed {
                    positions: out_positions,
                    triangles: out_triangles,
                    new_ids,
                    report,
                });
                break;
            }
            if round == MAX_REVERT_ROUNDS {
                break;
            }
            let bad_patches: BTreeSet<usize> = bad
                .iter()
                .map(|&t| out_triangles[t as usize].patch as usize)
                .collect();
            let mut local = Vec::new();
            for patch in bad_patches {
                match self.graded_sizes {
                    Some((size, _)) if !put_back_locally[patch] && !reverted[patch] => {
                        let centres: Vec<[f64; 3]> = bad
                            .iter()
                            .map(|&t| out_triangles[t as usize])
                            .filter(|t| t.patch as usize == patch)
                            .flat_map(|t| t.vertices.map(|v| out_positions[v as usize]))
                            .collect();
                        local.push((patch, size, centres));
                        put_back_locally[patch] = true;
                    }
                    _ => {
                        frozen[patch] = reverted[patch];
                        reverted[patch] = true;
                    }
                }
            }
            let again: Vec<(usize, PlacedPatch)> = local
                .par_iter()
                .map(|(patch, size, centres)| {
                    let PatchInput {
                        points,
                        triangles: tris,
                        fixed: held,
                    } = &inputs[*patch];
                    let local: Vec<f64> =
                        globals[*patch].iter().map(|&v| size[v as usize]).collect();
                    let held: Vec<bool> = points
                        .iter()
                        .zip(held)
                        .zip(&local)
                        .map(|((&q, &h), &s)| {
                            h || centres
                                .iter()
                                .any(|&c| norm(sub(q, c)) <= LOCAL_PUT_BACK_SIZES * s)
                        })
                        .collect();
                    let mut remeshed =
                        graded::remesh_patch(points, tris, &held, &local, iterations);
                    super::caps::flip_caps(&remeshed.points, &mut remeshed.triangles);
                    let placed = PlacedPatch {
                        remeshed,
                        globals: globals[*patch].clone(),
                    };
                    (*patch, placed)
                })
                .collect();
            for (patch, result) in again {
                placed[patch] = result;
            }
        }
        let remeshed = accepted.unwrap_or_else(|| Remeshed {
            positions: Vec::new(),
            triangles: Vec::new(),
            new_ids: Vec::new(),
            report: RemeshReport {
                failed: Some(format!(
                    "triangles still intersect after {MAX_REVERT_ROUNDS} rounds of putting patches back; the smoothed surface is kept"
                )),
                ..report_of(&reverted, &put_back_locally)
            },
        });
        Ok(Outcome {
            remeshed,
            keys,
            reverted,
            used,
            inputs,
            globals,
            results,
        })
    }
}

const MAX_REVERT_ROUNDS: usize = 6;
/// Smoothed vertices within this many sizes of an intersecting triangle's are
/// held when a graded patch is put back locally.
const LOCAL_PUT_BACK_SIZES: f64 = 2.0;
/// Largest relative particle volume change remeshing may leave.
const VOLUME_TOLERANCE: f64 = 0.005;
