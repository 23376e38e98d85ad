//! Re-triangulations inside one region: 2-3 face flips and edge removal (the
//! tets around an interior edge to the best triangulation of their ring).

use super::*;

impl Work<'_> {
    /// The other tet on face `f` of tet `t` (the face opposite vertex `k`).
    pub(super) fn across(&self, t: u32, k: usize) -> Option<u32> {
        let tet = self.tets[t as usize];
        let face: Vec<u32> = (0..4).filter(|&i| i != k).map(|i| tet[i]).collect();
        self.live_star(face[0])
            .into_iter()
            .find(|&o| o != t && face.iter().all(|v| self.tets[o as usize].contains(v)))
    }

    /// Replaces tets `t` and its neighbour across the face opposite corner `k` by
    /// three tets around the edge joining their apexes, if both are of one region
    /// and that raises the worst dihedral angle.
    pub(super) fn flip_2_3(&mut self, t: u32, k: usize) -> bool {
        let Some(o) = self.across(t, k) else {
            return false;
        };
        if self.region[t as usize] != self.region[o as usize] {
            return false;
        }
        let tt = self.tets[t as usize];
        let d = tt[k];
        let e = *self.tets[o as usize]
            .iter()
            .find(|v| !tt.contains(v))
            .expect("two tets on one face differ in one vertex");
        // The face in t's orientation, seen from d: (a, b, c) with t = (a, b, c, d)
        // positive after an even permutation.
        let [a, b, c] = face_opposite(tt, k);
        let new = [[a, b, e, d], [b, c, e, d], [c, a, e, d]];
        let before = self.q(t as usize).min(self.q(o as usize));
        let after = new
            .iter()
            .map(|&n| quality(self.corners(n)))
            .fold(f64::INFINITY, f64::min);
        if after <= before + 1e-9 {
            return false;
        }
        let region = self.region[t as usize];
        self.kill(t);
        self.kill(o);
        for n in new {
            self.add(n, region);
        }
        true
    }

    /// Removes edge `(a, b)` of tet `t` if every tet around it is of one region and
    /// the best re-triangulation of the ring raises the worst dihedral angle.
    pub(super) fn remove_edge(&mut self, t: u32, a: u32, b: u32) -> bool {
        let region = self.region[t as usize];
        let around: Vec<u32> = self
            .live_star(a)
            .into_iter()
            .filter(|&s| self.tets[s as usize].contains(&b))
            .collect();
        if around.len() < 3 || around.len() > 7 {
            return false;
        }
        if around.iter().any(|&s| self.region[s as usize] != region) {
            return false;
        }
        let Some(ring) = self.ring(&around, a, b) else {
            return false;
        };
        let before = around
            .iter()
            .map(|&s| self.q(s as usize))
            .fold(f64::INFINITY, f64::min);
        let Some((after, triangles)) = self.best_ring_triangulation(&ring, a, b) else {
            return false;
        };
        if after <= before + 1e-9 {
            return false;
        }
        for s in around {
            self.kill(s);
        }
        for [i, j, k] in triangles {
            self.add([ring[i], ring[k], ring[j], a], region);
            self.add([ring[i], ring[j], ring[k], b], region);
        }
        true
    }

    /// The vertices around edge `(a, b)` in order, such that `(r_i, r_i+1, a, b)`
    /// is positively oriented; None if the tets do not close a ring (a boundary edge).
    fn ring(&self, around: &[u32], a: u32, b: u32) -> Option<Vec<u32>> {
        // Each tet around the edge is (a, b, p, q) up to orientation: a link p -> q.
        let mut next: HashMap<u32, u32> = HashMap::new();
        for &s in around {
            let tet = self.tets[s as usize];
            let others: Vec<u32> = tet.iter().copied().filter(|&v| v != a && v != b).collect();
            let (p, q) = (others[0], others[1]);
            let oriented = signed_volume(
                self.points[p as usize],
                self.points[q as usize],
                self.points[a as usize],
                self.points[b as usize],
            ) > 0.0;
            let (p, q) = if oriented { (p, q) } else { (q, p) };
            if next.insert(p, q).is_some() {
                return None;
            }
        }
        let start = *next.keys().min()?;
        let mut ring = vec![start];
        let mut at = *next.get(&start)?;
        while at != start {
            if ring.len() >= around.len() {
                return None;
            }
            ring.push(at);
            at = *next.get(&at)?;
        }
        (ring.len() == around.len()).then_some(ring)
    }

    /// The triangulation of the ring polygon whose tets (each triangle joined to
    /// `a` and to `b`) have the largest worst dihedral angle, by dynamic programming.
    #[allow(clippy::type_complexity)]
    fn best_ring_triangulation(
        &self,
        ring: &[u32],
        a: u32,
        b: u32,
    ) -> Option<(f64, Vec<[usize; 3]>)> {
        let n = ring.len();
        let tri = |i: usize, j: usize, k: usize| -> f64 {
            let up = quality(self.corners([ring[i], ring[k], ring[j], a]));
            let down = quality(self.corners([ring[i], ring[j], ring[k], b]));
            up.min(down)
        };
        // best[i][j]: the best worst quality of the polygon ring[i..=j].
        let mut best = vec![vec![f64::INFINITY; n]; n];
        let mut split = vec![vec![usize::MAX; n]; n];
        for len in 2..n {
            for i in 0..n - len {
                let j = i + len;
                best[i][j] = f64::NEG_INFINITY;
                for k in i + 1..j {
                    let left = if k - i >= 2 {
                        best[i][k]
                    } else {
                        f64::INFINITY
                    };
                    let right = if j - k >= 2 {
                        best[k][j]
                    } else {
                        f64::INFINITY
                    };
                    let q = tri(i, k, j).min(left).min(right);
                    if q > best[i][j] {
                        best[i][j] = q;
                        split[i][j] = k;
                    }
                }
            }
        }
        let quality = best[0][n - 1];
        if quality <= 0.0 {
            return None;
        }
        let mut triangles = Vec::with_capacity(n - 2);
        let mut todo = vec![(0, n - 1)];
        while let Some((i, j)) = todo.pop() {
            if j - i < 2 {
                continue;
            }
            let k = split[i][j];
            triangles.push([i, k, j]);
            todo.push((i, k));
            todo.push((k, j));
        }
        Some((quality, triangles))
    }
}
