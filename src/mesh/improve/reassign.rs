//! Slivers squeezed between surface triangles given to the region across them
//! (or dropped at the outside), the tags of their faces following, unless that
//! makes a region touch itself along an edge or at a vertex.

use super::*;

impl Work<'_> {
    /// The region across face `k` of tet `t` (0 for the outside).
    fn region_across(&self, t: u32, k: usize) -> u32 {
        self.across(t, k)
            .map_or(OUTSIDE_LABEL, |o| self.region[o as usize])
    }

    /// The tag of a face between regions `a` and `b`, if the mesh has that tag;
    /// `outer` is the part of the sample surface a face on the outside lies on.
    fn tag_between(&self, a: u32, b: u32, outer: Option<SampleFace>) -> Option<u32> {
        let (lo, hi) = (a.min(b), a.max(b));
        let tag = match (lo, hi) {
            // The ITZ's faces on the sample surface are the plane's own.
            (OUTSIDE_LABEL, p) if Some(p) == self.frozen => outer?.tag_of(MATRIX_LABEL),
            (MATRIX_LABEL, p) if Some(p) == self.frozen => FaceTag::ItzMortar(self.itz_particle?),
            (p, q) if Some(q) == self.frozen => FaceTag::Interface(p),
            (OUTSIDE_LABEL, p) => outer?.tag_of(p),
            (MATRIX_LABEL, p) => FaceTag::Interface(p),
            (p, q) => FaceTag::Contact(p, q),
        };
        self.tags.face_id(tag)
    }

    /// Around the tets holding every vertex of `common` (a vertex, or an edge's
    /// two), with tet `t` counted in `t_region`: how many pieces, beyond one, the
    /// tets of `region` and the others (the outside included) each fall into,
    /// joined through faces holding `common`. Nonzero where `region`'s boundary
    /// pinches: two sheets on one edge, or two cones at one vertex.
    fn pieces_beyond_one(&self, common: &[u32], t: u32, t_region: u32, region: u32) -> usize {
        let tets: Vec<u32> = self
            .live_star(common[0])
            .into_iter()
            .filter(|&s| common.iter().all(|v| self.tets[s as usize].contains(v)))
            .collect();
        let in_region = |i: usize| match tets.get(i) {
            Some(&s) if s == t => t_region == region,
            Some(&s) => self.region[s as usize] == region,
            None => region == OUTSIDE_LABEL,
        };
        // Union-find over the tets and, last, the outside.
        let outside = tets.len();
        let mut parent: Vec<usize> = (0..=outside).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut on_face: HashMap<[u32; 3], usize> = HashMap::new();
        for (i, &s) in tets.iter().enumerate() {
            let tet = self.tets[s as usize];
            for w in tet.iter().filter(|w| !common.contains(w)) {
                let mut key = [0; 3];
                for (slot, &x) in key.iter_mut().zip(tet.iter().filter(|&x| x != w)) {
                    *slot = x;
                }
                key.sort_unstable();
                if let Some(j) = on_face.remove(&key) {
                    if in_region(i) == in_region(j) {
                        let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                        parent[a] = b;
                    }
                } else {
                    on_face.insert(key, i);
                }
            }
        }
        // Faces met once are on the mesh's boundary, against the outside.
        for &i in on_face.values() {
            if in_region(i) == in_region(outside) {
                let (a, b) = (root(&mut parent, i), root(&mut parent, outside));
                parent[a] = b;
            }
        }
        // The outside counts only where the mesh's boundary passes here.
        let nodes = if on_face.is_empty() {
            outside
        } else {
            outside + 1
        };
        let mut roots = [
            std::collections::BTreeSet::new(),
            std::collections::BTreeSet::new(),
        ];
        for i in 0..nodes {
            let r = root(&mut parent, i);
            roots[in_region(i) as usize].insert(r);
        }
        roots.iter().map(|r| r.len().saturating_sub(1)).sum()
    }

    /// Whether giving tet `t` from `own` to `to` pinches a particle's or pore's
    /// boundary at one of the tet's vertices or edges more than it was: a region
    /// touching itself along an edge or at a vertex, which DEM codes and
    /// per-particle STLs reject (the matrix may).
    fn pinches(&self, t: u32, own: u32, to: u32) -> bool {
        let tet = self.tets[t as usize];
        let mut around: Vec<Vec<u32>> = tet.iter().map(|&v| vec![v]).collect();
        for i in 0..4 {
            for j in i + 1..4 {
                around.push(vec![tet[i], tet[j]]);
            }
        }
        // The ITZ is a layer, not a body: it may touch itself where it thinned
        // to nothing.
        [own, to]
            .into_iter()
            .filter(|&r| r > MATRIX_LABEL && Some(r) != self.frozen)
            .any(|region| {
                around.iter().any(|common| {
                    self.pieces_beyond_one(common, t, to, region)
                        > self.pieces_beyond_one(common, t, own, region)
                })
            })
    }

    /// Gives sliver `t` to the region that shares two or more of its faces, if
    /// every face it then has towards another region has a tag in the mesh and no
    /// region's volume moves by more than `max_change` of its own. Returns whether
    /// the tet was dropped (given to the outside) or reassigned.
    pub(super) fn reassign(&mut self, t: u32, max_change: f64) -> Option<bool> {
        let own = self.region[t as usize];
        let across: [u32; 4] = [0, 1, 2, 3].map(|k| self.region_across(t, k));
        // A tet below the bound may also go to a region that shares one face with
        // it (never to the outside: its other vertices may be off the sample surface).
        let hard = self.q(t as usize) < HARD_SLIVER_DEG;
        let max_change = if hard {
            HARD_SLIVER_VOLUME_FACTOR * max_change
        } else {
            max_change
        };
        let mut best: Option<(usize, u32)> = None;
        for &r in &across {
            let shared = across.iter().filter(|&&x| x == r).count();
            let enough = shared >= 2 || (hard && shared == 1 && r != OUTSIDE_LABEL);
            // A sliver may go into the ITZ (squeezed between it and the sample
            // surface or another layer), never out of it: its tets are not worked on.
            if r != own && enough && best.is_none_or(|(n, b)| shared > n || (shared == n && r < b))
            {
                best = Some((shared, r));
            }
        }
        let (_, to) = best?;
        if self.region_tets[own as usize] <= 1 {
            return None;
        }
        let tet = self.tets[t as usize];
        let faces: [[u32; 3]; 4] = [0, 1, 2, 3].map(|k| face_opposite(tet, k));
        // A matrix face that becomes outer takes the tag of the outer faces it
        // replaces; they must agree.
        let mut outer = None;
        for (face, &r) in faces.iter().zip(&across) {
            if r == OUTSIDE_LABEL {
                let (_, id) = self.faces.get(&face_key(*face))?;
                let tag = self.tags.face_tag(*id)?;
                if outer.is_some_and(|o| o != tag) {
                    return None;
                }
                outer = Some(tag);
            }
        }
        // The part of the sample surface the outer faces lie on; else the one the
        // tet lies on (a tet with two faces on the outside has all four vertices on it).
        let outer = outer.and_then(|t| t.sample_face()).or_else(|| {
            let sample = self.sample.as_ref()?;
            tet.iter()
                .map(|&v| OnSample::of(sample, self.points[v as usize]))
                .reduce(OnSample::and)?
                .sample_face()
        });
        // The particle whose layer a face between the layer and the matrix is of,
        // should one appear: from the sliver's faces on the layer, on either side.
        self.itz_particle = faces.iter().find_map(|f| {
            let (_, id) = self.faces.get(&face_key(*f))?;
            match self.tags.face_tag(*id)? {
                FaceTag::ItzMortar(l) | FaceTag::Interface(l) => Some(l),
                _ => None,
            }
        });
        let mut new_faces = Vec::new();
        for (face, &r) in faces.iter().zip(&across) {
            if r != to {
                new_faces.push((*face, self.tag_between(to, r, outer)?));
            }
        }
        let volume = signed_volume(
            self.points[tet[0] as usize],
            self.points[tet[1] as usize],
            self.points[tet[2] as usize],
            self.points[tet[3] as usize],
        );
        // The ITZ takes what slivers it is given without a budget of its own: the
        // layer is thin, and a sliver squeezed between two layers is layer.
        let within = |r: u32, change: f64| {
            r == OUTSIDE_LABEL
                || Some(r) == self.frozen
                || (change.abs() <= max_change * self.region_volume[r as usize])
        };
        if !within(own, self.region_change[own as usize] - volume)
            || !within(to, self.region_change[to as usize] + volume)
        {
            return None;
        }
        if self.pinches(t, own, to) {
            return None;
        }
        for face in faces {
            self.faces.remove(&face_key(face));
        }
        for (face, id) in new_faces {
            self.faces.insert(face_key(face), (face, id));
        }
        self.region_change[own as usize] -= volume;
        self.region_tets[own as usize] -= 1;
        if to == OUTSIDE_LABEL {
            self.kill(t);
            Some(true)
        } else {
            self.region_change[to as usize] += volume;
            self.region_tets[to as usize] += 1;
            self.region[t as usize] = to;
            Some(false)
        }
    }
}
