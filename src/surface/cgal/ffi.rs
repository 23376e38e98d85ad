//! The CGAL bridge. Private: the safe API is in `super`. Every call runs in a child
//! process through [`crate::shared::isolate`]: CGAL 5.5's remeshing was seen to
//! segfault, and a CGAL failure must come back as an error.
#![allow(unsafe_code)]

use crate::shared::isolate::{self, Decoder, Encoder, Failure, Message};
use crate::surface::RemeshedPatch;

#[cxx::bridge(namespace = "tomomesh")]
mod bridge {
    struct SoupCheck {
        /// Pairs of intersecting triangle indices, flattened, at most `max_reported`.
        intersecting_pairs: Vec<u32>,
        intersecting_count: u64,
        degenerate: Vec<u32>,
    }

    /// A remeshed patch as CGAL hands it over, flattened.
    struct FlatPatch {
        /// Flattened coordinates of the remeshed patch's vertices.
        points: Vec<f64>,
        triangles: Vec<u32>,
        /// Per vertex: the input vertex it still is (kept in place), or -1 for a
        /// new or moved vertex.
        kept: Vec<i64>,
    }

    unsafe extern "C++" {
        include!("cgal/bridge.h");

        fn cgal_check_triangle_soup(
            points: &[f64],
            triangles: &[u32],
            max_reported: u64,
        ) -> Result<SoupCheck>;

        fn cgal_remesh_patch(
            points: &[f64],
            triangles: &[u32],
            constrained: &[u8],
            target_edge_length: f64,
            iterations: u32,
        ) -> Result<FlatPatch>;
    }
}

/// What CGAL found in one soup: intersecting pairs (flattened, local indices) and
/// degenerate triangles.
pub(super) struct SoupFindings {
    pub pairs: Vec<u32>,
    pub degenerate: Vec<u32>,
}

impl Message for SoupFindings {
    fn encode(&self, out: &mut Encoder) {
        out.u32s(&self.pairs);
        out.u32s(&self.degenerate);
    }

    fn decode(input: &mut Decoder<'_>) -> Option<Self> {
        Some(SoupFindings {
            pairs: input.u32s()?,
            degenerate: input.u32s()?,
        })
    }
}

/// Every intersecting pair and degenerate triangle of a soup (flat coordinates,
/// flat triangles), found with exact predicates in a child process.
pub(super) fn check_soup(points: &[f64], triangles: &[u32]) -> Result<SoupFindings, Failure> {
    isolate::run("CGAL", || {
        bridge::cgal_check_triangle_soup(points, triangles, u64::MAX)
            .map(|out| SoupFindings {
                pairs: out.intersecting_pairs,
                degenerate: out.degenerate,
            })
            .map_err(|e| e.what().to_string())
    })
}

/// Remeshed patches, in order.
pub(super) struct RemeshedPatches(pub Vec<RemeshedPatch>);

impl Message for RemeshedPatches {
    fn encode(&self, out: &mut Encoder) {
        out.len(self.0.len());
        for patch in &self.0 {
            out.f64s(&patch.points.concat());
            out.u32s(&patch.triangles.concat());
            out.i64s(
                &patch
                    .source
                    .iter()
                    .map(|k| k.map_or(-1, i64::from))
                    .collect::<Vec<_>>(),
            );
        }
    }

    fn decode(input: &mut Decoder<'_>) -> Option<Self> {
        let n = input.len()?;
        let mut patches = Vec::with_capacity(n.min(1 << 20));
        for _ in 0..n {
            let points = input.f64s()?;
            let triangles = input.u32s()?;
            let kept = input.i64s()?;
            if points.len() % 3 != 0 || triangles.len() % 3 != 0 || kept.len() * 3 != points.len() {
                return None;
            }
            patches.push(RemeshedPatch {
                points: points.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
                triangles: triangles
                    .chunks_exact(3)
                    .map(|t| [t[0], t[1], t[2]])
                    .collect(),
                source: kept.iter().map(|&k| u32::try_from(k).ok()).collect(),
            });
        }
        Some(RemeshedPatches(patches))
    }
}

/// One patch to remesh, borrowed.
pub(super) struct PatchRef<'a> {
    pub points: &'a [[f64; 3]],
    pub triangles: &'a [[u32; 3]],
    pub constrained: &'a [bool],
}

/// CGAL isotropic remeshing of `patches`, one after the other, in one child process.
pub(super) fn remesh_patches(
    patches: &[PatchRef<'_>],
    target_edge_length: f64,
    iterations: u32,
) -> Result<RemeshedPatches, Failure> {
    isolate::run("CGAL", || {
        let mut out = Vec::with_capacity(patches.len());
        for patch in patches {
            let flat_points: Vec<f64> = patch.points.concat();
            let flat_triangles: Vec<u32> = patch.triangles.concat();
            let flags: Vec<u8> = patch.constrained.iter().map(|&c| u8::from(c)).collect();
            let r = bridge::cgal_remesh_patch(
                &flat_points,
                &flat_triangles,
                &flags,
                target_edge_length,
                iterations,
            )
            .map_err(|e| e.what().to_string())?;
            out.push(RemeshedPatch {
                points: r
                    .points
                    .chunks_exact(3)
                    .map(|p| [p[0], p[1], p[2]])
                    .collect(),
                triangles: r
                    .triangles
                    .chunks_exact(3)
                    .map(|t| [t[0], t[1], t[2]])
                    .collect(),
                source: r.kept.iter().map(|&k| u32::try_from(k).ok()).collect(),
            });
        }
        Ok(RemeshedPatches(out))
    })
}
