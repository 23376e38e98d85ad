//! Safe wrapper over the CGAL checks.

mod ffi;

use crate::error::{Error, Result};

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
    type SlabFindings = (Vec<(u32, u32)>, Vec<u32>);
    let results: Vec<Result<SlabFindings>> = members
        .par_iter()
        .map(|ids| {
            let flat_tris: Vec<u32> = ids.iter().flat_map(|&t| triangles[t as usize]).collect();
            let out = ffi::bridge::cgal_check_triangle_soup(&flat_points, &flat_tris, u64::MAX)
                .map_err(|e| Error::Backend {
                    backend: "CGAL",
                    reason: e.what().to_string(),
                    details: String::new(),
                })?;
            let global = |local: u32| ids[local as usize];
            let pairs = out
                .intersecting_pairs
                .chunks_exact(2)
                .map(|p| {
                    let (a, b) = (global(p[0]), global(p[1]));
                    (a.min(b), a.max(b))
                })
                .collect();
            Ok((pairs, out.degenerate.into_iter().map(global).collect()))
        })
        .collect();
    let mut pairs = Vec::new();
    let mut degenerate = Vec::new();
    for r in results {
        let (p, d) = r?;
        pairs.extend(p);
        degenerate.extend(d);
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

/// Points, triangles and the kept input vertex of each point.
pub type RemeshedPatchParts = (Vec<[f64; 3]>, Vec<[u32; 3]>, Vec<Option<u32>>);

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

/// CGAL isotropic remeshing of one consistently oriented patch to a target edge
/// length. Border edges and `constrained` vertices are neither moved, split nor
/// collapsed; every border edge must be shorter than 4/3 of the target. Returns the
/// vertex positions, the triangles, and per vertex the input vertex it still is
/// (same position) or `None` for a new or moved vertex.
pub fn remesh_patch(
    points: &[[f64; 3]],
    triangles: &[[u32; 3]],
    constrained: &[bool],
    target_edge_length: f64,
    iterations: u32,
) -> Result<RemeshedPatchParts> {
    let flat_points: Vec<f64> = points.iter().flatten().copied().collect();
    let flat_tris: Vec<u32> = triangles.iter().flatten().copied().collect();
    let flags: Vec<u8> = constrained.iter().map(|&c| u8::from(c)).collect();
    let out = ffi::bridge::cgal_remesh_patch(
        &flat_points,
        &flat_tris,
        &flags,
        target_edge_length,
        iterations,
    )
    .map_err(|e| Error::Backend {
        backend: "CGAL",
        reason: e.what().to_string(),
        details: String::new(),
    })?;
    Ok((
        out.points
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect(),
        out.triangles
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
        out.kept.iter().map(|&k| u32::try_from(k).ok()).collect(),
    ))
}

/// One patch to remesh: points, triangles, and which points must stay.
pub type PatchInput = (Vec<[f64; 3]>, Vec<[u32; 3]>, Vec<bool>);

/// [`remesh_patch`] for every patch, in forked child processes (one per thread, the
/// patches dealt out largest first), so that a crash inside CGAL comes back as an
/// error and never ends the caller. Results are in the order of `patches`.
pub fn remesh_patches(
    patches: &[PatchInput],
    target_edge_length: f64,
    iterations: u32,
) -> Result<Vec<RemeshedPatchParts>> {
    let workers = rayon::current_num_threads().clamp(1, patches.len().max(1));
    let mut order: Vec<usize> = (0..patches.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(patches[i].1.len()), i));
    let groups: Vec<Vec<usize>> = (0..workers)
        .map(|w| order.iter().copied().skip(w).step_by(workers).collect())
        .collect();
    let outputs: Vec<std::result::Result<Vec<u8>, String>> = std::thread::scope(|scope| {
        let handles: Vec<_> = groups
            .iter()
            .map(|group| {
                scope.spawn(move || {
                    ffi::run_isolated(|| {
                        let mut bytes = Vec::new();
                        for &i in group {
                            let (points, triangles, fixed) = &patches[i];
                            let (p, t, k) = remesh_patch(
                                points,
                                triangles,
                                fixed,
                                target_edge_length,
                                iterations,
                            )
                            .map_err(|e| e.to_string())?;
                            encode(&mut bytes, &p.concat(), &t.concat(), &k);
                        }
                        Ok(bytes)
                    })
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err("remeshing thread panicked".into()))
            })
            .collect()
    });
    let mut results: Vec<Option<RemeshedPatchParts>> = vec![None; patches.len()];
    for (group, output) in groups.iter().zip(outputs) {
        let bytes = output.map_err(|reason| Error::Backend {
            backend: "CGAL",
            reason: format!("isotropic remeshing failed: {reason}"),
            details: String::new(),
        })?;
        let mut rest = &bytes[..];
        for &i in group {
            results[i] = Some(decode(&mut rest).ok_or_else(|| Error::Backend {
                backend: "CGAL",
                reason: "the remeshing process returned a truncated result".into(),
                details: String::new(),
            })?);
        }
    }
    Ok(results
        .into_iter()
        .map(|r| r.expect("every patch decoded"))
        .collect())
}

fn encode(out: &mut Vec<u8>, points: &[f64], triangles: &[u32], kept: &[Option<u32>]) {
    out.extend_from_slice(&(points.len() as u64).to_le_bytes());
    points
        .iter()
        .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    out.extend_from_slice(&(triangles.len() as u64).to_le_bytes());
    triangles
        .iter()
        .for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
    out.extend_from_slice(&(kept.len() as u64).to_le_bytes());
    kept.iter()
        .for_each(|k| out.extend_from_slice(&k.map_or(-1i64, i64::from).to_le_bytes()));
}

fn decode(bytes: &mut &[u8]) -> Option<RemeshedPatchParts> {
    fn take<'a>(bytes: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
        if bytes.len() < n {
            return None;
        }
        let (head, tail) = bytes.split_at(n);
        *bytes = tail;
        Some(head)
    }
    fn count(bytes: &mut &[u8]) -> Option<usize> {
        usize::try_from(u64::from_le_bytes(take(bytes, 8)?.try_into().ok()?)).ok()
    }
    let n = count(bytes)?;
    let points: Vec<f64> = take(bytes, n.checked_mul(8)?)?
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let n = count(bytes)?;
    let triangles: Vec<u32> = take(bytes, n.checked_mul(4)?)?
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let n = count(bytes)?;
    let kept: Vec<Option<u32>> = take(bytes, n.checked_mul(8)?)?
        .chunks_exact(8)
        .map(|c| u32::try_from(i64::from_le_bytes(c.try_into().unwrap())).ok())
        .collect();
    Some((
        points.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        triangles
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
        kept,
    ))
}
