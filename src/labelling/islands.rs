//! Island removal: a fragment of a particle joins the neighbour it touches most, or
//! the matrix.

use std::collections::HashMap;

use ndarray::Array3;
use serde::Serialize;

use crate::model::MATRIX_LABEL;
use crate::shared::components::{components_by, face_neighbours, Connectivity};

/// What island removal changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct IslandReport {
    /// Fragments (components other than a particle's largest) reassigned.
    pub fragments: usize,
    pub voxels: u64,
    /// Fragments given to another particle (the rest became matrix).
    pub to_particles: usize,
}

/// Makes every particle one 6-connected component: each smaller fragment joins the
/// particle it shares the most faces with (through that particle's kept piece, or
/// fragments already joined to it), or else the matrix. Fragments are numbered in
/// raster order of their first voxel and joined in rounds, so the result is
/// deterministic.
pub fn remove_islands(labels: &mut Array3<u32>) -> IslandReport {
    let comps = components_by(
        labels,
        Connectivity::Six,
        |l| l > MATRIX_LABEL,
        |a, b| a == b,
    );
    let mut size = vec![0u64; comps.count as usize + 1];
    let mut label_of = vec![0u32; comps.count as usize + 1];
    for (&c, &l) in comps.ids.iter().zip(labels.iter()) {
        if c != 0 {
            size[c as usize] += 1;
            label_of[c as usize] = l;
        }
    }
    // The largest component of each label stays (ties: the first in raster order).
    let mut keep: HashMap<u32, u32> = HashMap::new();
    for c in 1..=comps.count {
        let l = label_of[c as usize];
        let best = keep.entry(l).or_insert(c);
        if size[c as usize] > size[*best as usize] {
            *best = c;
        }
    }
    let is_kept = |c: u32| keep[&label_of[c as usize]] == c;
    // Faces shared by each fragment with each other component.
    let mut contacts: HashMap<u32, HashMap<u32, u64>> = HashMap::new();
    for ((z, y, x), &c) in comps.ids.indexed_iter() {
        if c == 0 || is_kept(c) {
            continue;
        }
        let entry = contacts.entry(c).or_default();
        for q in face_neighbours(labels.dim(), [z, y, x]) {
            let other = comps.ids[q];
            if other != 0 && other != c {
                *entry.entry(other).or_insert(0) += 1;
            }
        }
    }
    // A fragment joins the label it shares the most faces with among components
    // already settled (kept, or joined in an earlier round), so that it is
    // connected to that label's kept component: a fragment touching only another
    // fragment waits for that one. What touches nothing settled becomes matrix.
    let mut settled: Vec<Option<u32>> = (0..=comps.count)
        .map(|c| (c != 0 && is_kept(c)).then(|| label_of[c as usize]))
        .collect();
    let mut report = IslandReport::default();
    loop {
        let mut joined = Vec::new();
        for c in 1..=comps.count {
            if settled[c as usize].is_some() {
                continue;
            }
            let mut faces: HashMap<u32, u64> = HashMap::new();
            for (&other, &n) in contacts.get(&c).into_iter().flatten() {
                if let Some(l) = settled[other as usize] {
                    *faces.entry(l).or_insert(0) += n;
                }
            }
            let best = faces
                .iter()
                .max_by_key(|&(&l, &n)| (n, std::cmp::Reverse(l)))
                .map(|(&l, _)| l);
            if let Some(l) = best {
                joined.push((c, l));
            }
        }
        if joined.is_empty() {
            break;
        }
        for (c, l) in joined {
            settled[c as usize] = Some(l);
            report.to_particles += 1;
        }
    }
    let mut target = vec![0u32; comps.count as usize + 1];
    for c in 1..=comps.count {
        if is_kept(c) {
            continue;
        }
        report.fragments += 1;
        report.voxels += size[c as usize];
        target[c as usize] = settled[c as usize].unwrap_or(MATRIX_LABEL);
    }
    ndarray::Zip::from(labels)
        .and(&comps.ids)
        .for_each(|l, &c| {
            if c != 0 && target[c as usize] != 0 {
                *l = target[c as usize];
            }
        });
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fragment that touches only another fragment follows that one to the body
    /// it joins, rather than joining a label whose body it does not touch.
    #[test]
    fn a_fragment_touching_only_a_fragment_joins_where_that_one_goes() {
        let mut l = Array3::from_elem((1, 3, 12), MATRIX_LABEL);
        for x in 0..4 {
            l[[0, 1, x]] = 2;
        }
        for x in 8..12 {
            l[[0, 0, x]] = 3;
            l[[0, 2, x]] = 4;
        }
        l[[0, 1, 4]] = 3; // a fragment of 3 on the body of 2
        l[[0, 1, 5]] = 4; // a fragment of 4 on that fragment only
        let report = remove_islands(&mut l);
        assert_eq!((report.fragments, report.to_particles), (2, 2));
        assert_eq!(l[[0, 1, 4]], 2);
        assert_eq!(l[[0, 1, 5]], 2);
    }

    #[test]
    fn fragments_join_their_neighbour_or_the_matrix() {
        let mut l = Array3::from_elem((1, 3, 10), MATRIX_LABEL);
        for x in 0..4 {
            l[[0, 1, x]] = 2; // main body of 2
        }
        l[[0, 1, 6]] = 2; // isolated fragment of 2: becomes matrix
        l[[0, 0, 8]] = 3;
        l[[0, 1, 8]] = 3;
        l[[0, 2, 8]] = 3; // body of 3
        l[[0, 1, 9]] = 2; // fragment of 2 touching 3: joins 3
        let report = remove_islands(&mut l);
        assert_eq!(
            (report.fragments, report.voxels, report.to_particles),
            (2, 2, 1)
        );
        assert_eq!(l[[0, 1, 6]], MATRIX_LABEL);
        assert_eq!(l[[0, 1, 9]], 3);
        assert_eq!(l[[0, 1, 0]], 2);
    }
}
