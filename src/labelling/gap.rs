//! A minimum gap of matrix between particles: the smaller gives way, none vanishes.

use ndarray::Array3;
use serde::Serialize;

use crate::model::MATRIX_LABEL;

/// What enforcing a minimum gap between particles changed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GapReport {
    pub gap_voxels: usize,
    /// Particle voxels given to the matrix.
    pub voxels_to_matrix: u64,
    /// Particles the gap would have removed entirely: kept whole, and their larger
    /// neighbours gave way around them instead.
    pub particles_too_close_to_keep_apart: Vec<u32>,
}

/// Leaves at least `gap` voxels of matrix between any two particles (chessboard
/// distance, so also across edges and corners): a particle voxel within `gap`
/// voxels of a larger particle (more voxels; on a tie, the smaller label) becomes
/// matrix. A particle that would vanish is left whole and reported, and the other
/// particles give way around it. Fragments it leaves are for [`remove_islands`].
pub fn enforce_gap(labels: &mut Array3<u32>, gap: usize) -> GapReport {
    let mut report = GapReport {
        gap_voxels: gap,
        ..GapReport::default()
    };
    if gap == 0 {
        return report;
    }
    let max = labels.iter().copied().max().unwrap_or(0) as usize;
    let mut voxels = vec![0u64; max + 1];
    labels.iter().for_each(|&l| voxels[l as usize] += 1);
    // a outranks b: more voxels, or as many and a smaller label.
    let outranks = |a: u32, b: u32| {
        (voxels[a as usize], std::cmp::Reverse(a)) > (voxels[b as usize], std::cmp::Reverse(b))
    };
    let (nz, ny, nx) = labels.dim();
    let g = gap as i64;
    let original = labels.view();
    let range = |c: usize, n: usize| {
        (c as i64 - g).max(0) as usize..=((c as i64 + g).min(n as i64 - 1)) as usize
    };
    // Whether another particle for which `gives_way(other, l)` lies within the gap.
    let near =
        |(z, y, x): (usize, usize, usize), l: u32, gives_way: &(dyn Fn(u32) -> bool + Sync)| {
            for a in range(z, nz) {
                for b in range(y, ny) {
                    for c in range(x, nx) {
                        let other = original[[a, b, c]];
                        if other > MATRIX_LABEL && other != l && gives_way(other) {
                            return true;
                        }
                    }
                }
            }
            false
        };
    let yield_voxel = ndarray::Zip::indexed(original)
        .par_map_collect(|i, &l| l > MATRIX_LABEL && near(i, l, &|other| outranks(other, l)));
    let mut left = voxels.clone();
    ndarray::Zip::from(&yield_voxel)
        .and(labels.view())
        .for_each(|&y, &l| {
            if y {
                left[l as usize] -= 1;
            }
        });
    let kept_whole: Vec<bool> = (0..=max).map(|l| voxels[l] > 0 && left[l] == 0).collect();
    report.particles_too_close_to_keep_apart = (MATRIX_LABEL as usize + 1..=max)
        .filter(|&l| kept_whole[l])
        .map(|l| l as u32)
        .collect();
    let around_kept = if report.particles_too_close_to_keep_apart.is_empty() {
        None
    } else {
        Some(ndarray::Zip::indexed(original).par_map_collect(|i, &l| {
            l > MATRIX_LABEL
                && !kept_whole[l as usize]
                && near(i, l, &|other| kept_whole[other as usize])
        }))
    };
    let mut to_matrix = yield_voxel;
    ndarray::Zip::from(&mut to_matrix)
        .and(labels.view())
        .for_each(|t, &l| *t &= !kept_whole[l as usize]);
    if let Some(around) = around_kept {
        ndarray::Zip::from(&mut to_matrix)
            .and(&around)
            .for_each(|t, &a| *t |= a);
    }
    ndarray::Zip::from(labels)
        .and(&to_matrix)
        .for_each(|l, &t| {
            if t {
                *l = MATRIX_LABEL;
                report.voxels_to_matrix += 1;
            }
        });
    report
}

#[cfg(test)]
mod gap_tests {
    use super::*;

    /// Chessboard distance between the nearest voxels of two labels.
    fn gap_between(labels: &Array3<u32>, a: u32, b: u32) -> i64 {
        let of = |l| -> Vec<[i64; 3]> {
            labels
                .indexed_iter()
                .filter(|(_, &v)| v == l)
                .map(|((z, y, x), _)| [z as i64, y as i64, x as i64])
                .collect()
        };
        let (pa, pb) = (of(a), of(b));
        pa.iter()
            .flat_map(|p| {
                pb.iter()
                    .map(move |q| (0..3).map(|k| (p[k] - q[k]).abs()).max().unwrap())
            })
            .min()
            .unwrap()
    }

    #[test]
    fn the_smaller_particle_gives_way_and_none_vanishes() {
        // The speck would vanish: it is kept and the big block gives way around it.
        let mut labels = Array3::from_elem((12, 12, 20), MATRIX_LABEL);
        // A big block (2), a smaller one touching it (3), and a speck (4) in the gap.
        for ((z, y, x), v) in labels.indexed_iter_mut() {
            if (2..10).contains(&z) && (2..10).contains(&y) && (2..10).contains(&x) {
                *v = 2;
            } else if (3..8).contains(&z) && (3..8).contains(&y) && (10..15).contains(&x) {
                *v = 3;
            } else if z == 10 && y == 10 && x == 10 {
                *v = 4;
            }
        }
        let before_big = labels.iter().filter(|&&l| l == 2).count();
        let report = enforce_gap(&mut labels, 2);
        assert_eq!(
            labels.iter().filter(|&&l| l == 2).count(),
            before_big - 8,
            "the big one loses only the 2x2x2 corner near the speck"
        );
        assert!(gap_between(&labels, 2, 4) > 2);
        assert!(
            gap_between(&labels, 2, 3) > 2,
            "{}",
            gap_between(&labels, 2, 3)
        );
        assert!(labels.iter().any(|&l| l == 3));
        assert_eq!(report.particles_too_close_to_keep_apart, vec![4]);
        assert!(
            labels.iter().any(|&l| l == 4),
            "the speck is kept, not lost"
        );
        assert_eq!(report.voxels_to_matrix, 2 * 25 + 8);
    }
}
