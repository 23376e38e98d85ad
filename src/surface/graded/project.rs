//! Tangential relaxation, and the projection back onto the input triangles.

use super::*;

impl Work {
    /// Moves every free vertex towards the area-weighted centroid of its
    /// triangles, in its tangent plane, then onto the input surface; a move that
    /// would turn a triangle by more than 60 degrees is not made.
    pub(super) fn relax(&mut self, surface: &Projector) {
        let moves: Vec<Option<([f64; 3], f64)>> = (0..self.pos.len() as u32)
            .map(|v| {
                if self.held[v as usize] || self.at[v as usize].is_empty() {
                    return None;
                }
                let mut centroid = [0.0; 3];
                let mut normal = [0.0; 3];
                let mut weight = 0.0;
                for &t in &self.at[v as usize] {
                    let p = self.corners(t);
                    let n = triangle_normal(p);
                    let area = 0.5 * norm(n);
                    for k in 0..3 {
                        centroid[k] += area * (p[0][k] + p[1][k] + p[2][k]) / 3.0;
                        normal[k] += n[k];
                    }
                    weight += area;
                }
                let normal = unit(normal)?;
                if weight == 0.0 {
                    return None;
                }
                let c = centroid.map(|x| x / weight);
                let p = self.pos[v as usize];
                let off = dot(sub(p, c), normal);
                let target = [0, 1, 2].map(|k| c[k] + off * normal[k]);
                Some(surface.project(target))
            })
            .collect();
        for (v, m) in moves.into_iter().enumerate() {
            let Some((place, size)) = m else { continue };
            let v = v as u32;
            let ok =
                self.at[v as usize].iter().all(|&t| {
                    let before = self.corners(t);
                    let after = self.tris[t as usize].map(|w| {
                        if w == v {
                            place
                        } else {
                            self.pos[w as usize]
                        }
                    });
                    match (unit(triangle_normal(before)), unit(triangle_normal(after))) {
                        (Some(n0), Some(n1)) => dot(n0, n1) >= MAX_TURN_COS,
                        _ => false,
                    }
                });
            if ok {
                self.pos[v as usize] = place;
                self.size[v as usize] = size;
                self.origin[v as usize] = None;
            }
        }
    }
}

/// Closest points on the input triangles (see [`TriangleSearch`]) and the size
/// there, interpolated from the input points'.
pub(super) struct Projector<'a> {
    triangles: &'a [[u32; 3]],
    size: &'a [f64],
    search: TriangleSearch,
}

impl<'a> Projector<'a> {
    pub(super) fn new(points: &'a [[f64; 3]], triangles: &'a [[u32; 3]], size: &'a [f64]) -> Self {
        let mean_edge = triangles
            .iter()
            .map(|t| norm(sub(points[t[0] as usize], points[t[1] as usize])))
            .sum::<f64>()
            / triangles.len().max(1) as f64;
        // About two edges per bucket, and no more than 128 buckets along an axis.
        let grid = BucketGrid::over(points, 2.0 * mean_edge, 128);
        let corners = triangles
            .iter()
            .map(|t| t.map(|v| points[v as usize]))
            .collect();
        Projector {
            triangles,
            size,
            search: TriangleSearch::new(corners, grid),
        }
    }

    /// The closest point of the input triangles to `p`, and the size there.
    pub(super) fn project(&self, p: [f64; 3]) -> ([f64; 3], f64) {
        match self.search.closest(p) {
            Some(c) => {
                let tri = self.triangles[c.triangle as usize];
                let size = (0..3)
                    .map(|k| c.barycentric[k] * self.size[tri[k] as usize])
                    .sum();
                (c.point, size)
            }
            None => (p, self.size.first().copied().unwrap_or(1.0)),
        }
    }
}
