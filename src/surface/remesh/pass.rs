//! One remeshing pass over the patches: split into patches, remesh the ones whose
//! input changed, assemble, keep interfaces clear of the sample, correct volumes,
//! and put patches back (wholly, or graded ones around their intersections) until
//! the complex passes the check.

use super::*;

/// A graded patch to remesh again with its smoothed vertices held around the
/// corners of its intersecting triangles.
struct LocalPutBack<'a> {
    patch: usize,
    /// The sizes, per vertex of the complex.
    size: &'a [f64],
    centres: Vec<[f64; 3]>,
}

/// What every remeshing pass shares.
pub(super) struct Pass<'a> {
    pub(super) net: &'a Net,
    pub(super) positions: &'a [[f64; 3]],
    pub(super) constrained: &'a [bool],
    pub(super) target: f64,
    pub(super) iterations: u32,
    pub(super) voxel_volume: &'a [f64],
    pub(super) voxel: f64,
    pub(super) graded_sizes: Option<&'a (Vec<f64>, SizingReport)>,
    pub(super) repair: &'a dyn SurfaceBackend,
    pub(super) triangles_before: usize,
}

/// One pass's result, and what the next pass may reuse: a patch whose input is
/// the same (same vertices, triangles, held vertices, edge length) remeshes the
/// same, so it is not remeshed again.
pub(super) struct Outcome {
    pub(super) remeshed: Remeshed,
    pub(super) keys: Vec<(FaceTag, Parts)>,
    pub(super) reverted: Vec<bool>,
    pub(super) used: f64,
    pub(super) inputs: Vec<PatchInput>,
    pub(super) globals: Vec<Vec<u32>>,
    pub(super) results: Vec<PlacedPatch>,
}

impl Pass<'_> {
    /// Remeshes every patch of `triangles`, then puts patches back to these
    /// triangles until nothing intersects and every particle's volume is kept.
    /// The `fresh` patches remeshed: by the repair backend to `used` (uniform), or
    /// by the graded remesher to the sizes.
    fn remesh_fresh(
        &self,
        fresh: &[usize],
        inputs: &[PatchInput],
        globals: &[Vec<u32>],
        used: f64,
    ) -> Result<Vec<RemeshedPatch>> {
        Ok(match self.graded_sizes {
            None => {
                let fresh_inputs: Vec<PatchInput> =
                    fresh.iter().map(|&p| inputs[p].clone()).collect();
                self.repair
                    .remesh_patches(&fresh_inputs, used, self.iterations)?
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
                        self.iterations,
                    )
                })
                .collect(),
        })
    }

    /// Graded patches remeshed again with their smoothed vertices held around the
    /// intersecting triangles' corners.
    fn remesh_around(
        &self,
        local: &[LocalPutBack],
        inputs: &[PatchInput],
        globals: &[Vec<u32>],
    ) -> Vec<(usize, PlacedPatch)> {
        local
            .par_iter()
            .map(
                |LocalPutBack {
                     patch,
                     size,
                     centres,
                 }| {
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
                        graded::remesh_patch(points, tris, &held, &local, self.iterations);
                    super::super::caps::flip_caps(&remeshed.points, &mut remeshed.triangles);
                    let placed = PlacedPatch {
                        remeshed,
                        globals: globals[*patch].clone(),
                    };
                    (*patch, placed)
                },
            )
            .collect()
    }

    /// The complex assembled from `placed` (the `reverted` patches smoothed), its
    /// interfaces kept clear of the sample surface and its particle volumes
    /// corrected (the `frozen` patches' vertices left alone); and how many vertices
    /// were moved clear.
    fn assemble_corrected(
        &self,
        triangles: &[PatchTriangle],
        patch_list: &[(&(FaceTag, Parts), &Vec<usize>)],
        placed: &[PlacedPatch],
        reverted: &[bool],
        frozen: &[bool],
    ) -> (Assembled, usize) {
        let (net, positions) = (self.net, self.positions);
        let assembled = assemble(
            net,
            positions,
            self.constrained,
            triangles,
            patch_list,
            placed,
            reverted,
        );
        let Assembled {
            positions: mut out_positions,
            fixed,
            triangles: out_triangles,
            mut new_ids,
        } = assembled;
        new_ids.truncate(positions.len());
        let movable = movable_vertices(out_positions.len(), &fixed, &out_triangles, frozen);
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
            self.voxel_volume,
            net.shape.as_ref(),
        );
        new_ids.truncate(positions.len());
        (
            Assembled {
                positions: out_positions,
                fixed,
                triangles: out_triangles,
                new_ids,
            },
            kept_clear,
        )
    }

    pub(super) fn run(
        &self,
        triangles: Vec<PatchTriangle>,
        junction_vertices_removed: usize,
        previous: Option<&Outcome>,
    ) -> Result<Outcome> {
        let (positions, constrained) = (self.positions, self.constrained);
        let (target, voxel_volume) = (self.target, self.voxel_volume);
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
        let (inputs, globals) = local_patches(&patch_list, &triangles, positions, constrained);
        let reusable = |p: usize| {
            previous.is_some_and(|o| {
                o.keys == keys
                    && o.used == used
                    && o.inputs[p] == inputs[p]
                    && o.globals[p] == globals[p]
            })
        };
        let fresh: Vec<usize> = (0..inputs.len()).filter(|&p| !reusable(p)).collect();
        let remeshed = self.remesh_fresh(&fresh, &inputs, &globals, used)?;
        let mut fresh_results = fresh.iter().zip(remeshed).map(|(&p, mut remeshed)| {
            super::super::caps::flip_caps(&remeshed.points, &mut remeshed.triangles);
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
            let (
                Assembled {
                    positions: out_positions,
                    fixed: _,
                    triangles: out_triangles,
                    new_ids,
                },
                kept_clear,
            ) = self.assemble_corrected(&triangles, &patch_list, &placed, &reverted, &frozen);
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
                        local.push(LocalPutBack {
                            patch,
                            size,
                            centres,
                        });
                        put_back_locally[patch] = true;
                    }
                    _ => {
                        frozen[patch] = reverted[patch];
                        reverted[patch] = true;
                    }
                }
            }
            let again = self.remesh_around(&local, &inputs, &globals);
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

/// Per patch: its triangles and points in a local numbering, and the global id of
/// each local point.
fn local_patches(
    patch_list: &[(&(FaceTag, Parts), &Vec<usize>)],
    triangles: &[PatchTriangle],
    positions: &[[f64; 3]],
    constrained: &[bool],
) -> (Vec<PatchInput>, Vec<Vec<u32>>) {
    patch_list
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
        .unzip()
}
