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

/// Closest points on the input triangles, through a uniform grid of their boxes,
/// and the size there (interpolated from the input points').
pub(super) struct Projector<'a> {
    points: &'a [[f64; 3]],
    triangles: &'a [[u32; 3]],
    size: &'a [f64],
    grid: CellGrid,
    /// Triangles per cell, by cell index.
    cells: Vec<Vec<u32>>,
}

impl<'a> Projector<'a> {
    pub(super) fn new(points: &'a [[f64; 3]], triangles: &'a [[u32; 3]], size: &'a [f64]) -> Self {
        let mean_edge = triangles
            .iter()
            .map(|t| norm(sub(points[t[0] as usize], points[t[1] as usize])))
            .sum::<f64>()
            / triangles.len().max(1) as f64;
        // About two edges per cell, and no more than 128 cells along an axis.
        let grid = CellGrid::over(points, 2.0 * mean_edge, 128);
        let mut cells = vec![Vec::new(); grid.len()];
        for (t, tri) in triangles.iter().enumerate() {
            let (lo, hi) = bounding_box(&tri.map(|v| points[v as usize]));
            let (a, b) = (grid.coords(lo), grid.coords(hi));
            for i in a[0]..=b[0] {
                for j in a[1]..=b[1] {
                    for l in a[2]..=b[2] {
                        cells[grid.index([i, j, l])].push(t as u32);
                    }
                }
            }
        }
        Projector {
            points,
            triangles,
            size,
            grid,
            cells,
        }
    }

    /// The closest point of the input triangles to `p`, and the size there.
    pub(super) fn project(&self, p: [f64; 3]) -> ([f64; 3], f64) {
        let grid = &self.grid;
        let centre = grid.coords(p);
        let mut best: Option<(f64, [f64; 3], f64)> = None;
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
                        for &t in &self.cells[grid.index([i, j, l])] {
                            let tri = self.triangles[t as usize];
                            let corners = tri.map(|v| self.points[v as usize]);
                            let (q, bary) = closest_on_triangle(p, corners);
                            let d = norm(sub(p, q));
                            if best.is_none_or(|(bd, ..)| d < bd) {
                                let size =
                                    (0..3).map(|k| bary[k] * self.size[tri[k] as usize]).sum();
                                best = Some((d, q, size));
                            }
                        }
                    }
                }
            }
            // Every triangle that reaches into the cells seen so far has been
            // tried: a point closer than the nearest unseen cell is the closest.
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
            if let Some((d, q, size)) = best {
                if d <= covered || whole {
                    return (q, size);
                }
            } else if whole {
                return (p, self.size.first().copied().unwrap_or(1.0));
            }
            ring += 1;
        }
    }
}
