//! CGAL's exact intersection checks and isotropic remeshing, each call in a child
//! process (see [`crate::shared::isolate`]); the surface stage reaches them through
//! [`Cgal`], its [`SurfaceBackend`].

mod ffi;

use crate::error::{Error, Result};
use crate::shared::isolate::Failure;
use crate::surface::{PatchInput, RemeshedPatch, SurfaceBackend};

/// A CGAL failure in `what` as the library's error: out of memory as that, else
/// the reason with what CGAL printed.
fn backend_error(what: &str, failure: Failure) -> Error {
    if failure.out_of_memory {
        return crate::shared::memory::exhausted(
            "surface (CGAL)",
            "CGAL",
            failure.room_bytes,
            crate::shared::memory::MESHING_MEMORY_FIX,
        );
    }
    Error::Backend {
        backend: "CGAL",
        reason: format!("{what} failed: {}", failure.reason),
        details: failure.log.trim().to_string(),
        fix:
            "this is most likely a CGAL bug on this input: report it with the input and \
              parameters; another `surface.smoothing` or `surface.remesh.edge_length_mm` usually avoids it"
                .into(),
    }
}

/// What CGAL found wrong with a triangle soup.
#[derive(Debug, Clone, Default)]
pub struct IntersectionReport {
    /// Intersecting triangle pairs (indices, smaller first, sorted), at most the
    /// number asked for.
    pub pairs: Vec<(u32, u32)>,
    /// All intersecting pairs, including those not listed.
    pub count: u64,
    /// Triangles whose three corners are collinear.
    pub degenerate: Vec<u32>,
}

/// Finds degenerate triangles and pairs of triangles that meet anywhere other than
/// at the vertices and edges they share by index. Works on non-manifold soups.
///
/// Large soups are checked in parallel: triangles go to z slabs by their z range
/// (a pair that intersects overlaps in z, so some slab holds both), each slab is
/// one CGAL call, and pairs found in two slabs are counted once.
pub fn check_triangle_soup(
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    max_reported: usize,
) -> Result<IntersectionReport> {
    use rayon::prelude::*;
    let flat_points: Vec<f64> = points.iter().flatten().copied().collect();
    let slabs = if triangles.len() < 100_000 {
        1
    } else {
        2 * rayon::current_num_threads()
    };
    let z_range = |t: &[u32; 3]| {
        let z = t.map(|v| points[v as usize][2]);
        (z[0].min(z[1]).min(z[2]), z[0].max(z[1]).max(z[2]))
    };
    // Slab bounds at quantiles of the triangles' lowest z, so slabs hold similar counts.
    let mut lows: Vec<f64> = triangles.iter().map(|t| z_range(t).0).collect();
    lows.sort_unstable_by(f64::total_cmp);
    let bounds: Vec<f64> = (1..slabs).map(|k| lows[k * lows.len() / slabs]).collect();
    let members: Vec<Vec<u32>> = (0..slabs)
        .into_par_iter()
        .map(|k| {
            let lo = if k == 0 {
                f64::NEG_INFINITY
            } else {
                bounds[k - 1]
            };
            let hi = if k + 1 == slabs {
                f64::INFINITY
            } else {
                bounds[k]
            };
            (0..triangles.len() as u32)
                .filter(|&t| {
                    let (a, b) = z_range(&triangles[t as usize]);
                    b >= lo && a <= hi
                })
                .collect()
        })
        .collect();
    // Per slab: intersecting pairs and degenerate triangles, in global indices.
    struct SlabFindings {
        pairs: Vec<(u32, u32)>,
        degenerate: Vec<u32>,
    }
    let results: Vec<Result<SlabFindings>> = members
        .par_iter()
        .map(|ids| {
            let flat_tris: Vec<u32> = ids.iter().flat_map(|&t| triangles[t as usize]).collect();
            let out = ffi::check_soup(&flat_points, &flat_tris)
                .map_err(|f| backend_error("the intersection check", f))?;
            let global = |local: u32| ids[local as usize];
            let pairs = out
                .pairs
                .chunks_exact(2)
                .map(|p| {
                    let (a, b) = (global(p[0]), global(p[1]));
                    (a.min(b), a.max(b))
                })
                .collect();
            Ok(SlabFindings {
                pairs,
                degenerate: out.degenerate.into_iter().map(global).collect(),
            })
        })
        .collect();
    let mut pairs = Vec::new();
    let mut degenerate = Vec::new();
    for r in results {
        let found = r?;
        pairs.extend(found.pairs);
        degenerate.extend(found.degenerate);
    }
    pairs.sort_unstable();
    pairs.dedup();
    degenerate.sort_unstable();
    degenerate.dedup();
    let count = pairs.len() as u64;
    pairs.truncate(max_reported);
    Ok(IntersectionReport {
        pairs,
        count,
        degenerate,
    })
}

/// Every triangle that is degenerate or intersects another one: what the surface
/// stage must back off.
pub fn offending_triangles(points: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u32>> {
    let report = check_triangle_soup(points, triangles, usize::MAX)?;
    let mut offending = report.degenerate;
    offending.extend(report.pairs.iter().flat_map(|&(a, b)| [a, b]));
    offending.sort_unstable();
    offending.dedup();
    Ok(offending)
}

/// CGAL isotropic remeshing of consistently oriented patches to a target edge
/// length. Border edges and constrained vertices are neither moved, split nor
/// collapsed; every border edge must be shorter than 4/3 of the target. The patches
/// are dealt out, largest first, to one child process per thread, so that a crash
/// inside CGAL comes back as an error. Results are in the order of `patches`.
pub fn remesh_patches(
    patches: &[PatchInput],
    target_edge_length: f64,
    iterations: u32,
) -> Result<Vec<RemeshedPatch>> {
    let workers = rayon::current_num_threads().clamp(1, patches.len().max(1));
    let mut order: Vec<usize> = (0..patches.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(patches[i].triangles.len()), i));
    let groups: Vec<Vec<usize>> = (0..workers)
        .map(|w| order.iter().copied().skip(w).step_by(workers).collect())
        .collect();
    let outputs: Vec<Result<ffi::RemeshedPatches>> = std::thread::scope(|scope| {
        let handles: Vec<_> = groups
            .iter()
            .map(|group| {
                scope.spawn(move || {
                    let refs: Vec<ffi::PatchRef<'_>> = group
                        .iter()
                        .map(|&i| ffi::PatchRef {
                            points: &patches[i].points,
                            triangles: &patches[i].triangles,
                            constrained: &patches[i].fixed,
                        })
                        .collect();
                    ffi::remesh_patches(&refs, target_edge_length, iterations)
                        .map_err(|f| backend_error("isotropic remeshing", f))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(Error::internal("a remeshing thread panicked".to_string()))
                })
            })
            .collect()
    });
    let mut results: Vec<Option<RemeshedPatch>> = vec![None; patches.len()];
    for (group, output) in groups.iter().zip(outputs) {
        let remeshed = output?.0;
        if remeshed.len() != group.len() {
            return Err(Error::internal(format!(
                "the remeshing process returned {} patches for {}",
                remeshed.len(),
                group.len()
            )));
        }
        for (&i, patch) in group.iter().zip(remeshed) {
            results[i] = Some(patch);
        }
    }
    Ok(results.into_iter().flatten().collect())
}

/// The CGAL repair backend of the surface stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct Cgal;

impl SurfaceBackend for Cgal {
    fn offending_triangles(&self, points: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<Vec<u32>> {
        offending_triangles(points, triangles)
    }

    fn remesh_patches(
        &self,
        patches: &[PatchInput],
        target_edge_length: f64,
        iterations: u32,
    ) -> Result<Vec<RemeshedPatch>> {
        remesh_patches(patches, target_edge_length, iterations)
    }
}

#[cfg(test)]
mod tests {
    use super::check_triangle_soup;

    /// Pairs found among two triangles that share vertex 0.
    fn pairs(second: [[f64; 3]; 2]) -> usize {
        let points = [
            [0.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [0.0, 2.0, 0.0],
            second[0],
            second[1],
        ];
        let report = check_triangle_soup(&points, &[[0, 1, 2], [0, 3, 4]], 10).unwrap();
        report.pairs.len()
    }

    #[test]
    fn triangles_sharing_one_vertex_meet_only_there_or_are_found() {
        // Above the first triangle's plane: they meet at the shared vertex only.
        assert_eq!(pairs([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]), 0);
        // One corner above, one below, the edge between them piercing the first.
        assert_eq!(pairs([[0.5, 0.5, 1.0], [0.5, 0.5, -1.0]]), 1);
        // Corners on either side, the second triangle crossing the first's plane
        // inside it, then outside it.
        assert_eq!(pairs([[3.0, 3.0, 1.0], [3.0, 3.0, -1.0]]), 1);
        assert_eq!(pairs([[-1.0, -1.0, 1.0], [-1.0, -1.0, -1.0]]), 0);
        // In the same plane: overlapping (folded over), and side by side.
        assert_eq!(pairs([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0]]), 1);
        assert_eq!(pairs([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]), 0);
    }
}
