//! Filling: matrix pockets enclosed by one particle, undecided voxels from their
//! neighbours, and growth of particles into an allowed mask.

use ndarray::Array3;

use crate::model::{LabelVolume, MATRIX_LABEL, OUTSIDE_LABEL};
use crate::shared::components::{connected_components, face_neighbours, Connectivity};

/// Gives matrix pockets enclosed by a single particle (holes from noise) to that
/// particle. Returns the number of voxels filled.
pub fn fill_enclosed_matrix(labels: &mut LabelVolume) -> u64 {
    let comps = connected_components(&labels.data.mapv(|l| l == MATRIX_LABEL), Connectivity::Six);
    let (nz, ny, nx) = labels.data.dim();
    // Per matrix component: the single neighbouring label, u32::MAX if several or the border.
    let mut neighbour = vec![0u32; comps.count as usize + 1];
    for ((z, y, x), &c) in comps.ids.indexed_iter() {
        if c == 0 || neighbour[c as usize] == u32::MAX {
            continue;
        }
        let on_border = z == 0 || y == 0 || x == 0 || z + 1 == nz || y + 1 == ny || x + 1 == nx;
        if on_border {
            neighbour[c as usize] = u32::MAX;
            continue;
        }
        for q in [
            [z - 1, y, x],
            [z + 1, y, x],
            [z, y - 1, x],
            [z, y + 1, x],
            [z, y, x - 1],
            [z, y, x + 1],
        ] {
            let l = labels.data[q];
            if l == MATRIX_LABEL {
                continue;
            }
            let n = &mut neighbour[c as usize];
            if l == OUTSIDE_LABEL || (*n != 0 && *n != l) {
                *n = u32::MAX;
                break;
            }
            *n = l;
        }
    }
    let mut filled = 0;
    ndarray::Zip::from(&mut labels.data)
        .and(&comps.ids)
        .for_each(|l, &c| {
            let n = neighbour[c as usize];
            if c != 0 && n != 0 && n != u32::MAX {
                *l = n;
                filled += 1;
            }
        });
    filled
}

/// The most common label among the 6-neighbours of `q` that pass `accept`, ties to
/// the smaller label; None if no neighbour passes.
pub fn neighbour_majority(
    labels: &Array3<u32>,
    q: [usize; 3],
    accept: impl Fn(u32) -> bool,
) -> Option<u32> {
    let mut votes = [0u32; 6];
    let mut n = 0;
    for p in face_neighbours(labels.dim(), q) {
        let v = labels[p];
        if accept(v) {
            votes[n] = v;
            n += 1;
        }
    }
    let votes = &mut votes[..n];
    votes.sort_unstable();
    let mut best: Option<(usize, u32)> = None;
    for run in votes.chunk_by(|a, b| a == b) {
        if best.is_none_or(|(count, _)| run.len() > count) {
            best = Some((run.len(), run[0]));
        }
    }
    best.map(|(_, l)| l)
}

/// Grows particle labels (>= 2) into matrix voxels where `allowed` holds, one
/// 6-neighbour layer per step, for `steps` steps; a voxel takes the most common
/// particle label among its neighbours. Returns the voxels grown. Used to restore
/// the extent of particles segmented on a smoothed image.
pub fn grow_particles(labels: &mut Array3<u32>, allowed: &Array3<bool>, steps: usize) -> u64 {
    let mut grown = 0;
    for _ in 0..steps {
        let updates: Vec<([usize; 3], u32)> = labels
            .indexed_iter()
            .filter(|&((z, y, x), &l)| l == MATRIX_LABEL && allowed[[z, y, x]])
            .filter_map(|((z, y, x), _)| {
                neighbour_majority(labels, [z, y, x], |v| v > MATRIX_LABEL).map(|l| ([z, y, x], l))
            })
            .collect();
        if updates.is_empty() {
            break;
        }
        grown += updates.len() as u64;
        // Applied after the sweep, so the result does not depend on visiting order.
        for (q, l) in updates {
            labels[q] = l;
        }
    }
    grown
}

/// Voxels marked `undecided` take the most common label among their decided
/// 6-neighbours (not the outside), layer by layer; what is left becomes matrix.
pub fn fill_undecided(labels: &mut Array3<u32>, undecided: u32) {
    let mut pending: Vec<[usize; 3]> = labels
        .indexed_iter()
        .filter(|(_, &l)| l == undecided)
        .map(|((z, y, x), _)| [z, y, x])
        .collect();
    while !pending.is_empty() {
        let mut updates = Vec::new();
        let mut still = Vec::new();
        for &q in &pending {
            match neighbour_majority(labels, q, |v| v != undecided && v != OUTSIDE_LABEL) {
                Some(l) => updates.push((q, l)),
                None => still.push(q),
            }
        }
        if updates.is_empty() {
            break;
        }
        for (q, l) in updates {
            labels[q] = l;
        }
        pending = still;
    }
    for q in pending {
        labels[q] = MATRIX_LABEL;
    }
}
