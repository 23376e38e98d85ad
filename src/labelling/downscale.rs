//! Downscaling of label volumes by an integer factor with a majority vote, never
//! losing a particle.

use std::collections::BTreeMap;

use ndarray::Array3;

use crate::model::{LabelVolume, MATRIX_LABEL, OUTSIDE_LABEL};

/// Among the labels tied with `top` votes in a block, the one most frequent in the
/// block grown by one voxel on every side; if still tied (a straight edge through the
/// block), the smallest or largest by the parity of the block index. Breaking ties
/// towards a fixed label would erode or grow regions systematically.
fn break_tie(
    labels: &LabelVolume,
    block: [usize; 3],
    factor: usize,
    counts: &BTreeMap<u32, usize>,
    top: usize,
) -> u32 {
    let (nz, ny, nx) = labels.data.dim();
    let range = |b: usize, n: usize| (b * factor).saturating_sub(1)..((b + 1) * factor + 1).min(n);
    let tied: Vec<u32> = counts
        .iter()
        .filter(|(_, &c)| c == top)
        .map(|(&l, _)| l)
        .collect();
    let mut wider = vec![0usize; tied.len()];
    for z in range(block[0], nz) {
        for y in range(block[1], ny) {
            for x in range(block[2], nx) {
                let l = labels.data[[z, y, x]];
                if let Some(i) = tied.iter().position(|&t| t == l) {
                    wider[i] += 1;
                }
            }
        }
    }
    let most = *wider.iter().max().unwrap_or(&0);
    let still_tied: Vec<u32> = tied
        .iter()
        .zip(&wider)
        .filter(|(_, &w)| w == most)
        .map(|(&l, _)| l)
        .collect();
    if (block[0] + block[1] + block[2]) % 2 == 0 {
        still_tied[0]
    } else {
        still_tied[still_tied.len() - 1]
    }
}

/// Downscales labels by an integer factor with a majority vote per block (ties by
/// the neighbourhood, see `break_tie`). A particle that would vanish keeps the block where it has
/// the most voxels, so no particle is lost.
pub fn downscale_labels(labels: &LabelVolume, factor: usize) -> LabelVolume {
    downscale_labels_within(labels, factor, None)
}

/// [`downscale_labels`] for a sample with an analytic shape: a block is outside
/// exactly when its centre is not `in_sample`, and inside it the outside label
/// takes no part in the vote (an inside block of only outside voxels becomes
/// matrix). The outer faces then stay a voxelisation of the shape, with flat caps,
/// however the shape's planes fall within the blocks.
pub fn downscale_labels_within(
    labels: &LabelVolume,
    factor: usize,
    in_sample: Option<&dyn Fn([f64; 3]) -> bool>,
) -> LabelVolume {
    if factor <= 1 {
        return labels.clone();
    }
    let (nz, ny, nx) = labels.data.dim();
    let grid = labels.grid.downscaled(factor);
    let shape = (grid.shape[0], grid.shape[1], grid.shape[2]);
    let mut out = Array3::<u32>::zeros(shape);
    // Best block per label: (count, block index).
    let mut best: BTreeMap<u32, (usize, [usize; 3])> = BTreeMap::new();
    let mut counts: BTreeMap<u32, usize> = BTreeMap::new();
    for bz in 0..shape.0 {
        for by in 0..shape.1 {
            for bx in 0..shape.2 {
                counts.clear();
                for z in bz * factor..((bz + 1) * factor).min(nz) {
                    for y in by * factor..((by + 1) * factor).min(ny) {
                        for x in bx * factor..((bx + 1) * factor).min(nx) {
                            *counts.entry(labels.data[[z, y, x]]).or_insert(0) += 1;
                        }
                    }
                }
                if let Some(inside) = in_sample {
                    if !inside(grid.world([bz, by, bx])) {
                        continue;
                    }
                    counts.remove(&OUTSIDE_LABEL);
                    if counts.is_empty() {
                        counts.insert(MATRIX_LABEL, 1);
                    }
                }
                let mut winner = (0usize, 0u32);
                let mut tied = false;
                for (&l, &c) in &counts {
                    if c > winner.0 {
                        winner = (c, l);
                        tied = false;
                    } else if c == winner.0 {
                        tied = true;
                    }
                }
                if tied {
                    winner.1 = break_tie(labels, [bz, by, bx], factor, &counts, winner.0);
                }
                out[[bz, by, bx]] = winner.1;
                // A vanished particle comes back only inside the sample: a block
                // that went to the outside would leave it floating in the air.
                if winner.1 != OUTSIDE_LABEL {
                    for (&l, &c) in counts.range(MATRIX_LABEL + 1..) {
                        let e = best.entry(l).or_insert((0, [bz, by, bx]));
                        if c > e.0 {
                            *e = (c, [bz, by, bx]);
                        }
                    }
                }
            }
        }
    }
    let mut present = std::collections::HashSet::new();
    out.iter().for_each(|&l| {
        present.insert(l);
    });
    for (&l, &(_, block)) in &best {
        if !present.contains(&l) {
            out[block] = l;
        }
    }
    LabelVolume::new(grid, out)
}
