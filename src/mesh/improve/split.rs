//! Edge splits, the last resort for a sliver that flips, moves and reassignment
//! leave below the bound: a vertex at the middle of one of its edges (on the
//! edge's sheet or junction curve if it has one, so no surface changes), then
//! moved within its freedom. The split is kept only if it raises the worst
//! quality of the tets around the edge and leaves no more of them below the
//! bound, else undone.

use super::*;

/// What a split changed, to undo it.
struct SplitUndo {
    edge: [u32; 2],
    first_new_tet: usize,
    around: Vec<u32>,
    /// The tagged faces on the edge, before the split.
    faces: Vec<([u32; 3], u32)>,
    region_change: Vec<(u32, f64)>,
    surface_moves: usize,
}

/// The worst quality of some tets and how many of them are below the bound.
#[derive(Clone, Copy)]
struct Worst {
    quality: f64,
    below_bound: usize,
}

impl Worst {
    fn of(qualities: impl Iterator<Item = f64>) -> Worst {
        qualities.fold(
            Worst {
                quality: f64::INFINITY,
                below_bound: 0,
            },
            |w, q| Worst {
                quality: w.quality.min(q),
                below_bound: w.below_bound + usize::from(q < HARD_SLIVER_DEG),
            },
        )
    }

    /// A better worst, and no more tets below the bound (a split doubles the tets
    /// around the edge: halves of a sliver may both stay slivers).
    fn better_than(self, before: Worst) -> bool {
        self.quality > before.quality + 1e-9 && self.below_bound <= before.below_bound
    }
}

impl Work<'_> {
    /// Splits edge `(a, b)` at its midpoint and moves the new vertex to raise the
    /// worst quality of its star. Edges on the sample surface are left alone: their
    /// midpoint is off the cylinder. Whether the split was kept.
    pub(super) fn split_edge(&mut self, a: u32, b: u32) -> bool {
        let around: Vec<u32> = self
            .live_star(a)
            .into_iter()
            .filter(|&s| self.tets[s as usize].contains(&b))
            .collect();
        if around.is_empty() || around.iter().any(|&s| self.is_frozen(s)) {
            return false;
        }
        let mut on_edge: Vec<([u32; 3], u32)> = Vec::new();
        for &s in &around {
            let tet = self.tets[s as usize];
            for k in 0..4 {
                if tet[k] == a || tet[k] == b {
                    continue;
                }
                if let Some(&(face, id)) = self.faces.get(&face_key(face_opposite(tet, k))) {
                    if !on_edge.iter().any(|f| f.0 == face) {
                        on_edge.push((face, id));
                    }
                }
            }
        }
        let outer = |id: u32| self.tags.face_tag(id).is_none_or(|tag| tag.is_outer());
        if on_edge.iter().any(|&(_, id)| outer(id)) {
            return false;
        }
        let before = Worst::of(around.iter().map(|&s| self.q(s as usize)));
        let regions: Vec<u32> = around.iter().map(|&s| self.region[s as usize]).collect();
        let undo = SplitUndo {
            edge: [a, b],
            first_new_tet: self.tets.len(),
            around: around.clone(),
            faces: on_edge.clone(),
            region_change: regions
                .iter()
                .map(|&r| (r, self.region_change[r as usize]))
                .collect(),
            surface_moves: self.surface_moves,
        };
        let [pa, pb] = [a, b].map(|v| self.points[v as usize]);
        let middle = [0, 1, 2].map(|k| 0.5 * (pa[k] + pb[k]));
        let m = self.points.len() as u32;
        self.points.push(middle);
        self.star.push(Vec::new());
        self.origin.push(middle);
        // The new vertex's neighbours on the edge are half an edge away.
        self.slide_limit
            .push(MAX_SLIDE_EDGES * 0.5 * norm(sub(pb, pa)));
        let with = |t: [u32; 4], from: u32| t.map(|v| if v == from { m } else { v });
        for (&s, &r) in around.iter().zip(&regions) {
            let tet = self.tets[s as usize];
            self.kill(s);
            self.add(with(tet, b), r);
            self.add(with(tet, a), r);
            self.region_tets[r as usize] += 1;
        }
        for &(face, id) in &on_edge {
            self.faces.remove(&face_key(face));
            for from in [b, a] {
                let half = face.map(|v| if v == from { m } else { v });
                self.faces.insert(face_key(half), (half, id));
            }
        }
        self.smooth(m);
        let after = Worst::of((undo.first_new_tet..self.tets.len()).map(|t| self.q(t)));
        if after.better_than(before) {
            return true;
        }
        self.undo_split(m, undo);
        false
    }

    fn undo_split(&mut self, m: u32, undo: SplitUndo) {
        let first = undo.first_new_tet;
        let touched: Vec<u32> = self.tets[first..]
            .iter()
            .flatten()
            .copied()
            .filter(|&v| v != m)
            .collect();
        self.tets.truncate(first);
        self.region.truncate(first);
        self.alive.truncate(first);
        for v in touched {
            self.star[v as usize].retain(|&t| (t as usize) < first);
        }
        for &s in &undo.around {
            self.alive[s as usize] = true;
            self.region_tets[self.region[s as usize] as usize] -= 1;
        }
        for &(face, id) in &undo.faces {
            for from in undo.edge {
                let half = face.map(|v| if v == from { m } else { v });
                self.faces.remove(&face_key(half));
            }
            self.faces.insert(face_key(face), (face, id));
        }
        for (r, change) in undo.region_change {
            self.region_change[r as usize] = change;
        }
        self.surface_moves = undo.surface_moves;
        self.points.pop();
        self.star.pop();
        self.origin.pop();
        self.slide_limit.pop();
    }

    /// Splits an edge of tet `t`: the longest whose split is kept.
    pub(super) fn split_an_edge(&mut self, t: u32) -> bool {
        let tet = self.tets[t as usize];
        let mut edges: Vec<(f64, u32, u32)> = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
            .iter()
            .map(|&(i, j)| {
                let (a, b) = (tet[i], tet[j]);
                let length = norm(sub(self.points[a as usize], self.points[b as usize]));
                (length, a, b)
            })
            .collect();
        edges.sort_by(|x, y| y.0.total_cmp(&x.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        edges.into_iter().any(|(_, a, b)| self.split_edge(a, b))
    }
}
