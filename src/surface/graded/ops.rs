//! The remeshing's operations: splits of long edges, collapses of short ones,
//! flips towards regular valences and larger angles.

use super::*;

impl Work {
    pub(super) fn split_long_edges(&mut self) {
        for _ in 0..8 {
            let mut long: Vec<(f64, u32, u32)> = self
                .edges()
                .into_iter()
                .filter_map(|(a, b)| {
                    let ratio = self.length(a, b) / self.target(a, b);
                    (ratio > SPLIT_ABOVE).then_some((ratio, a, b))
                })
                .collect();
            if long.is_empty() {
                return;
            }
            long.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
            let mut split = 0;
            for (_, a, b) in long {
                if self.length(a, b) > SPLIT_ABOVE * self.target(a, b) && self.split(a, b) {
                    split += 1;
                }
            }
            if split == 0 {
                return;
            }
        }
    }

    /// Splits an interior edge at its midpoint.
    pub(super) fn split(&mut self, a: u32, b: u32) -> bool {
        if self.at_held(a, b) {
            return false;
        }
        let Some((faces, _)) = self.interior_edge(a, b) else {
            return false;
        };
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let m = self.pos.len() as u32;
        self.pos.push([0, 1, 2].map(|k| 0.5 * (pa[k] + pb[k])));
        self.size.push(self.target(a, b));
        self.origin.push(None);
        self.held.push(false);
        self.at.push(Vec::new());
        for t in faces {
            let tri = self.tris[t as usize];
            let k = (0..3)
                .find(|&k| {
                    let (x, y) = (tri[k], tri[(k + 1) % 3]);
                    (x, y) == (a, b) || (x, y) == (b, a)
                })
                .unwrap();
            let (x, y, z) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            self.remove_triangle(t);
            self.add_triangle([x, m, z]);
            self.add_triangle([m, y, z]);
        }
        true
    }

    pub(super) fn collapse_short_edges(&mut self) {
        let mut short: Vec<(f64, u32, u32)> = self
            .edges()
            .into_iter()
            .filter_map(|(a, b)| {
                let ratio = self.length(a, b) / self.target(a, b);
                (ratio < COLLAPSE_BELOW).then_some((ratio, a, b))
            })
            .collect();
        short.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        for (_, a, b) in short {
            let alive = |w: &Work, v: u32| !w.at[v as usize].is_empty();
            if alive(self, a)
                && alive(self, b)
                && self.length(a, b) < COLLAPSE_BELOW * self.target(a, b)
            {
                self.collapse(a, b);
            }
        }
    }

    /// Collapses edge (a, b) of two free vertices into its midpoint if that
    /// keeps the patch valid.
    pub(super) fn collapse(&mut self, a: u32, b: u32) -> bool {
        if self.at_held(a, b) {
            return false;
        }
        let (pa, pb) = (self.pos[a as usize], self.pos[b as usize]);
        let place = [0, 1, 2].map(|k| 0.5 * (pa[k] + pb[k]));
        let (keep, gone) = (a, b);
        let Some((faces, opposite)) = self.interior_edge(a, b) else {
            return false;
        };
        // Link condition: a and b share exactly the two vertices across the edge.
        let (na, nb) = (self.neighbours(a), self.neighbours(b));
        let common: Vec<u32> = na
            .iter()
            .copied()
            .filter(|x| nb.binary_search(x).is_ok())
            .collect();
        if common.len() != 2 || !common.contains(&opposite[0]) || !common.contains(&opposite[1]) {
            return false;
        }
        // Neither vertex across may be left with two edges.
        if opposite.iter().any(|&c| self.neighbours(c).len() <= 3) {
            return false;
        }
        let new_size = self.target(a, b);
        // No new edge longer than the split bound, no triangle turned or thin.
        for &v in na.iter().chain(&nb) {
            if v == a || v == b {
                continue;
            }
            let length = norm(sub(place, self.pos[v as usize]));
            if length > SPLIT_ABOVE * 0.5 * (new_size + self.size[v as usize]) {
                return false;
            }
        }
        let changed: Vec<u32> = self.at[a as usize]
            .iter()
            .chain(&self.at[b as usize])
            .copied()
            .filter(|t| !faces.contains(t))
            .collect::<BTreeSet<u32>>()
            .into_iter()
            .collect();
        for &t in &changed {
            let before = self.corners(t);
            let after = self.tris[t as usize].map(|v| {
                if v == a || v == b {
                    place
                } else {
                    self.pos[v as usize]
                }
            });
            let (Some(n0), Some(n1)) =
                (unit(triangle_normal(before)), unit(triangle_normal(after)))
            else {
                return false;
            };
            if dot(n0, n1) < MAX_TURN_COS
                || min_angle_deg(after) < MIN_ANGLE_DEG.min(min_angle_deg(before))
            {
                return false;
            }
        }
        for t in faces {
            self.remove_triangle(t);
        }
        for t in self.at[gone as usize].clone() {
            let tri = self.tris[t as usize].map(|v| if v == gone { keep } else { v });
            self.remove_triangle(t);
            self.add_triangle(tri);
        }
        self.pos[keep as usize] = place;
        self.size[keep as usize] = new_size;
        self.origin[keep as usize] = None;
        true
    }

    pub(super) fn equalize_valences(&mut self) {
        let border: Vec<bool> = {
            let mut border = vec![false; self.pos.len()];
            for (a, b) in self.edges() {
                if self.edge_triangles(a, b).len() != 2 {
                    border[a as usize] = true;
                    border[b as usize] = true;
                }
            }
            border
        };
        let ideal = |v: u32| if border[v as usize] { 4 } else { 6 };
        for (a, b) in self.edges() {
            if self.at_held(a, b) {
                continue;
            }
            let Some((faces, [c, d])) = self.interior_edge(a, b) else {
                continue;
            };
            // A new edge between two held vertices would be a chord across the
            // border, cutting the neighbouring patch where it meets this one at
            // a sharp angle.
            if self.neighbours(c).contains(&d) || (self.held[c as usize] && self.held[d as usize]) {
                continue;
            }
            let valence = |v: u32| self.neighbours(v).len() as i64;
            let deviation = |va: i64, vb: i64, vc: i64, vd: i64| {
                (va - ideal(a)).abs()
                    + (vb - ideal(b)).abs()
                    + (vc - ideal(c)).abs()
                    + (vd - ideal(d)).abs()
            };
            let (va, vb, vc, vd) = (valence(a), valence(b), valence(c), valence(d));
            if va <= 3 || vb <= 3 {
                continue;
            }
            if deviation(va - 1, vb - 1, vc + 1, vd + 1) >= deviation(va, vb, vc, vd) {
                continue;
            }
            self.flip(faces, a, b, c, d);
        }
    }

    /// Flips edges whose two triangles lie nearly in one plane where that raises
    /// their smallest angle (towards a Delaunay triangulation): a thin surface
    /// triangle makes thin tets on it.
    pub(super) fn improve_angles(&mut self) {
        for _ in 0..ANGLE_FLIP_PASSES {
            let mut flipped = 0;
            for (a, b) in self.edges() {
                if self.at_held(a, b) {
                    continue;
                }
                let Some((faces, [c, d])) = self.interior_edge(a, b) else {
                    continue;
                };
                if self.neighbours(c).contains(&d)
                    || (self.held[c as usize] && self.held[d as usize])
                {
                    continue;
                }
                let normals = faces.map(|t| unit(triangle_normal(self.corners(t))));
                let (Some(n0), Some(n1)) = (normals[0], normals[1]) else {
                    continue;
                };
                if dot(n0, n1) < PLANAR_COS {
                    continue;
                }
                let old = faces
                    .iter()
                    .map(|&t| min_angle_deg(self.corners(t)))
                    .fold(f64::INFINITY, f64::min);
                let new = [[a, c, d], [b, c, d]]
                    .iter()
                    .map(|t| min_angle_deg(t.map(|v| self.pos[v as usize])))
                    .fold(f64::INFINITY, f64::min);
                if new > old + 1.0 && self.flip(faces, a, b, c, d) {
                    flipped += 1;
                }
            }
            if flipped == 0 {
                return;
            }
        }
    }

    /// Flips edge (a, b) to (c, d) if the two new triangles keep the old ones'
    /// orientation and no angle drops below the lesser of `MIN_ANGLE_DEG` and
    /// the old triangles' smallest.
    pub(super) fn flip(&mut self, faces: [u32; 2], a: u32, b: u32, c: u32, d: u32) -> bool {
        // The triangle with a before b in its order keeps its orientation.
        let first = self.tris[faces[0] as usize];
        let k = first.iter().position(|&x| x == a).unwrap();
        let (x, y) = if first[(k + 1) % 3] == b {
            (a, b)
        } else {
            (b, a)
        };
        // first is (x, y, c0) with c0 its opposite vertex.
        let c0 = if first.contains(&c) { c } else { d };
        let d0 = if c0 == c { d } else { c };
        let new = [[x, d0, c0], [y, c0, d0]];
        let old_min = faces
            .iter()
            .map(|&t| min_angle_deg(self.corners(t)))
            .fold(f64::INFINITY, f64::min);
        let old_normal = faces
            .iter()
            .map(|&t| triangle_normal(self.corners(t)))
            .fold([0.0; 3], |s, n| [s[0] + n[0], s[1] + n[1], s[2] + n[2]]);
        let Some(old_normal) = unit(old_normal) else {
            return false;
        };
        for tri in new {
            let p = tri.map(|v| self.pos[v as usize]);
            let Some(n) = unit(triangle_normal(p)) else {
                return false;
            };
            if dot(n, old_normal) < MAX_TURN_COS || min_angle_deg(p) < MIN_ANGLE_DEG.min(old_min) {
                return false;
            }
        }
        for t in faces {
            self.remove_triangle(t);
        }
        for tri in new {
            self.add_triangle(tri);
        }
        true
    }
}
