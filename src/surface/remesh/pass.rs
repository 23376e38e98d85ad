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

/// Which patches a pass has put back so far, and what is placed for each.
struct PutBack {
    /// The patch as placed: remeshed, or remeshed again around its intersections.
    placed: Vec<PlacedPatch>,
    /// Back to its smoothed triangles.
    reverted: Vec<bool>,
    /// Remeshed again with its smoothed vertices held around its intersections.
    locally: Vec<bool>,
    /// Put back and still intersecting: the volume correction leaves it alone.
    frozen: Vec<bool>,
}

impl PutBack {
    fn new(placed: Vec<PlacedPatch>) -> PutBack {
        let n = placed.len();
        PutBack {
            placed,
            reverted: vec![false; n],
            locally: vec![false; n],
            frozen: vec![false; n],
        }
    }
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

    /// The edge length the pass remeshes to: the target, but not below 3/4 of the
    /// longest held edge (junctions, and every edge at a held vertex cannot be
    /// split, or CGAL's refinement may not end); graded: the sizes' median.
    fn used_edge_length(&self, triangles: &[PatchTriangle]) -> f64 {
        if let Some((_, report)) = self.graded_sizes {
            return report.median_mm;
        }
        let (positions, constrained) = (self.positions, self.constrained);
        let longest_held = triangles
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t.vertices[k], t.vertices[(k + 1) % 3])))
            .filter(|&(a, b)| constrained[a as usize] || constrained[b as usize])
            .map(|(a, b)| norm(sub(positions[a as usize], positions[b as usize])))
            .fold(0.0, f64::max);
        self.target.max(0.76 * longest_held)
    }

    /// Every patch remeshed, or taken from the `previous` pass where its input is
    /// the same.
    fn remeshed_or_reused(
        &self,
        keys: &[(FaceTag, Parts)],
        used: f64,
        inputs: &[PatchInput],
        globals: &[Vec<u32>],
        previous: Option<&Outcome>,
    ) -> Result<Vec<PlacedPatch>> {
        let reusable = |p: usize| {
            previous.is_some_and(|o| {
                o.keys == keys
                    && o.used == used
                    && o.inputs[p] == inputs[p]
                    && o.globals[p] == globals[p]
            })
        };
        let fresh: Vec<usize> = (0..inputs.len()).filter(|&p| !reusable(p)).collect();
        let remeshed = self.remesh_fresh(&fresh, inputs, globals, used)?;
        let mut fresh_results = fresh.iter().zip(remeshed).map(|(&p, mut remeshed)| {
            super::super::caps::flip_caps(&remeshed.points, &mut remeshed.triangles);
            PlacedPatch {
                remeshed,
                globals: globals[p].clone(),
            }
        });
        Ok((0..inputs.len())
            .map(|p| match previous {
                Some(o) if reusable(p) => o.results[p].clone(),
                _ => fresh_results.next().expect("one result per fresh patch"),
            })
            .collect())
    }

    pub(super) fn run(
        &self,
        triangles: Vec<PatchTriangle>,
        junction_vertices_removed: usize,
        previous: Option<&Outcome>,
    ) -> Result<Outcome> {
        let used = self.used_edge_length(&triangles);
        let mut patches: BTreeMap<(FaceTag, Parts), Vec<usize>> = BTreeMap::new();
        for (t, tri) in triangles.iter().enumerate() {
            patches.entry(tri.patch_key()).or_default().push(t);
        }
        let patch_list: Vec<(&(FaceTag, Parts), &Vec<usize>)> = patches.iter().collect();
        let keys: Vec<(FaceTag, Parts)> = patches.keys().copied().collect();
        let (inputs, globals) =
            local_patches(&patch_list, &triangles, self.positions, self.constrained);
        let results = self.remeshed_or_reused(&keys, used, &inputs, &globals, previous)?;
        let mut state = PutBack::new(results.clone());
        let base_report = |state: &PutBack| RemeshReport {
            target_edge_length_mm: self.target,
            used_edge_length_mm: used,
            sizing: self.graded_sizes.map(|(_, report)| report.clone()),
            patches: patch_list.len(),
            junction_vertices_removed,
            junction_resampling_retries: 0,
            patches_kept_smoothed: state.reverted.iter().filter(|&&r| r).count(),
            patches_put_back_locally: state
                .locally
                .iter()
                .zip(&state.reverted)
                .filter(|(&l, &r)| l && !r)
                .count(),
            kept_smoothed_tags: Vec::new(),
            triangles_before: self.triangles_before,
            triangles_after: self.triangles_before,
            vertices_kept_clear_of_sample: 0,
            max_particle_volume_error: f64::NAN,
            failed: None,
        };
        let accepted = self.put_back_until_clean(
            &triangles,
            &patch_list,
            (&inputs, &globals),
            &mut state,
            &base_report,
        )?;
        let remeshed = accepted.unwrap_or_else(|| Remeshed {
            positions: Vec::new(),
            triangles: Vec::new(),
            new_ids: Vec::new(),
            report: RemeshReport {
                failed: Some(format!(
                    "triangles still intersect after {MAX_REVERT_ROUNDS} rounds of putting patches back; the smoothed surface is kept"
                )),
                ..base_report(&state)
            },
        });
        Ok(Outcome {
            remeshed,
            keys,
            reverted: state.reverted,
            used,
            inputs,
            globals,
            results,
        })
    }

    /// Assembles and checks the complex, round by round: patches whose remeshed
    /// triangles intersect another's go back to their smoothed triangles (their
    /// borders are the same, so the complex stays conforming), graded ones first
    /// only around the intersecting triangles; a particle whose volume could not be
    /// restored gets its smoothed patches back. None if it never passes.
    fn put_back_until_clean(
        &self,
        triangles: &[PatchTriangle],
        patch_list: &[(&(FaceTag, Parts), &Vec<usize>)],
        (inputs, globals): (&[PatchInput], &[Vec<u32>]),
        state: &mut PutBack,
        base_report: &dyn Fn(&PutBack) -> RemeshReport,
    ) -> Result<Option<Remeshed>> {
        let voxel_volume = self.voxel_volume;
        for round in 0..=MAX_REVERT_ROUNDS {
            let (
                Assembled {
                    positions: out_positions,
                    fixed: _,
                    triangles: out_triangles,
                    new_ids,
                },
                kept_clear,
            ) = self.assemble_corrected(
                triangles,
                patch_list,
                &state.placed,
                &state.reverted,
                &state.frozen,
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
                    .filter(|&p| !state.reverted[p])
                    .collect();
                if !to_revert.is_empty() && round < MAX_REVERT_ROUNDS {
                    for p in to_revert {
                        state.reverted[p] = true;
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
                        .zip(&state.reverted)
                        .filter(|(_, &r)| r)
                        .map(|((key, _), _)| key.0)
                        .collect(),
                    triangles_after: out_triangles.len(),
                    vertices_kept_clear_of_sample: kept_clear,
                    max_particle_volume_error,
                    ..base_report(state)
                };
                return Ok(Some(Remeshed {
                    positions: out_positions,
                    triangles: out_triangles,
                    new_ids,
                    report,
                }));
            }
            if round == MAX_REVERT_ROUNDS {
                break;
            }
            self.put_back_intersecting(
                &bad,
                &out_triangles,
                &out_positions,
                state,
                inputs,
                globals,
            );
        }
        Ok(None)
    }

    /// The patches of the `bad` triangles back: a graded one remeshed again with its
    /// smoothed vertices held around them, the first time; else wholly to its
    /// smoothed triangles (and, if it still intersects then, frozen for the volume
    /// correction, which pushed its smoothed vertices into a neighbour).
    fn put_back_intersecting(
        &self,
        bad: &[u32],
        out_triangles: &[PatchTriangle],
        out_positions: &[[f64; 3]],
        state: &mut PutBack,
        inputs: &[PatchInput],
        globals: &[Vec<u32>],
    ) {
        let bad_patches: BTreeSet<usize> = bad
            .iter()
            .map(|&t| out_triangles[t as usize].patch as usize)
            .collect();
        let mut local = Vec::new();
        for patch in bad_patches {
            match self.graded_sizes {
                Some((size, _)) if !state.locally[patch] && !state.reverted[patch] => {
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
                    state.locally[patch] = true;
                }
                _ => {
                    state.frozen[patch] = state.reverted[patch];
                    state.reverted[patch] = true;
                }
            }
        }
        let again = self.remesh_around(&local, inputs, globals);
        for (patch, result) in again {
            state.placed[patch] = result;
        }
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
