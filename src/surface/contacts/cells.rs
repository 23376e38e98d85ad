//! The contact test per 2x2x2 cell of voxels (see the module above): which
//! regions' boundaries are not a manifold disk around a voxel corner, from a
//! 256-entry table of the cell's masks.

use ndarray::Array3;
use rayon::prelude::*;

use super::is_body;
use crate::model::OUTSIDE_LABEL;

/// The label at `[z, y, x]`, the outside beyond the volume.
pub(super) fn label_at(data: &Array3<u32>, [z, y, x]: [i64; 3]) -> u32 {
    let (nz, ny, nx) = data.dim();
    if z < 0 || y < 0 || x < 0 || z >= nz as i64 || y >= ny as i64 || x >= nx as i64 {
        return OUTSIDE_LABEL;
    }
    data[[z as usize, y as usize, x as usize]]
}

/// The six face neighbours of voxel `[z, y, x]` (beyond the volume too).
pub(super) fn face_neighbours([z, y, x]: [i64; 3]) -> [[i64; 3]; 6] {
    [
        [z - 1, y, x],
        [z + 1, y, x],
        [z, y - 1, x],
        [z, y + 1, x],
        [z, y, x - 1],
        [z, y, x + 1],
    ]
}

/// A cell by the voxel at its low corner, `[z, y, x]`, from -1 (cells on the
/// volume's faces hold outside voxels beyond it).
pub(super) type Cell = [i64; 3];

/// The cell's eight voxels: bit 0 of the index is x, bit 1 y, bit 2 z.
pub(super) fn cell_voxels([z, y, x]: Cell) -> [[i64; 3]; 8] {
    std::array::from_fn(|i| {
        let i = i as i64;
        [z + (i >> 2 & 1), y + (i >> 1 & 1), x + (i & 1)]
    })
}

/// Whether a region holding the cell's voxels of `mask` has a manifold boundary
/// there (see the module's description).
pub(super) fn manifold_mask(mask: u8) -> bool {
    MANIFOLD.with(|table| table[mask as usize])
}

thread_local! {
    static MANIFOLD: [bool; 256] = std::array::from_fn(|m| {
        let m = m as u8;
        face_connected(m) && face_connected(!m) && !(0..3).any(|axis| {
            (0..2).any(|side| diagonal_layer(m, axis, side))
        })
    });
}

/// Whether the voxels of `mask` are face-connected within the cell (none: true).
pub(super) fn face_connected(mask: u8) -> bool {
    if mask == 0 {
        return true;
    }
    let first = mask.trailing_zeros() as u8;
    let mut reached = 1u8 << first;
    loop {
        let mut grown = reached;
        for i in 0..8u8 {
            if reached & (1 << i) != 0 {
                for bit in [1u8, 2, 4] {
                    let j = i ^ bit;
                    if mask & (1 << j) != 0 {
                        grown |= 1 << j;
                    }
                }
            }
        }
        if grown == reached {
            return reached == mask;
        }
        reached = grown;
    }
}

/// Whether the cell's layer `bit axis == side` holds `mask` on one diagonal only.
pub(super) fn diagonal_layer(mask: u8, axis: u8, side: u8) -> bool {
    let layer: Vec<u8> = (0..8u8).filter(|i| (i >> axis) & 1 == side).collect();
    let held: Vec<u8> = layer
        .iter()
        .copied()
        .filter(|&i| mask & (1 << i) != 0)
        .collect();
    held.len() == 2 && (held[0] ^ held[1]).count_ones() == 2
}

/// The bodies whose boundary is not a manifold in the cell.
pub(super) fn cell_contacts(data: &Array3<u32>, cell: Cell) -> usize {
    let labels = cell_voxels(cell).map(|v| label_at(data, v));
    if labels.iter().all(|&l| l == labels[0]) {
        return 0;
    }
    let mut count = 0;
    for (i, &l) in labels.iter().enumerate() {
        if !is_body(l) || labels[..i].contains(&l) {
            continue;
        }
        let mask = labels
            .iter()
            .enumerate()
            .filter(|(_, &m)| m == l)
            .fold(0u8, |acc, (j, _)| acc | 1 << j);
        count += usize::from(!manifold_mask(mask));
    }
    count
}

/// Every cell with a contact, in raster order.
pub(super) fn contact_cells(data: &Array3<u32>) -> Vec<Cell> {
    let (nz, ny, nx) = data.dim();
    (-1..nz as i64)
        .into_par_iter()
        .flat_map_iter(|z| {
            (-1..ny as i64).flat_map(move |y| {
                (-1..nx as i64)
                    .map(move |x| [z, y, x])
                    .filter(|&c| cell_contacts(data, c) > 0)
            })
        })
        .collect()
}

/// The contacts of the eight cells around voxel `v`.
pub(super) fn contacts_around(data: &Array3<u32>, [z, y, x]: [i64; 3]) -> usize {
    cell_voxels([z - 1, y - 1, x - 1])
        .iter()
        .map(|&c| cell_contacts(data, c))
        .sum()
}

/// The contacts of the 27 cells that share a voxel with `cell`: all that a change
/// of its voxels can touch.
pub(super) fn contacts_near(data: &Array3<u32>, [z, y, x]: Cell) -> usize {
    let mut n = 0;
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                n += cell_contacts(data, [z + dz, y + dy, x + dx]);
            }
        }
    }
    n
}
