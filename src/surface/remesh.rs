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
use super::sizing::{self, SizingOptions, SizingReport};
use crate::error::Result;
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::model::{
    FaceTag, PatchInput, RemeshedPatch, SampleShape, SurfaceRepair, MATRIX_LABEL, OUTSIDE_LABEL,
};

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

/// A triangle of the working complex with its quad's patch.
#[derive(Clone, Copy)]
pub(crate) struct PatchTriangle {
    pub vertices: [u32; 3],
    pub inside: u32,
    pub outside: u32,
    pub tag: FaceTag,
    pub parts: Parts,
    /// Index of the patch in the remeshing's list.
    pub patch: u32,
}

impl PatchTriangle {
    /// The patch: its tag and the part of the sample boundary it is on.
    pub(crate) fn patch_key(&self) -> (FaceTag, Parts) {
        (self.tag, self.parts)
    }
}

pub(crate) struct Remeshed {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<PatchTriangle>,
    /// New id of every input vertex that is still there (`u32::MAX` if gone).
    pub new_ids: Vec<u32>,
    pub report: RemeshReport,
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn remesh(
    net: &Net,
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    target: f64,
    iterations: u32,
    voxel_volume: &[f64],
    resample_junctions: bool,
    voxel: f64,
    sizing: Option<&SizingOptions>,
    repair: &dyn SurfaceRepair,
) -> Result<Remeshed> {
    let input_triangles = triangles;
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
        return Ok(pass.run(triangles, 0, None)?.remeshed);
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
            return Ok(outcome.remeshed);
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
    let mut remeshed = remesh(
        net,
        positions,
        input_triangles,
        target,
        iterations,
        voxel_volume,
        false,
        voxel,
        sizing,
        repair,
    )?;
    remeshed.report.junction_resampling_retries = 2;
    Ok(remeshed)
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
                ((pts, tris, fixed), global)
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
                    let (points, tris, held) = &inputs[p];
                    let local: Vec<f64> = globals[p].iter().map(|&v| size[v as usize]).collect();
                    graded::remesh_patch(points, tris, held, &local, iterations)
                })
                .collect(),
        };
        let mut fresh_results = fresh
            .iter()
            .zip(remeshed)
            .map(|(&p, (points, mut tris, kept))| {
                super::caps::flip_caps(&points, &mut tris);
                (points, tris, kept, globals[p].clone())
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
                    let (points, tris, held) = &inputs[*patch];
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
                    let (points, mut tris, kept) =
                        graded::remesh_patch(points, tris, &held, &local, iterations);
                    super::caps::flip_caps(&points, &mut tris);
                    (*patch, (points, tris, kept, globals[*patch].clone()))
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

type PlacedPatch = (Vec<[f64; 3]>, Vec<[u32; 3]>, Vec<Option<u32>>, Vec<u32>);

struct Assembled {
    positions: Vec<[f64; 3]>,
    fixed: Vec<bool>,
    triangles: Vec<PatchTriangle>,
    new_ids: Vec<u32>,
}

/// The complex from the remeshed patches, or the smoothed triangles of the
/// `reverted` ones: input vertices keep their ids, new ones are appended, then
/// the unused are dropped.
fn assemble(
    net: &Net,
    positions: &[[f64; 3]],
    constrained: &[bool],
    triangles: &[PatchTriangle],
    patch_list: &[(&(FaceTag, Parts), &Vec<usize>)],
    results: &[PlacedPatch],
    reverted: &[bool],
) -> Assembled {
    let mut out_positions = positions.to_vec();
    let mut fixed = constrained.to_vec();
    let mut out_triangles = Vec::new();
    for (patch, ((&(tag, parts), members), (p, t, kept, global))) in
        patch_list.iter().zip(results).enumerate()
    {
        if reverted[patch] {
            out_triangles.extend(members.iter().map(|&m| PatchTriangle {
                patch: patch as u32,
                ..triangles[m]
            }));
            continue;
        }
        let sample = triangles[members[0]];
        let ids: Vec<u32> = p
            .iter()
            .zip(kept)
            .map(|(&point, k)| match k {
                Some(local) => global[*local as usize],
                None => {
                    out_positions.push(net.project_onto(parts, point));
                    fixed.push(false);
                    out_positions.len() as u32 - 1
                }
            })
            .collect();
        out_triangles.extend(t.iter().map(|tri| PatchTriangle {
            vertices: tri.map(|v| ids[v as usize]),
            inside: sample.inside,
            outside: sample.outside,
            tag,
            parts,
            patch: patch as u32,
        }));
    }
    let (positions, fixed, triangles, new_ids) = compact(out_positions, fixed, out_triangles);
    Assembled {
        positions,
        fixed,
        triangles,
        new_ids,
    }
}

/// Drops vertices no triangle uses, keeping the order of the others.
fn compact(
    positions: Vec<[f64; 3]>,
    fixed: Vec<bool>,
    mut triangles: Vec<PatchTriangle>,
) -> (Vec<[f64; 3]>, Vec<bool>, Vec<PatchTriangle>, Vec<u32>) {
    let mut used = vec![false; positions.len()];
    for t in &triangles {
        for v in t.vertices {
            used[v as usize] = true;
        }
    }
    let mut new_id = vec![u32::MAX; positions.len()];
    let mut out_positions = Vec::new();
    let mut out_fixed = Vec::new();
    for (v, &u) in used.iter().enumerate() {
        if u {
            new_id[v] = out_positions.len() as u32;
            out_positions.push(positions[v]);
            out_fixed.push(fixed[v]);
        }
    }
    for t in &mut triangles {
        t.vertices = t.vertices.map(|v| new_id[v as usize]);
    }
    (out_positions, out_fixed, triangles, new_id)
}

/// The particle whose interface with the matrix alone a free vertex lies on.
fn movable_vertices(
    n: usize,
    fixed: &[bool],
    triangles: &[PatchTriangle],
    frozen: &[bool],
) -> Vec<Option<u32>> {
    // None: unseen; Some(Some(l)): only Interface(l); Some(None): anything else.
    let mut seen: Vec<Option<Option<u32>>> = vec![None; n];
    for t in triangles {
        let own = match (t.tag, t.parts) {
            (FaceTag::Interface(l), 0) if !frozen[t.patch as usize] => Some(l),
            _ => None,
        };
        for v in t.vertices {
            let s = &mut seen[v as usize];
            *s = match *s {
                None => Some(own),
                Some(prev) if prev == own => Some(own),
                _ => Some(None),
            };
        }
    }
    seen.iter()
        .zip(fixed)
        .map(|(s, &f)| if f { None } else { s.flatten() })
        .collect()
}

/// Volume enclosed by each label's triangles (index = label).
fn region_volumes(positions: &[[f64; 3]], triangles: &[PatchTriangle], labels: usize) -> Vec<f64> {
    let centre = positions
        .iter()
        .fold([0.0; 3], |a, p| [a[0] + p[0], a[1] + p[1], a[2] + p[2]])
        .map(|c| c / positions.len().max(1) as f64);
    let mut volumes = vec![0.0; labels];
    for t in triangles {
        let [a, b, c] = t.vertices.map(|v| sub(positions[v as usize], centre));
        let v = dot(a, cross(b, c)) / 6.0;
        volumes[t.inside as usize] += v;
        if t.outside != OUTSIDE_LABEL {
            volumes[t.outside as usize] -= v;
        }
    }
    volumes
}

/// A movable vertex closer to the sample surface than this many of its mean edge
/// lengths (but not on it) is moved inward to that depth. Where a particle grazes
/// the sample surface its interface runs within a fraction of a voxel of it, over
/// cut and lateral triangles that alternate; the tets squeezed between would be
/// flat whatever the mesher does. At this depth an interface triangle rises from
/// the sample surface at about 20 degrees or more.
const SAMPLE_CLEARANCE_EDGES: f64 = 0.35;
/// The farthest such a move goes, in voxels: the interface stays near its voxels.
const MAX_CLEARANCE_MOVE_VOX: f64 = 0.5;

/// Moves every movable vertex inside the sample to [`SAMPLE_CLEARANCE_EDGES`] of its
/// mean edge length from the sample surface, if it is nearer (by at most
/// [`MAX_CLEARANCE_MOVE_VOX`]); returns each vertex's clearance (0 for the others)
/// and how many moved.
fn keep_clear_of_sample(
    positions: &mut [[f64; 3]],
    triangles: &[PatchTriangle],
    movable: &[Option<u32>],
    sample: Option<&SampleShape>,
    voxel: f64,
) -> (Vec<f64>, usize) {
    let mut clearance = vec![0.0; positions.len()];
    let Some(sample) = sample else {
        return (clearance, 0);
    };
    let mut edge_sum = vec![0.0f64; positions.len()];
    let mut edges = vec![0u32; positions.len()];
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t.vertices[k] as usize, t.vertices[(k + 1) % 3] as usize);
            let length = norm(sub(positions[a], positions[b]));
            for v in [a, b] {
                edge_sum[v] += length;
                edges[v] += 1;
            }
        }
    }
    let mut moved = 0;
    for v in 0..positions.len() {
        if movable[v].is_none() || edges[v] == 0 {
            continue;
        }
        let depth = sample.depth(positions[v]);
        if depth < 0.0 {
            continue;
        }
        let wanted = SAMPLE_CLEARANCE_EDGES * edge_sum[v] / f64::from(edges[v]);
        clearance[v] = wanted.min(depth + MAX_CLEARANCE_MOVE_VOX * voxel);
        if depth < clearance[v] {
            positions[v] = sample.moved_inside(positions[v], clearance[v]);
            moved += 1;
        }
    }
    (clearance, moved)
}

/// Moves the movable vertices of each particle along their normals so that its
/// volume returns to its voxel volume (a few passes). A move may not bring a vertex
/// nearer the sample surface than its `clearance` (or than it is, if nearer): an
/// interface pushed across the sample surface would enclose a sliver of matrix
/// outside the sample, and one near it would squeeze flat tets.
fn correct_volumes(
    positions: &mut [[f64; 3]],
    triangles: &[PatchTriangle],
    movable: &[Option<u32>],
    clearance: &[f64],
    target: &[f64],
    sample: Option<&SampleShape>,
) {
    for _ in 0..4 {
        let volumes = region_volumes(positions, triangles, target.len());
        let mut gradient = vec![[0.0f64; 3]; positions.len()];
        for t in triangles {
            let [a, b, c] = t.vertices.map(|v| positions[v as usize]);
            let n = cross(sub(b, a), sub(c, a));
            for v in t.vertices {
                if movable[v as usize].is_some() {
                    let g = &mut gradient[v as usize];
                    *g = [0, 1, 2].map(|k| g[k] + n[k] / 6.0);
                }
            }
        }
        let mut area = vec![0.0f64; target.len()];
        for (v, m) in movable.iter().enumerate() {
            if let Some(l) = m {
                area[*l as usize] += norm(gradient[v]);
            }
        }
        for (v, m) in movable.iter().enumerate() {
            let Some(l) = *m else { continue };
            let l = l as usize;
            let g = gradient[v];
            let len = norm(g);
            if l as u32 <= MATRIX_LABEL || area[l] == 0.0 || len == 0.0 {
                continue;
            }
            let d = (target[l] - volumes[l]) / area[l] / len;
            let moved = [0, 1, 2].map(|k| positions[v][k] + d * g[k]);
            if let Some(s) = sample {
                let depth = s.depth(moved);
                if depth < s.depth(positions[v]) && depth < clearance[v] {
                    continue;
                }
            }
            positions[v] = moved;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Cylinder;

    /// A triangle of particle 2's interface with the matrix.
    fn interface_of_2(vertices: [u32; 3]) -> PatchTriangle {
        PatchTriangle {
            vertices,
            inside: 2,
            outside: MATRIX_LABEL,
            tag: FaceTag::Interface(2),
            parts: 0,
            patch: 0,
        }
    }

    /// A particle tet with two corners on the sample's cylinder, asked to double
    /// its volume: the corners on the cylinder stay inside it, the others move.
    #[test]
    fn volume_correction_moves_no_vertex_out_of_the_sample() {
        let mut positions = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let triangles = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]].map(interface_of_2);
        let before = region_volumes(&positions, &triangles, 3)[2];
        assert!((before - 1.0 / 6.0).abs() < 1e-12, "outward faces");
        let sample = SampleShape::Cylinder(Cylinder {
            centre: [0.0, 0.0],
            radius: 1.0,
            z_min: -1.0,
            z_max: 2.0,
        });
        let original = positions.clone();
        let target = [0.0, 0.0, 2.0 * before];
        correct_volumes(
            &mut positions,
            &triangles,
            &[Some(2); 4],
            &[0.0; 4],
            &target,
            Some(&sample),
        );
        assert!(
            positions.iter().all(|&p| sample.contains(p)),
            "{positions:?}"
        );
        assert_eq!(positions[1], original[1]);
        assert_eq!(positions[2], original[2]);
        assert_ne!(positions[0], original[0]);
        assert_ne!(positions[3], original[3]);
        assert!(region_volumes(&positions, &triangles, 3)[2] > 1.5 * before);
        // Without the sample, the corners on the cylinder move out of it too.
        let mut free = original.clone();
        correct_volumes(
            &mut free,
            &triangles,
            &[Some(2); 4],
            &[0.0; 4],
            &target,
            None,
        );
        assert!(!sample.contains(free[1]) && !sample.contains(free[2]));
    }

    /// An interface vertex hovering 0.01 mm inside the cylinder over four corners
    /// on it (a particle grazing the sample surface) is moved inward to 0.35 of its
    /// mean edge, or by half a voxel where that is less, and the volume correction
    /// does not bring it back, whichever way it pulls.
    #[test]
    fn an_interface_vertex_near_the_sample_surface_is_kept_clear_of_it() {
        let sample = SampleShape::Cylinder(Cylinder {
            centre: [0.0, 0.0],
            radius: 10.0,
            z_min: -5.0,
            z_max: 5.0,
        });
        let on_cylinder = |angle: f64, z: f64| [10.0 * angle.cos(), 10.0 * angle.sin(), z];
        let positions = vec![
            [9.99, 0.0, 0.0],
            on_cylinder(0.1, 0.0),
            on_cylinder(0.0, 1.0),
            on_cylinder(-0.1, 0.0),
            on_cylinder(0.0, -1.0),
        ];
        let triangles = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]].map(interface_of_2);
        let movable = [Some(2), None, None, None, None];
        let edges: Vec<f64> = (1..5)
            .map(|v| norm(sub(positions[0], positions[v])))
            .collect();
        let mean_edge = edges.iter().sum::<f64>() / 4.0;
        let mut wide = positions.clone();
        let (clearance, moved) =
            keep_clear_of_sample(&mut wide, &triangles, &movable, Some(&sample), 1.0);
        assert_eq!(moved, 1);
        assert!(
            (clearance[0] - 0.35 * mean_edge).abs() < 1e-12,
            "{clearance:?}"
        );
        assert!((sample.depth(wide[0]) - clearance[0]).abs() < 1e-12);
        assert_eq!(wide[1..], positions[1..]);
        assert_eq!(clearance[1..], [0.0; 4]);
        // Fine voxels: at most half a voxel.
        let mut fine = positions.clone();
        keep_clear_of_sample(&mut fine, &triangles, &movable, Some(&sample), 0.1);
        assert!((sample.depth(fine[0]) - 0.06).abs() < 1e-12);
        // The correction moves it inward but never back towards the surface.
        let volume = region_volumes(&wide, &triangles, 3)[2];
        let mut moved_any = false;
        for factor in [0.5, 2.0] {
            let mut p = wide.clone();
            correct_volumes(
                &mut p,
                &triangles,
                &movable,
                &clearance,
                &[0.0, 0.0, factor * volume],
                Some(&sample),
            );
            assert!(
                sample.depth(p[0]) >= clearance[0] - 1e-12,
                "{factor}: {:?}",
                p[0]
            );
            moved_any |= p[0] != wide[0];
        }
        assert!(moved_any);
    }
}
