//! Per-particle measures of a label volume (volume, equivalent-sphere radius,
//! centroid, inertia ellipsoid, surface area) and the sieve curve: read by the
//! labelling (sieving), the phantom's ground truth and the reports.

use std::collections::BTreeMap;

use ndarray::Array3;
use serde::Serialize;

use crate::model::mesh_math::cross;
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

/// Eigenvalues of a symmetric 3x3 matrix, largest first.
fn symmetric_eigenvalues(a: [[f64; 3]; 3]) -> [f64; 3] {
    let ([small, middle, large], _) = symmetric_eigen(a);
    [large, middle, small]
}

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 3x3 matrix, by
/// cyclic Jacobi rotations. Each vector's largest component is made positive and
/// the third is the cross product of the first two, so the frame is right-handed
/// and the same on every run.
pub fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _ in 0..50 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let scale = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= 1e-15 * scale.max(f64::MIN_POSITIVE) {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (row_p, row_q) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * row_p[k] - s * row_q[k];
                a[q][k] = s * row_p[k] + c * row_q[k];
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| a[i][i].total_cmp(&a[j][j]));
    let values = order.map(|i| a[i][i]);
    let mut axes = order.map(|i| [v[0][i], v[1][i], v[2][i]]);
    for axis in axes.iter_mut().take(2) {
        let big = (0..3)
            .max_by(|&i, &j| axis[i].abs().total_cmp(&axis[j].abs()))
            .unwrap();
        if axis[big] < 0.0 {
            *axis = axis.map(|c| -c);
        }
    }
    axes[2] = cross(axes[0], axes[1]);
    (values, axes)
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

/// Voxel faces between two different labels (the outside included), counted once:
/// the size of the surface the surface stage extracts.
pub fn interface_faces(data: &Array3<u32>) -> u64 {
    use ndarray::{s, Axis, Zip};
    (0..3)
        .map(|axis| {
            let n = data.len_of(Axis(axis));
            if n < 2 {
                return 0;
            }
            let (lower, upper) = match axis {
                0 => (data.slice(s![..n - 1, .., ..]), data.slice(s![1.., .., ..])),
                1 => (data.slice(s![.., ..n - 1, ..]), data.slice(s![.., 1.., ..])),
                _ => (data.slice(s![.., .., ..n - 1]), data.slice(s![.., .., 1..])),
            };
            Zip::from(&lower).and(&upper).par_fold(
                || 0u64,
                |c, a, b| c + u64::from(a != b),
                |a, b| a + b,
            )
        })
        .sum()
}

/// Cumulative fraction passing by volume against equivalent-sphere diameter: the
/// sieve curve, one point per particle in increasing diameter.
pub fn size_distribution(measures: &[LabelMeasure]) -> Vec<(f64, f64)> {
    passing_by_volume(
        measures
            .iter()
            .map(|m| (2.0 * m.equivalent_radius_mm, m.volume_mm3))
            .collect(),
    )
}

/// (diameter, volume) pairs as the cumulative share of the volume at or below
/// each diameter, smallest first.
pub fn passing_by_volume(mut sized: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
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
