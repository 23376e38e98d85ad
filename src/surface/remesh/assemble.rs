//! The complex put together from the remeshed patches (or the smoothed triangles
//! of the patches put back), and compacted to the vertices it uses.

use super::*;

/// A remeshed patch and where its input points are in the complex.
#[derive(Clone)]
pub(super) struct PlacedPatch {
    pub(super) remeshed: RemeshedPatch,
    /// Per input point of the patch, its vertex id in the complex.
    pub(super) globals: Vec<u32>,
}

pub(super) struct Assembled {
    pub(super) positions: Vec<[f64; 3]>,
    pub(super) fixed: Vec<bool>,
    pub(super) triangles: Vec<PatchTriangle>,
    pub(super) new_ids: Vec<u32>,
}

/// The complex from the remeshed patches, or the smoothed triangles of the
/// `reverted` ones: input vertices keep their ids, new ones are appended, then
/// the unused are dropped.
pub(super) fn assemble(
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
    for (patch, ((&(tag, parts), members), placed)) in patch_list.iter().zip(results).enumerate() {
        let (p, t, kept, global) = (
            &placed.remeshed.points,
            &placed.remeshed.triangles,
            &placed.remeshed.source,
            &placed.globals,
        );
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
pub(super) fn compact(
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
