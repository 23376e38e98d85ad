//! Vertex moves: a vertex to the best of a few candidate positions, a surface one
//! sliding along its sheet or junction curve within the volume budget.

use super::*;

impl Work<'_> {
    /// Moves vertex `v`, within what its [`Freedom`] allows, to the best of a few
    /// candidate positions if that raises the worst dihedral angle of its star. A
    /// surface vertex stays within [`MAX_SLIDE_EDGES`] of its surface edges' mean
    /// length of where the mesher put it, and within every region's volume budget.
    pub(super) fn smooth(&mut self, v: u32) -> bool {
        let star = self.live_star(v);
        if star.is_empty() {
            return false;
        }
        let surface_faces = self.tagged_faces_at(v, &star);
        let freedom = slide::freedom(v, &surface_faces, self.points, self.sample.as_ref());
        if freedom == Freedom::Held || (freedom != Freedom::Free && !self.slide) {
            return false;
        }
        let original = self.points[v as usize];
        // The ITZ's tets, flat by design, only have to stay positive.
        let star_quality = |w: &Self, p: [f64; 3]| -> f64 {
            star.iter()
                .map(|&t| {
                    let c =
                        w.tets[t as usize].map(|u| if u == v { p } else { w.points[u as usize] });
                    if w.is_frozen(t) {
                        let positive = signed_volume(c[0], c[1], c[2], c[3]) > 0.0;
                        if positive {
                            f64::INFINITY
                        } else {
                            0.0
                        }
                    } else {
                        quality(c)
                    }
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mut best = star_quality(self, original);
        let mut best_p = original;
        // The centroid of the neighbours it moves among (the star's other vertices,
        // its sheet's, or the ends of its curve), and steps towards it and along the
        // axes, scaled by the mean length of the edges to them.
        let mut neighbours: Vec<u32> = match freedom {
            Freedom::Free => star
                .iter()
                .flat_map(|&t| self.tets[t as usize])
                .filter(|&u| u != v)
                .collect(),
            Freedom::Curve { ends, .. } => ends.to_vec(),
            _ => surface_faces
                .iter()
                .flat_map(|(f, _)| *f)
                .filter(|&u| u != v)
                .collect(),
        };
        neighbours.sort_unstable();
        neighbours.dedup();
        let n = neighbours.len() as f64;
        let centroid = [0, 1, 2].map(|k| {
            neighbours
                .iter()
                .map(|&u| self.points[u as usize][k])
                .sum::<f64>()
                / n
        });
        let mean_edge = neighbours
            .iter()
            .map(|&u| norm(sub(self.points[u as usize], original)))
            .sum::<f64>()
            / n;
        let on_surface = freedom != Freedom::Free;
        let origin = self.origin[v as usize];
        if on_surface && self.slide_limit[v as usize].is_nan() {
            self.slide_limit[v as usize] = MAX_SLIDE_EDGES * mean_edge;
        }
        let slide_limit = self.slide_limit[v as usize];
        let sample = self.sample;
        let allowed = |w: &Self, p: [f64; 3]| -> bool {
            if !on_surface {
                return true;
            }
            norm(sub(p, origin)) <= slide_limit
                && w.region_gain(v, &star, p).iter().all(|&(r, d)| {
                    (w.region_change[r as usize] + d).abs()
                        <= w.max_change * w.region_volume[r as usize]
                })
        };
        for round in 0..3 {
            let mut improved = false;
            for target in candidates(best_p, centroid, mean_edge * [0.1, 0.04, 0.015][round]) {
                let Some(c) = freedom.constrain(original, target, sample.as_ref()) else {
                    continue;
                };
                let q = star_quality(self, c);
                if q > best + 1e-9 && allowed(self, c) {
                    best = q;
                    best_p = c;
                    improved = true;
                }
            }
            if !improved {
                break;
            }
        }
        if best_p == original {
            return false;
        }
        if on_surface {
            for (r, d) in self.region_gain(v, &star, best_p) {
                self.region_change[r as usize] += d;
            }
            self.surface_moves += 1;
        }
        self.points[v as usize] = best_p;
        true
    }
}

impl Work<'_> {
    /// Volume each region of `star` would gain with vertex `v` at `p` (surface
    /// vertices only: an interior vertex's star is one region, whose volume it
    /// cannot change).
    fn region_gain(&self, v: u32, star: &[u32], p: [f64; 3]) -> Vec<(u32, f64)> {
        let mut gain: Vec<(u32, f64)> = Vec::new();
        for &t in star {
            let tet = self.tets[t as usize];
            let moved = tet.map(|u| if u == v { p } else { self.points[u as usize] });
            let d = signed_volume(moved[0], moved[1], moved[2], moved[3]) - self.tet_volume(t);
            let r = self.region[t as usize];
            match gain.iter_mut().find(|(q, _)| *q == r) {
                Some(g) => g.1 += d,
                None => gain.push((r, d)),
            }
        }
        gain
    }
}

/// Where a vertex at `from` may go next: towards `centroid` (all, half, a quarter
/// of the way) and `step` along each axis.
fn candidates(from: [f64; 3], centroid: [f64; 3], step: f64) -> Vec<[f64; 3]> {
    let mut targets = vec![centroid];
    for f in [0.5, 0.25] {
        targets.push([0, 1, 2].map(|k| from[k] + f * (centroid[k] - from[k])));
    }
    for k in 0..3 {
        for s in [-1.0, 1.0] {
            let mut c = from;
            c[k] += s * step;
            targets.push(c);
        }
    }
    targets
}
