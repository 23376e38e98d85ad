use std::collections::BTreeMap;

use ndarray::Array3;
use serde::Serialize;

use crate::model::{Grid, LabelVolume, MATRIX_LABEL, OUTSIDE_LABEL};

/// Measures of one particle label.
#[derive(Debug, Clone, Serialize)]
pub struct LabelMeasure {
    pub label: u32,
    pub voxels: u64,
    pub volume_mm3: f64,
    /// Radius of the sphere of the same volume.
    pub equivalent_radius_mm: f64,
    /// World `(x, y, z)` in mm.
    pub centroid_mm: [f64; 3],
    /// Inclusive index bounds `[z0, y0, x0, z1, y1, x1]`.
    pub bbox: [usize; 6],
    /// Semi-axes (largest first) of the ellipsoid with the same second moments.
    pub inertia_semi_axes_mm: [f64; 3],
    /// Area of the voxel faces exposed to other labels, divided by 1.5 (the mean
    /// ratio of a voxelised surface's area to the true area, over orientations).
    pub surface_area_mm2: f64,
    /// Raster index of the first voxel, for stable ordering.
    #[serde(skip)]
    pub first_voxel: usize,
    /// Whether a voxel of the particle is 6-adjacent to the outside (label 0).
    pub touches_outside: bool,
}

pub fn equivalent_radius(volume_mm3: f64) -> f64 {
    (3.0 * volume_mm3 / (4.0 * std::f64::consts::PI)).cbrt()
}

/// Eigenvalues of a symmetric 3x3 matrix, largest first (cyclic Jacobi).
fn symmetric_eigenvalues(mut a: [[f64; 3]; 3]) -> [f64; 3] {
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        if off < 1e-15 * (a[0][0].abs() + a[1][1].abs() + a[2][2].abs()).max(1e-300) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            let mut r = a;
            for k in 0..3 {
                r[k][p] = c * a[k][p] - s * a[k][q];
                r[k][q] = s * a[k][p] + c * a[k][q];
            }
            let mut out = r;
            for k in 0..3 {
                out[p][k] = c * r[p][k] - s * r[q][k];
                out[q][k] = s * r[p][k] + c * r[q][k];
            }
            a = out;
        }
    }
    let mut e = [a[0][0], a[1][1], a[2][2]];
    e.sort_by(|x, y| y.total_cmp(x));
    e
}

/// Measures every particle (label >= 2), in label order.
pub fn measure_labels(labels: &LabelVolume) -> Vec<LabelMeasure> {
    measure_array(&labels.data, &labels.grid)
}

/// [`measure_labels`] on a bare label array with its grid.
pub fn measure_array(data: &Array3<u32>, grid: &Grid) -> Vec<LabelMeasure> {
    struct Acc {
        n: u64,
        sum: [f64; 3],
        /// zz, yy, xx, zy, zx, yx in index units.
        second: [f64; 6],
        area: f64,
        bbox: [usize; 6],
        first: usize,
        outside: bool,
    }
    let (nz, ny, nx) = data.dim();
    let [sx, sy, sz] = grid.spacing;
    // Face areas across index axes z, y, x.
    let face_area = [sx * sy, sx * sz, sy * sz];
    let mut acc: BTreeMap<u32, Acc> = BTreeMap::new();
    for ((z, y, x), &l) in data.indexed_iter() {
        if l <= MATRIX_LABEL {
            continue;
        }
        let a = acc.entry(l).or_insert(Acc {
            n: 0,
            sum: [0.0; 3],
            second: [0.0; 6],
            area: 0.0,
            bbox: [z, y, x, z, y, x],
            first: (z * ny + y) * nx + x,
            outside: false,
        });
        let (fz, fy, fx) = (z as f64, y as f64, x as f64);
        a.n += 1;
        a.sum[0] += fz;
        a.sum[1] += fy;
        a.sum[2] += fx;
        for (k, v) in [fz * fz, fy * fy, fx * fx, fz * fy, fz * fx, fy * fx]
            .into_iter()
            .enumerate()
        {
            a.second[k] += v;
        }
        let b = &mut a.bbox;
        b[0] = b[0].min(z);
        b[1] = b[1].min(y);
        b[2] = b[2].min(x);
        b[3] = b[3].max(z);
        b[4] = b[4].max(y);
        b[5] = b[5].max(x);
        let label_at = |dz: i64, dy: i64, dx: i64| {
            let (qz, qy, qx) = (z as i64 + dz, y as i64 + dy, x as i64 + dx);
            if qz < 0 || qy < 0 || qx < 0 || qz >= nz as i64 || qy >= ny as i64 || qx >= nx as i64 {
                OUTSIDE_LABEL
            } else {
                data[[qz as usize, qy as usize, qx as usize]]
            }
        };
        for (axis, d) in [[1i64, 0, 0], [0, 1, 0], [0, 0, 1]].into_iter().enumerate() {
            for sign in [-1i64, 1] {
                let other = label_at(sign * d[0], sign * d[1], sign * d[2]);
                if other != l {
                    a.area += face_area[axis];
                    a.outside |= other == OUTSIDE_LABEL;
                }
            }
        }
    }
    let vv = grid.voxel_volume();
    acc.into_iter()
        .map(|(label, a)| {
            let n = a.n as f64;
            let c = [a.sum[0] / n, a.sum[1] / n, a.sum[2] / n];
            // Covariance in mm^2 (world axes scale index axes z, y, x by sz, sy, sx),
            // plus the variance of a uniform voxel (1/12 of its edge squared).
            let sc = [sz, sy, sx];
            let cov =
                |i: usize, j: usize, k: usize| (a.second[k] / n - c[i] * c[j]) * sc[i] * sc[j];
            let m = [
                [cov(0, 0, 0) + sz * sz / 12.0, cov(0, 1, 3), cov(0, 2, 4)],
                [cov(0, 1, 3), cov(1, 1, 1) + sy * sy / 12.0, cov(1, 2, 5)],
                [cov(0, 2, 4), cov(1, 2, 5), cov(2, 2, 2) + sx * sx / 12.0],
            ];
            // A solid ellipsoid's variance along a semi-axis a is a^2 / 5.
            let semi = symmetric_eigenvalues(m).map(|e| (5.0 * e.max(0.0)).sqrt());
            let volume = n * vv;
            LabelMeasure {
                label,
                voxels: a.n,
                volume_mm3: volume,
                equivalent_radius_mm: equivalent_radius(volume),
                centroid_mm: grid.world_f(c),
                bbox: a.bbox,
                inertia_semi_axes_mm: semi,
                surface_area_mm2: a.area / 1.5,
                first_voxel: a.first,
                touches_outside: a.outside,
            }
        })
        .collect()
}

/// Cumulative fraction passing by volume against equivalent-sphere diameter: the
/// sieve curve, one point per particle in increasing diameter.
pub fn size_distribution(measures: &[LabelMeasure]) -> Vec<(f64, f64)> {
    let mut sized: Vec<(f64, f64)> = measures
        .iter()
        .map(|m| (2.0 * m.equivalent_radius_mm, m.volume_mm3))
        .collect();
    sized.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = sized.iter().map(|s| s.1).sum();
    let mut passing = 0.0;
    sized
        .into_iter()
        .map(|(d, v)| {
            passing += v;
            (d, if total > 0.0 { passing / total } else { 0.0 })
        })
        .collect()
}

/// What sieving removed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SieveReport {
    pub cutoff_radius_mm: f64,
    pub cutoff_volume_mm3: f64,
    pub particles_before: usize,
    pub particles_kept: usize,
    pub particles_removed: usize,
    pub volume_removed_mm3: f64,
}

/// Turns particles with an equivalent radius below `min_radius_mm`, or a volume
/// below `min_volume_mm3`, into matrix. `measures` are those of `labels`; returns
/// what was removed and the measures of the particles kept.
pub fn sieve(
    labels: &mut LabelVolume,
    measures: &[LabelMeasure],
    min_radius_mm: f64,
    min_volume_mm3: f64,
) -> (SieveReport, Vec<LabelMeasure>) {
    let removed: std::collections::HashSet<u32> = measures
        .iter()
        .filter(|m| m.equivalent_radius_mm < min_radius_mm || m.volume_mm3 < min_volume_mm3)
        .map(|m| m.label)
        .collect();
    let volume_removed = measures
        .iter()
        .filter(|m| removed.contains(&m.label))
        .map(|m| m.volume_mm3)
        .sum();
    if !removed.is_empty() {
        labels.data.mapv_inplace(|l| {
            if removed.contains(&l) {
                MATRIX_LABEL
            } else {
                l
            }
        });
    }
    let report = SieveReport {
        cutoff_radius_mm: min_radius_mm,
        cutoff_volume_mm3: min_volume_mm3,
        particles_before: measures.len(),
        particles_kept: measures.len() - removed.len(),
        particles_removed: removed.len(),
        volume_removed_mm3: volume_removed,
    };
    let kept = measures
        .iter()
        .filter(|m| !removed.contains(&m.label))
        .cloned()
        .collect();
    (report, kept)
}

/// Renumbers particles 2.. by decreasing volume, ties by first voxel in raster order.
/// `measures` are those of `labels`; they come back renumbered, in label order.
pub fn renumber_by_volume(
    labels: &mut LabelVolume,
    mut measures: Vec<LabelMeasure>,
) -> Vec<LabelMeasure> {
    measures.sort_by(|a, b| {
        b.voxels
            .cmp(&a.voxels)
            .then(a.first_voxel.cmp(&b.first_voxel))
    });
    let max = measures
        .iter()
        .map(|m| m.label)
        .max()
        .unwrap_or(MATRIX_LABEL);
    let mut map: Vec<u32> = (0..=max).collect();
    for (i, m) in measures.iter().enumerate() {
        map[m.label as usize] = i as u32 + 2;
    }
    labels.data.mapv_inplace(|l| map[l as usize]);
    for m in &mut measures {
        m.label = map[m.label as usize];
    }
    measures
}

/// Gives matrix pockets enclosed by a single particle (holes from noise) to that
/// particle. Returns the number of voxels filled.
pub fn fill_enclosed_matrix(labels: &mut LabelVolume) -> u64 {
    let comps = super::connected_components(
        &labels.data.mapv(|l| l == MATRIX_LABEL),
        super::Connectivity::Six,
    );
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

/// The most common label among the 6-neighbours of `q` that pass `accept`, ties to
/// the smaller label; None if no neighbour passes.
pub fn neighbour_majority(
    labels: &Array3<u32>,
    q: [usize; 3],
    accept: impl Fn(u32) -> bool,
) -> Option<u32> {
    let mut votes = [0u32; 6];
    let mut n = 0;
    for p in super::face_neighbours(labels.dim(), q) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Grid;

    #[test]
    fn ball_measures_are_close_to_the_analytic_values() {
        let r = 10.0f64;
        let n = 25usize;
        let c = 12.0;
        let data = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let d2 = (z as f64 - c).powi(2) + (y as f64 - c).powi(2) + (x as f64 - c).powi(2);
            if d2 <= r * r {
                2
            } else {
                1
            }
        });
        let labels = LabelVolume::new(Grid::new([n, n, n], [0.1; 3]), data);
        let m = &measure_labels(&labels)[0];
        let rr = r * 0.1;
        assert!((m.equivalent_radius_mm / rr - 1.0).abs() < 0.01, "{m:?}");
        for a in m.inertia_semi_axes_mm {
            assert!((a / rr - 1.0).abs() < 0.02, "{m:?}");
        }
        let area = 4.0 * std::f64::consts::PI * rr * rr;
        assert!(
            (m.surface_area_mm2 / area - 1.0).abs() < 0.05,
            "{} vs {area}",
            m.surface_area_mm2
        );
        assert!((m.centroid_mm[0] - 1.2).abs() < 1e-9 && !m.touches_outside);
    }

    #[test]
    fn elongated_box_has_ordered_semi_axes() {
        let data = Array3::from_shape_fn((10, 20, 40), |(z, y, x)| {
            if (2..8).contains(&z) && (2..18).contains(&y) && (2..38).contains(&x) {
                2
            } else {
                1
            }
        });
        let labels = LabelVolume::new(Grid::new([10, 20, 40], [1.0; 3]), data);
        let a = measure_labels(&labels)[0].inertia_semi_axes_mm;
        // A box of edge L has variance L^2/12 along it: semi-axis sqrt(5/12) L.
        let expect = [36.0, 16.0, 6.0].map(|l: f64| (5.0f64 / 12.0).sqrt() * l);
        for k in 0..3 {
            assert!((a[k] - expect[k]).abs() < 1e-6, "{a:?} vs {expect:?}");
        }
    }

    #[test]
    fn sieve_removes_by_radius_or_volume_into_matrix() {
        let data = Array3::from_shape_fn((4, 4, 12), |(_, _, x)| match x {
            0..=1 => 2, // 32 voxels
            4..=8 => 3, // 80 voxels
            _ => 1,
        });
        let mut labels = LabelVolume::new(Grid::new([4, 4, 12], [1.0; 3]), data);
        let measures = measure_labels(&labels);
        let (r, kept) = sieve(&mut labels.clone(), &measures, 0.0, 50.0);
        assert_eq!((r.particles_removed, r.volume_removed_mm3), (1, 32.0));
        assert_eq!(kept.iter().map(|m| m.label).collect::<Vec<_>>(), vec![3]);
        let (r, _) = sieve(&mut labels, &measures, equivalent_radius(81.0), 0.0);
        assert_eq!((r.particles_before, r.particles_kept), (2, 0));
        assert!(labels.data.iter().all(|&l| l == MATRIX_LABEL));
    }

    #[test]
    fn size_distribution_ends_at_one() {
        let data = Array3::from_shape_fn((4, 4, 12), |(_, _, x)| match x {
            0..=1 => 2,
            4..=8 => 3,
            _ => 1,
        });
        let labels = LabelVolume::new(Grid::new([4, 4, 12], [1.0; 3]), data);
        let curve = size_distribution(&measure_labels(&labels));
        assert_eq!(curve.len(), 2);
        assert!(curve[0].0 < curve[1].0);
        assert!((curve[0].1 - 32.0 / 112.0).abs() < 1e-12 && curve[1].1 == 1.0);
    }
}
