//! The closest point of a set of triangles to a query point, through triangles
//! bucketed in a uniform grid: rings of buckets around the query's, outward, until
//! no unseen bucket can hold a closer point. Used by the graded remesher (projection
//! back onto the smoothed surface) and by `compare` (interface distances).

use super::buckets::BucketGrid;
use crate::model::mesh_math::{bounding_box, closest_on_triangle, norm, sub};

/// Triangles, as their corners, bucketed by their bounding boxes.
pub struct TriangleSearch {
    corners: Vec<[[f64; 3]; 3]>,
    grid: BucketGrid,
    /// Triangles per bucket, by bucket index.
    buckets: Vec<Vec<u32>>,
}

/// The closest point found.
#[derive(Debug, Clone, Copy)]
pub struct Closest {
    /// Index of the triangle it lies on (the first one tried, at a tie).
    pub triangle: u32,
    pub point: [f64; 3],
    /// Its barycentric coordinates on that triangle.
    pub barycentric: [f64; 3],
    pub distance: f64,
}

impl TriangleSearch {
    /// `corners` bucketed in `grid` (see [`BucketGrid::over`]).
    pub fn new(corners: Vec<[[f64; 3]; 3]>, grid: BucketGrid) -> Self {
        let mut buckets = vec![Vec::new(); grid.len()];
        for (t, tri) in corners.iter().enumerate() {
            let (lo, hi) = bounding_box(tri);
            let (a, b) = (grid.coords(lo), grid.coords(hi));
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for l in a[2]..=b[2] {
                        buckets[grid.index([i, j, l])].push(t as u32);
                    }
                }
            }
        }
        TriangleSearch {
            corners,
            grid,
            buckets,
        }
    }

    /// The closest point of the triangles to `p`; None without triangles.
    pub fn closest(&self, p: [f64; 3]) -> Option<Closest> {
        let grid = &self.grid;
        let centre = grid.coords(p);
        let mut best: Option<Closest> = None;
        let mut ring = 0usize;
        loop {
            let lo = centre.map(|c| c.saturating_sub(ring));
            let hi = [0, 1, 2].map(|k| (centre[k] + ring).min(grid.dims[k] - 1));
            for i in lo[0]..=hi[0] {
                for j in lo[1]..=hi[1] {
                    for l in lo[2]..=hi[2] {
                        // Only the shell of this ring is new.
                        let on_shell = [i, j, l]
                            .iter()
                            .zip(centre)
                            .any(|(&x, c)| x.abs_diff(c) == ring);
                        if !on_shell {
                            continue;
                        }
                        for &t in &self.buckets[grid.index([i, j, l])] {
                            let (q, barycentric) = closest_on_triangle(p, self.corners[t as usize]);
                            let d = norm(sub(p, q));
                            if best.is_none_or(|b| d < b.distance) {
                                best = Some(Closest {
                                    triangle: t,
                                    point: q,
                                    barycentric,
                                    distance: d,
                                });
                            }
                        }
                    }
                }
            }
            // Every triangle that reaches into the buckets seen so far has been
            // tried: a point closer than the nearest unseen bucket is the closest.
            let covered = (0..3)
                .map(|k| {
                    let below = if lo[k] == 0 {
                        f64::INFINITY
                    } else {
                        p[k] - (grid.origin[k] + lo[k] as f64 * grid.cell)
                    };
                    let above = if hi[k] == grid.dims[k] - 1 {
                        f64::INFINITY
                    } else {
                        grid.origin[k] + (hi[k] + 1) as f64 * grid.cell - p[k]
                    };
                    below.min(above)
                })
                .fold(f64::INFINITY, f64::min);
            let whole = lo == [0, 0, 0] && hi == grid.dims.map(|d| d - 1);
            match best {
                Some(b) if b.distance <= covered || whole => return Some(b),
                None if whole => return None,
                _ => ring += 1,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against trying every triangle: the same distance for points inside, near
    /// and far outside the triangles' box.
    #[test]
    fn finds_what_trying_every_triangle_finds() {
        let mut corners = Vec::new();
        for i in 0..12 {
            let x = f64::from(i) * 0.7;
            corners.push([[x, 0.0, 0.0], [x + 0.5, 1.0, 0.2], [x, 0.3, 1.1]]);
            corners.push([[0.0, x, 2.0], [1.0, x + 0.4, 2.5], [0.2, x, 3.0]]);
        }
        let points: Vec<[f64; 3]> = corners.iter().flatten().copied().collect();
        let search = TriangleSearch::new(corners.clone(), BucketGrid::over(&points, 0.5, 64));
        for q in [
            [0.3, 0.2, 0.1],
            [5.0, 5.0, 5.0],
            [-3.0, 2.0, 1.0],
            [4.1, 0.5, 0.6],
            [30.0, -7.0, 2.0],
        ] {
            let brute = corners
                .iter()
                .map(|&t| norm(sub(q, closest_on_triangle(q, t).0)))
                .fold(f64::INFINITY, f64::min);
            let found = search.closest(q).expect("triangles");
            assert!(
                (found.distance - brute).abs() < 1e-12,
                "{q:?}: {found:?} vs {brute}"
            );
            let t = corners[found.triangle as usize];
            let at = [0, 1, 2].map(|k| (0..3).map(|i| found.barycentric[i] * t[i][k]).sum::<f64>());
            assert!(norm(sub(at, found.point)) < 1e-9, "{found:?}");
        }
        let empty = TriangleSearch::new(Vec::new(), BucketGrid::over(&points, 0.5, 64));
        assert!(empty.closest([0.0; 3]).is_none());
    }
}
