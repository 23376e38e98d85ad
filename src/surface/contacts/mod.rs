//! Voxel contacts resolved before the surfaces: a region whose voxels touch only
//! along an edge or at a corner has a boundary that is not a 2-manifold there (four
//! faces at an edge, two cones at a vertex). DEM codes reject such particle
//! surfaces and FE users expect one body per region, so a voxel is added to or
//! taken from a region at each such contact (two at once where no single change
//! helps: a corner contact, or a one-voxel tunnel of matrix, needs a face path).
//!
//! The test is per 2x2x2 cell of voxels around a voxel corner: the boundary of a
//! region is a manifold disk there when its voxels in the cell, and the others,
//! are each face-connected within the cell and none of the cell's six 2x2 layers
//! (the voxels around one of the corner's six half-edges) holds the region on one
//! diagonal only. A change of one voxel touches the eight cells around it; it is
//! made only when it lowers the count of such (cell, region) contacts there (a pair
//! in one cell: in the 27 cells around that cell), so the count falls with every
//! change and the pass ends. Changes keep every region face-connected (the voxel's
//! face neighbours of the region it leaves stay connected around it; only a pair
//! may split the matrix) and never empty one; the outside (label 0) is never
//! changed. Cells are visited in raster order, so the result does not depend on the
//! thread count.
//!
//! A voxel whose face neighbours are one body and the outside only (a pit of mortar
//! one voxel wide in a particle's cut face) is given to that body first: smoothing
//! would shrink the pit to a line on the sample surface, where the body's boundary
//! would pinch.

use std::collections::BTreeSet;

use ndarray::Array3;
use rayon::prelude::*;
use serde::Serialize;

use crate::model::{LabelVolume, MATRIX_LABEL, OUTSIDE_LABEL};

mod cells;
use cells::{
    cell_contacts, cell_voxels, contact_cells, contacts_around, contacts_near, face_neighbours,
    label_at, Cell,
};

/// What resolving the voxel contacts changed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ContactReport {
    /// (cell, region) contacts found: a region's voxels touching along an edge or at
    /// a corner only, in one 2x2x2 cell.
    pub contacts: usize,
    /// Voxels whose face neighbours were one body and the outside, given to it.
    pub pits_filled: u64,
    /// Voxels given to a particle or pore, and taken from one (pits included).
    pub voxels_added: u64,
    pub voxels_removed: u64,
    /// The particle or pore whose voxel count changed most, relative to its size:
    /// label, voxels before, signed change.
    pub largest_change: Option<(u32, u64, i64)>,
    /// Contacts no single voxel change could resolve (none on any scan so far).
    pub unresolved: usize,
}

/// A voxel and the label it is given.
type Change = ([i64; 3], u32);

/// Regions whose contacts are resolved: every label but the outside and the matrix.
fn is_body(label: u32) -> bool {
    label > MATRIX_LABEL
}

/// `labels` with its voxel contacts resolved: borrowed when it has none.
pub fn resolved(labels: &LabelVolume) -> (std::borrow::Cow<'_, LabelVolume>, ContactReport) {
    let pits = pit_voxels(&labels.data);
    if pits.is_empty() && contact_cells(&labels.data).is_empty() {
        return (std::borrow::Cow::Borrowed(labels), ContactReport::default());
    }
    let mut owned = labels.clone();
    let report = resolve(&mut owned.data, pits);
    (std::borrow::Cow::Owned(owned), report)
}

/// Resolves the voxel contacts of `labels` in place.
pub fn resolve_contacts(labels: &mut LabelVolume) -> ContactReport {
    let pits = pit_voxels(&labels.data);
    resolve(&mut labels.data, pits)
}

/// Rounds of pits filled and contacts resolved: resolving a contact can leave a
/// new pit, and filling a pit a new contact. Never more than a few on any scan.
const MAX_ROUNDS: usize = 8;

/// The pits filled, then the contacts resolved, in rounds until neither is left
/// (or a round changes nothing), so that resolving again changes nothing.
fn resolve(data: &mut Array3<u32>, first_pits: Vec<([usize; 3], u32)>) -> ContactReport {
    let max_label = data.iter().copied().max().unwrap_or(0) as usize;
    let mut voxels = vec![0u64; max_label + 1];
    for &l in data.iter() {
        voxels[l as usize] += 1;
    }
    let before = voxels.clone();
    let mut report = ContactReport::default();
    let mut pits = first_pits;
    for _ in 0..MAX_ROUNDS {
        let mut filled = 0;
        for &(v, body) in &pits {
            let old = data[v];
            if voxels[old as usize] > 1 {
                data[v] = body;
                voxels[old as usize] -= 1;
                voxels[body as usize] += 1;
                filled += 1;
                if is_body(old) {
                    report.voxels_removed += 1;
                }
            }
        }
        let cells = contact_cells(data);
        if filled == 0 && cells.is_empty() {
            break;
        }
        let round = resolve_cells(data, cells, &mut voxels, &before);
        report.contacts += round.contacts;
        report.pits_filled += filled;
        report.voxels_added += filled + round.voxels_added;
        report.voxels_removed += round.voxels_removed;
        pits = pit_voxels(data);
        if filled == 0 && round.voxels_added + round.voxels_removed == 0 && pits.is_empty() {
            break;
        }
    }
    report.unresolved = contact_cells(data)
        .iter()
        .map(|&c| cell_contacts(data, c))
        .sum();
    report.largest_change = (0..=max_label)
        .filter(|&l| is_body(l as u32) && voxels[l] != before[l])
        .map(|l| (l as u32, before[l], voxels[l] as i64 - before[l] as i64))
        .max_by(|a, b| {
            let relative = |&(_, n, d): &(u32, u64, i64)| d.unsigned_abs() as f64 / n.max(1) as f64;
            relative(a).total_cmp(&relative(b)).then(b.0.cmp(&a.0))
        });
    report
}

/// Voxels (not of the outside) whose face neighbours are one body other than theirs
/// and the outside, with that body; in raster order.
fn pit_voxels(data: &Array3<u32>) -> Vec<([usize; 3], u32)> {
    let (nz, ny, nx) = data.dim();
    (0..nz)
        .into_par_iter()
        .flat_map_iter(|z| {
            (0..ny).flat_map(move |y| {
                (0..nx).filter_map(move |x| {
                    let own = data[[z, y, x]];
                    if own == OUTSIDE_LABEL {
                        return None;
                    }
                    let mut body = None;
                    for n in face_neighbours([z as i64, y as i64, x as i64]) {
                        match label_at(data, n) {
                            OUTSIDE_LABEL => {}
                            l if is_body(l) && l != own && body.is_none_or(|b| b == l) => {
                                body = Some(l)
                            }
                            _ => return None,
                        }
                    }
                    body.map(|b| ([z, y, x], b))
                })
            })
        })
        .collect()
}

/// Whether `label`'s face neighbours of voxel `v` stay face-connected to each other
/// through its voxels in the 3x3x3 block around `v` without `v`: then taking `v`
/// from it keeps it connected.
fn stays_connected(data: &Array3<u32>, [z, y, x]: [i64; 3], label: u32) -> bool {
    let at = |dz: i64, dy: i64, dx: i64| label_at(data, [z + dz, y + dy, x + dx]) == label;
    let index = |dz: i64, dy: i64, dx: i64| ((dz + 1) * 9 + (dy + 1) * 3 + dx + 1) as usize;
    let mut member = [false; 27];
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                member[index(dz, dy, dx)] = (dz, dy, dx) != (0, 0, 0) && at(dz, dy, dx);
            }
        }
    }
    let faces = [
        (-1, 0, 0),
        (1, 0, 0),
        (0, -1, 0),
        (0, 1, 0),
        (0, 0, -1),
        (0, 0, 1),
    ];
    let touching: Vec<usize> = faces
        .iter()
        .filter(|&&(dz, dy, dx)| member[index(dz, dy, dx)])
        .map(|&(dz, dy, dx)| index(dz, dy, dx))
        .collect();
    let Some(&start) = touching.first() else {
        return true;
    };
    let mut reached = [false; 27];
    let mut stack = vec![start];
    reached[start] = true;
    while let Some(i) = stack.pop() {
        let (dz, dy, dx) = (i as i64 / 9 - 1, i as i64 / 3 % 3 - 1, i as i64 % 3 - 1);
        for (fz, fy, fx) in faces {
            let (a, b, c) = (dz + fz, dy + fy, dx + fx);
            if [a, b, c].iter().all(|d| (-1..=1).contains(d)) {
                let j = index(a, b, c);
                if member[j] && !reached[j] {
                    reached[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    touching.iter().all(|&i| reached[i])
}

/// Resolves the contacts of `cells` (and of the cells the changes touch), one voxel
/// change at a time (`unresolved` is left to the caller).
fn resolve_cells(
    data: &mut Array3<u32>,
    cells: Vec<Cell>,
    voxels: &mut [u64],
    before: &[u64],
) -> ContactReport {
    let mut report = ContactReport {
        contacts: cells.iter().map(|&c| cell_contacts(data, c)).sum(),
        ..ContactReport::default()
    };
    if cells.is_empty() {
        return report;
    }
    let (nz, ny, nx) = data.dim();
    let changeable = |v: [i64; 3]| {
        v.iter().all(|&c| c >= 0) && v[0] < nz as i64 && v[1] < ny as i64 && v[2] < nx as i64
    };
    let mut pending: BTreeSet<Cell> = cells.into_iter().collect();
    while let Some(cell) = pending.pop_first() {
        if cell_contacts(data, cell) == 0 {
            continue;
        }
        // A corner contact, or a tunnel one voxel wide, may need two voxels of the
        // cell changed at once (a face path across it).
        let changes: Vec<Change> = match best_change(data, cell, (voxels, before), &changeable) {
            Some(change) => vec![change],
            None => match best_pair_change(data, cell, voxels, &changeable) {
                Some((first, second)) => vec![first, second],
                None => continue,
            },
        };
        for (v, label) in changes {
            let index = v.map(|c| c as usize);
            let old = data[index];
            data[index] = label;
            voxels[old as usize] -= 1;
            voxels[label as usize] += 1;
            if is_body(label) {
                report.voxels_added += 1;
            }
            if is_body(old) {
                report.voxels_removed += 1;
            }
            for c in cell_voxels([v[0] - 1, v[1] - 1, v[2] - 1]) {
                if cell_contacts(data, c) > 0 {
                    pending.insert(c);
                }
            }
        }
    }
    report
}

/// The labels voxel `v` may take: a body of the cell other than its own, or, for a
/// body voxel, the label most of its face neighbours hold; none where taking it
/// from its region would empty that or split it around `v` (the matrix may split
/// where `matrix_may_split`).
fn change_options(
    data: &Array3<u32>,
    v: [i64; 3],
    cell_labels: &[u32; 8],
    voxels: &[u64],
    changeable: &impl Fn([i64; 3]) -> bool,
    matrix_may_split: bool,
) -> Vec<u32> {
    let old = label_at(data, v);
    let may_split = matrix_may_split && old == MATRIX_LABEL;
    if !changeable(v)
        || old == OUTSIDE_LABEL
        || voxels[old as usize] <= 1
        || !(may_split || stays_connected(data, v, old))
    {
        return Vec::new();
    }
    let mut options: Vec<u32> = cell_labels
        .iter()
        .copied()
        .filter(|&l| is_body(l) && l != old)
        .collect();
    if is_body(old) {
        options.extend(most_common_neighbour(data, v, old));
    }
    options.sort_unstable();
    options.dedup();
    options
}

/// Two voxels of `cell` and their new labels that together lower the contacts
/// near it, where no single change does; the fewest contacts left, then the first
/// pair in the cell's order. Each change keeps the particles and pores connected
/// (checked after the first is made) and none empty; the matrix may be split (a
/// tunnel of it one voxel wide through a particle filled).
fn best_pair_change(
    data: &mut Array3<u32>,
    cell: Cell,
    voxels: &[u64],
    changeable: &impl Fn([i64; 3]) -> bool,
) -> Option<(Change, Change)> {
    let members = cell_voxels(cell);
    let labels = members.map(|v| label_at(data, v));
    let now = contacts_near(data, cell);
    let mut counts = voxels.to_vec();
    let mut best: Option<(usize, Change, Change)> = None;
    for (i, &a) in members.iter().enumerate() {
        let a_index = a.map(|c| c as usize);
        let a_old = data[a_index];
        for a_label in change_options(data, a, &labels, voxels, changeable, true) {
            data[a_index] = a_label;
            counts[a_old as usize] -= 1;
            counts[a_label as usize] += 1;
            let after_first = members.map(|v| label_at(data, v));
            for &b in &members[i + 1..] {
                let b_index = b.map(|c| c as usize);
                let b_old = data[b_index];
                for b_label in change_options(data, b, &after_first, &counts, changeable, true) {
                    data[b_index] = b_label;
                    let after = contacts_near(data, cell);
                    data[b_index] = b_old;
                    if after < now && best.is_none_or(|(count, _, _)| after < count) {
                        best = Some((after, (a, a_label), (b, b_label)));
                    }
                }
            }
            counts[a_old as usize] += 1;
            counts[a_label as usize] -= 1;
            data[a_index] = a_old;
        }
    }
    best.map(|(_, first, second)| (first, second))
}

/// The voxel of `cell` and its new label that lower the contacts around it most:
/// a voxel given to a body of the cell or taken from one (to the label most of its
/// face neighbours hold), keeping every region connected and none empty. Ties go
/// to the change that keeps the bodies' voxel counts nearest to where they began
/// (`before`), so that resolving contacts grows no body on the whole, then to the
/// first voxel in the cell.
fn best_change(
    data: &mut Array3<u32>,
    cell: Cell,
    (voxels, before): (&[u64], &[u64]),
    changeable: &impl Fn([i64; 3]) -> bool,
) -> Option<Change> {
    let members = cell_voxels(cell);
    let labels = members.map(|v| label_at(data, v));
    // How much further from its count at the start a change takes each body.
    let drift = |label: usize, step: i64| {
        let net = voxels[label] as i64 - before[label] as i64;
        (net + step).abs() - net.abs()
    };
    let mut best: Option<(usize, i64, [i64; 3], u32)> = None;
    for &v in &members {
        let old = label_at(data, v);
        let options = change_options(data, v, &labels, voxels, changeable, false);
        if options.is_empty() {
            continue;
        }
        let index = v.map(|c| c as usize);
        let now = contacts_around(data, v);
        for label in options {
            data[index] = label;
            let after = contacts_around(data, v);
            data[index] = old;
            if after >= now {
                continue;
            }
            let balance = if is_body(old) {
                drift(old as usize, -1)
            } else {
                0
            } + if is_body(label) {
                drift(label as usize, 1)
            } else {
                0
            };
            let better = best.is_none_or(|(count, least, _, _)| {
                after < count || (after == count && balance < least)
            });
            if better {
                best = Some((after, balance, v, label));
            }
        }
    }
    best.map(|(_, _, v, label)| (v, label))
}

/// The label other than `label` and the outside that most face neighbours of `v`
/// hold (ties: the smaller), if any.
fn most_common_neighbour(data: &Array3<u32>, v: [i64; 3], label: u32) -> Option<u32> {
    let mut found: Vec<u32> = face_neighbours(v)
        .iter()
        .map(|&n| label_at(data, n))
        .filter(|&l| l != label && l != OUTSIDE_LABEL)
        .collect();
    found.sort_unstable();
    let mut best: Option<(usize, u32)> = None;
    for chunk in found.chunk_by(|a, b| a == b) {
        if best.is_none_or(|(n, _)| chunk.len() > n) {
            best = Some((chunk.len(), chunk[0]));
        }
    }
    best.map(|(_, l)| l)
}

#[cfg(test)]
mod tests {
    use super::cells::manifold_mask;
    use super::*;
    use crate::model::Grid;

    fn volume(n: usize, voxels: &[([usize; 3], u32)]) -> LabelVolume {
        let mut data = Array3::from_elem((n, n, n), MATRIX_LABEL);
        for &(v, l) in voxels {
            data[v] = l;
        }
        LabelVolume::new(Grid::new([n, n, n], [1.0; 3]), data)
    }

    #[test]
    fn the_table_knows_the_manifold_cells() {
        // One voxel, a face pair, an L, a full layer: manifold.
        for mask in [
            0b0000_0001,
            0b0000_0011,
            0b0000_0111,
            0b0000_1111,
            0b1111_1111,
        ] {
            assert!(manifold_mask(mask), "{mask:08b}");
        }
        // Edge contact (a layer's diagonal), corner contact, and the complement's.
        for mask in [0b0000_1001, 0b1000_0001, 0b0111_1110, 0b0110_1001] {
            assert!(!manifold_mask(mask), "{mask:08b}");
        }
    }

    /// Two face-connected arms of one particle whose tips touch along an edge, and
    /// two particles touching at a corner only: each becomes manifold, every
    /// particle keeps its voxels but for the one changed, and stays one piece.
    #[test]
    fn edge_and_corner_contacts_are_resolved() {
        let mut voxels = vec![];
        // An L-shaped path from [2,2,2] to [2,3,3] through [2,2,3]... closed the
        // other way round: [2,2,2]-[3,2,2]-[3,3,2]-[3,3,3]-[2,3,3], whose ends
        // [2,2,2] and [2,3,3] touch along an edge.
        for v in [[2, 2, 2], [3, 2, 2], [3, 3, 2], [3, 3, 3], [2, 3, 3]] {
            voxels.push((v, 2));
        }
        // Two particles touching at a corner.
        voxels.push(([6, 6, 6], 3));
        voxels.push(([7, 7, 7], 4));
        let mut labels = volume(10, &voxels);
        let report = resolve_contacts(&mut labels);
        assert!(report.contacts >= 2, "{report:?}");
        assert_eq!(report.unresolved, 0, "{report:?}");
        assert!(contact_cells(&labels.data).is_empty());
        for label in 2..=4u32 {
            let count = labels.data.iter().filter(|&&l| l == label).count();
            assert!(count >= 1, "label {label} lost");
            let pieces = crate::shared::components::components_by(
                &labels.data,
                crate::shared::components::Connectivity::Six,
                |l| l == label,
                |a, b| a == b,
            );
            assert_eq!(pieces.count, 1, "label {label} in pieces");
        }
        assert!(
            report.voxels_added + report.voxels_removed <= 3,
            "{report:?}"
        );
    }

    #[test]
    fn manifold_labels_are_left_alone() {
        let voxels: Vec<_> = (2..6)
            .flat_map(|z| (2..6).flat_map(move |y| (2..6).map(move |x| ([z, y, x], 2))))
            .collect();
        let labels = volume(8, &voxels);
        let (out, report) = resolved(&labels);
        assert!(matches!(out, std::borrow::Cow::Borrowed(_)));
        assert_eq!(report, ContactReport::default());
    }
}
