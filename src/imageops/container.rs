//! Container walls (a tube, its floor or lid) inside a fitted sample shape.
//!
//! A tube is found on the radial profile of the mean grey value: a model of air, a
//! wall of its own level and thickness (with or without a gap of air behind it)
//! and the concrete, blurred, is fitted to it and kept when it explains the profile
//! far better than air meeting the concrete directly. That finds thin walls of any
//! grey level, brighter or darker than the concrete, touching it or not. A wall at
//! the concrete's own mean level is invisible to the mean; it is found by its
//! homogeneity instead (concrete's grey values vary across a ring of voxels, a
//! container's do not), as are a floor and a lid.

use ndarray::{Array3, Axis};
use rayon::prelude::*;

use super::container_floor::{concrete_mode, stands_apart};
use crate::model::{Grid, SampleShape};

/// Count, sum and sum of squares of the values in one bin.
type Moments = [f64; 3];

fn add(a: &mut [Moments], b: &[Moments]) {
    for (x, y) in a.iter_mut().zip(b) {
        for k in 0..3 {
            x[k] += y[k];
        }
    }
}

fn variance(m: &Moments) -> Option<f64> {
    (m[0] >= 16.0).then(|| (m[2] / m[0] - (m[1] / m[0]).powi(2)).max(0.0))
}

/// Half-voxel bins of depth below the lateral surface (slices away from top and
/// bottom), and one-voxel bins of depth above the bottom and below the top (inside
/// the lateral walls), with the moments of the values in each.
fn depth_profiles(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    lateral_bins: usize,
    axial_bins: usize,
    lateral_skip_mm: f64,
) -> (Vec<Moments>, Vec<Moments>, Vec<Moments>) {
    let h = grid.spacing[0];
    let hz = grid.spacing[2];
    let (lo, hi) = shape.z_range();
    values
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(z, slice)| {
            let mut lateral = vec![[0.0; 3]; lateral_bins];
            let mut bottom = vec![[0.0; 3]; axial_bins];
            let mut top = vec![[0.0; 3]; axial_bins];
            for ((y, x), &v) in slice.indexed_iter() {
                let p = grid.world([z, y, x]);
                if !shape.contains(p) {
                    continue;
                }
                let v = f64::from(v);
                let m = [1.0, v, v * v];
                let dl = shape.lateral_depth(p);
                let da = shape.axial_depth(p);
                if da > 4.0 * hz {
                    let b = (2.0 * dl / h) as usize;
                    if b < lateral_bins {
                        add(&mut lateral[b..=b], &[m]);
                    }
                }
                if dl > lateral_skip_mm {
                    let b = ((p[2] - lo) / hz) as usize;
                    if b < axial_bins {
                        add(&mut bottom[b..=b], &[m]);
                    }
                    let b = ((hi - p[2]) / hz) as usize;
                    if b < axial_bins {
                        add(&mut top[b..=b], &[m]);
                    }
                }
            }
            (lateral, bottom, top)
        })
        .collect::<Vec<_>>()
        .into_iter()
        // Summed in slice order: the same sums for any thread count.
        .fold(
            (
                vec![[0.0; 3]; lateral_bins],
                vec![[0.0; 3]; axial_bins],
                vec![[0.0; 3]; axial_bins],
            ),
            |mut a, b| {
                add(&mut a.0, &b.0);
                add(&mut a.1, &b.1);
                add(&mut a.2, &b.2);
                a
            },
        )
}

/// Thickness in mm of a container wall inside the fitted shape: lateral, bottom, top.
pub(super) fn container_wall(values: &Array3<f32>, grid: &Grid, outer: &SampleShape) -> [f64; 3] {
    let mut walls = homogeneous_wall(values, grid, outer);
    if let Some(lateral) = profile_wall(values, grid, outer) {
        walls[0] = lateral;
    }
    walls
}

/// Thinnest wall the profile fit looks for, in voxels: a single brighter or darker
/// voxel layer is more often a skin of the concrete (mortar-rich at a mould) than a
/// container.
const MIN_WALL_VOX: f64 = 1.5;

/// Thinnest wall whose level may run across it, in voxels: over fewer the trend is
/// the blur's, and a sloped wall would model a brighter rim (cupping) as a wall.
const MIN_SLOPED_WALL_VOX: f64 = 3.0;

/// Bins of the radial mean profile, in voxels.
const PROFILE_BIN_VOX: f64 = 0.25;
/// The profile starts this far outside the fitted surface (voxels).
const PROFILE_OUTSIDE_VOX: f64 = 4.0;

/// Standard normal cumulative distribution (Abramowitz and Stegun 7.1.26 for erf,
/// absolute error below 1.5e-7).
pub(super) fn normal_cdf(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erf = 1.0 - poly * (-x * x).exp();
    0.5 * (1.0 + erf.copysign(z))
}

/// Mean grey value per bin of signed depth below the lateral surface (negative
/// outside), from `PROFILE_OUTSIDE_VOX` outside to `inside_vox` inside, in slices
/// more than four voxels from the top and bottom. Bins of voxels.
fn radial_profile(
    values: &Array3<f32>,
    grid: &Grid,
    shape: &SampleShape,
    inside_vox: f64,
) -> Vec<Moments> {
    let h = grid.spacing[0];
    let hz = grid.spacing[2];
    let bins = ((inside_vox + PROFILE_OUTSIDE_VOX) / PROFILE_BIN_VOX) as usize;
    let (lo, hi) = shape.z_range();
    values
        .axis_iter(Axis(0))
        .into_par_iter()
        .enumerate()
        .map(|(z, slice)| {
            let mut profile = vec![[0.0; 3]; bins];
            let pz = grid.world([z, 0, 0])[2];
            if pz - lo <= 4.0 * hz || hi - pz <= 4.0 * hz {
                return profile;
            }
            for ((y, x), &v) in slice.indexed_iter() {
                let depth = shape.lateral_depth(grid.world([z, y, x])) / h;
                let b = ((depth + PROFILE_OUTSIDE_VOX) / PROFILE_BIN_VOX).floor();
                if b >= 0.0 && (b as usize) < bins {
                    let v = f64::from(v);
                    add(&mut profile[b as usize..=b as usize], &[[1.0, v, v * v]]);
                }
            }
            profile
        })
        .collect::<Vec<_>>()
        .into_iter()
        // Summed in slice order: the same sums for any thread count.
        .fold(vec![[0.0; 3]; bins], |mut a, b| {
            add(&mut a, &b);
            a
        })
}

/// Weighted least squares for the levels of a profile model whose value is
/// `basis . levels`; returns the residual sum of squares and the levels.
fn fit_levels<const K: usize>(
    points: &[(f64, f64, f64)],
    basis: impl Fn(f64) -> [f64; K],
) -> Option<(f64, [f64; K])> {
    let mut a = [[0.0f64; K]; K];
    let mut r = [0.0f64; K];
    for &(d, m, w) in points {
        let b = basis(d);
        for i in 0..K {
            r[i] += w * b[i] * m;
            for j in 0..K {
                a[i][j] += w * b[i] * b[j];
            }
        }
    }
    let levels = solve(a, r)?;
    let rss = points
        .iter()
        .map(|&(d, m, w)| {
            let b = basis(d);
            let model: f64 = (0..K).map(|i| b[i] * levels[i]).sum();
            w * (m - model).powi(2)
        })
        .sum();
    Some((rss, levels))
}

/// Gaussian elimination with partial pivoting; None when singular.
fn solve<const K: usize>(mut a: [[f64; K]; K], mut r: [f64; K]) -> Option<[f64; K]> {
    for c in 0..K {
        let p = (c..K).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-12 {
            return None;
        }
        a.swap(c, p);
        r.swap(c, p);
        let pivot = a[c];
        for i in c + 1..K {
            let f = a[i][c] / pivot[c];
            for (x, &p) in a[i][c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
            r[i] -= f * r[c];
        }
    }
    let mut x = [0.0; K];
    for c in (0..K).rev() {
        let s: f64 = (c + 1..K).map(|j| a[c][j] * x[j]).sum();
        x[c] = (r[c] - s) / a[c][c];
    }
    Some(x)
}

/// Thickness in mm, from the fitted lateral surface inward, of a tube around the
/// concrete (a wall and any air gap behind it), found on the radial profiles of the
/// mean and of the deviation of the grey values. Both are fitted with air meeting
/// the concrete at a blurred step, and with air, a wall (own level, thickness t),
/// optionally an air gap g, then the concrete (with a linear trend inward, e.g.
/// cupping); positions, blur and thicknesses are searched on a grid of quarter
/// voxels, levels by least squares, each profile's residual relative to its own
/// direct fit. A wall is kept when it halves the residuals together, is at least
/// [`MIN_WALL_VOX`] thick, and stands out from the concrete by its mean (a quarter
/// of the air-concrete step) or by its homogeneity (half the concrete's deviation): walls
/// at the concrete's mean level differ in texture, thin blurred ones in level.
fn profile_wall(values: &Array3<f32>, grid: &Grid, outer: &SampleShape) -> Option<f64> {
    let h = grid.spacing[0];
    let half_width_vox = outer.lateral_half_width() / h;
    let max_wall_vox = (0.15 * half_width_vox).clamp(2.0, 16.0);
    let inside_vox = max_wall_vox + 8.0;
    let profile = radial_profile(values, grid, outer, inside_vox);
    // (depth in voxels, mean, deviation); each bin counts as one point, whatever its
    // voxel count (outer bins of a cylinder hold more voxels than inner ones).
    let bins: Vec<(f64, f64, f64)> = profile
        .iter()
        .enumerate()
        .filter(|(_, m)| m[0] >= 8.0)
        .map(|(b, m)| {
            let depth = (b as f64 + 0.5) * PROFILE_BIN_VOX - PROFILE_OUTSIDE_VOX;
            let mean = m[1] / m[0];
            (depth, mean, (m[2] / m[0] - mean * mean).max(0.0).sqrt())
        })
        .collect();
    if bins.len() < 16 {
        return None;
    }
    let profiles = Profiles {
        means: bins.iter().map(|&(d, m, _)| (d, m, 1.0)).collect(),
        deviations: bins.iter().map(|&(d, _, s)| (d, s, 1.0)).collect(),
    };
    let direct = profiles.direct_fit()?;
    let best = profiles.best_wall(&direct, max_wall_vox)?;
    if best.score >= 1.0 || best.concrete_start <= 0.0 {
        return None;
    }
    // A flat wall's inner edge is fitted with its blur; a sloped one's fades.
    let [level, trend] = best.concrete;
    let depth_vox = if best.sloped {
        inner_edge(&bins, best.wall_start, best.concrete_start, |d| {
            level + trend * d
        })
    } else {
        best.concrete_start
    };
    (depth_vox > 0.0).then_some(depth_vox * h)
}

/// Positions on a grid of quarter voxels from `lo` to `hi`.
fn quarters(lo: f64, hi: f64) -> impl Iterator<Item = f64> {
    let n = ((hi - lo) / PROFILE_BIN_VOX).round() as usize;
    (0..=n).map(move |i| lo + i as f64 * PROFILE_BIN_VOX)
}

/// The blurs (voxels) the edges are fitted with.
const EDGE_BLURS: [f64; 5] = [0.5, 0.7, 0.9, 1.2, 1.6];

/// The radial profiles of the mean and of the deviation, as (depth, value, weight).
struct Profiles {
    means: Vec<(f64, f64, f64)>,
    deviations: Vec<(f64, f64, f64)>,
}

/// Air meeting the concrete directly: each profile's residual, and the mean levels
/// (air, concrete, the concrete's trend).
struct DirectFit {
    mean_rss: f64,
    deviation_rss: f64,
    levels: [f64; 3],
}

/// The best wall: its score (the residuals relative to the direct fit's), where it
/// starts, where the concrete starts, the concrete's level and trend, and whether
/// the wall's level runs across it.
#[derive(Clone, Copy)]
struct WallFit {
    score: f64,
    wall_start: f64,
    concrete_start: f64,
    concrete: [f64; 2],
    sloped: bool,
}

impl Profiles {
    fn direct_fit(&self) -> Option<DirectFit> {
        let basis = |s0: f64, sigma: f64| {
            move |d: f64| {
                let p = normal_cdf((d - s0) / sigma);
                [1.0 - p, p, p * d]
            }
        };
        let mut best: Option<DirectFit> = None;
        for s0 in quarters(-2.0, 3.0) {
            for &sigma in &EDGE_BLURS {
                let (Some(m), Some(sd)) = (
                    fit_levels(&self.means, basis(s0, sigma)),
                    fit_levels(&self.deviations, basis(s0, sigma)),
                ) else {
                    continue;
                };
                let better = best.as_ref().is_none_or(|b| {
                    m.0 / b.mean_rss.max(1e-300) + sd.0 / b.deviation_rss.max(1e-300) < 2.0
                });
                if better {
                    best = Some(DirectFit {
                        mean_rss: m.0,
                        deviation_rss: sd.0,
                        levels: m.1,
                    });
                }
            }
        }
        best
    }

    /// The wall (start, thickness, gap behind it, blur) that fits both profiles best.
    fn best_wall(&self, direct: &DirectFit, max_wall_vox: f64) -> Option<WallFit> {
        let mut best: Option<WallFit> = None;
        for s0 in quarters(-2.0, 2.0) {
            for t in quarters(MIN_WALL_VOX, max_wall_vox) {
                for g in std::iter::once(0.0).chain(quarters(0.5, 3.0)) {
                    for &sigma in &EDGE_BLURS {
                        for fit in self.walls_at(direct, (s0, t, g, sigma)) {
                            if best.is_none_or(|b| fit.score < b.score) {
                                best = Some(fit);
                            }
                        }
                    }
                }
            }
        }
        best
    }

    /// The distinct walls starting at `s0`, `t` thick, with a gap `g` behind, blurred
    /// by `sigma`: one of flat level, and one whose level runs across it.
    fn walls_at(
        &self,
        direct: &DirectFit,
        (s0, t, g, sigma): (f64, f64, f64, f64),
    ) -> impl Iterator<Item = WallFit> {
        let [air, _, _] = direct.levels;
        let step = (direct.levels[1] - air).abs();
        let edges = |d: f64| {
            let cdf = |at: f64| normal_cdf((d - at) / sigma);
            (cdf(s0), cdf(s0 + t), cdf(s0 + t + g))
        };
        // Levels: air (outside and in the gap), wall, concrete (and its trend inward).
        let flat = |d: f64| {
            let (p0, pt, pg) = edges(d);
            [1.0 - p0 + pt - pg, p0 - pt, pg, pg * d]
        };
        let fits = fit_levels(&self.means, flat).zip(fit_levels(&self.deviations, flat));
        let flat_fit = fits.map(|((rm, m), (rs, sd))| {
            // A wall differs from the concrete by its level or by its homogeneity.
            let distinct = (m[1] - m[2]).abs() >= 0.25 * step || sd[1] <= 0.5 * sd[2];
            (rm, rs, [m[2], m[3]], distinct, false)
        });
        // The wall's level may also run across it (a mould's skin and its inner
        // layer differ). Such a wall touches the concrete and lies beyond it from
        // the air, at both of its faces and on average by a tenth of the step; else
        // it would model the blurred edge.
        let sloped = |d: f64| {
            let (p0, pt, pg) = edges(d);
            let wall = p0 - pt;
            [
                1.0 - p0 + pt - pg,
                wall,
                wall * (d - s0 - 0.5 * t),
                pg,
                pg * d,
            ]
        };
        let fits = (g == 0.0 && t >= MIN_SLOPED_WALL_VOX)
            .then(|| fit_levels(&self.means, sloped).zip(fit_levels(&self.deviations, sloped)))
            .flatten();
        let sloped_fit = fits.map(|((rm, m), (rs, _))| {
            let concrete = m[3] + m[4] * (s0 + t);
            let outward = (concrete - air).signum();
            let beyond = |level: f64, by: f64| (level - concrete) * outward >= by;
            let faces = [m[1] - 0.5 * t * m[2], m[1] + 0.5 * t * m[2]];
            let distinct = beyond(m[1], 0.1 * step) && faces.iter().all(|&f| beyond(f, 0.0));
            (rm, rs, [m[3], m[4]], distinct, true)
        });
        let (direct_mean, direct_deviation) = (direct.mean_rss, direct.deviation_rss);
        flat_fit
            .into_iter()
            .chain(sloped_fit)
            .filter(|fit| fit.3)
            .map(move |(rm, rs, concrete, _, sloped)| WallFit {
                score: rm / direct_mean.max(1e-300) + rs / direct_deviation.max(1e-300),
                wall_start: s0,
                concrete_start: s0 + t + g,
                concrete,
                sloped,
            })
    }
}

/// The share of the wall's contrast to the concrete left where the concrete starts.
const WALL_FADE: f64 = 0.25;

/// The concrete's surface behind a wall found between depths `wall_start` and
/// `concrete_start` (voxels): where the mean profile, going inward from the wall's
/// extreme (the bin farthest from the concrete's level), has come back three
/// quarters of the way to the concrete. The fitted model has one blur for all its
/// edges, but a mould's inner face is rough and mixes with the concrete's skin over
/// several voxels (on a real neutron scan the bright wall fades into the concrete
/// over four voxels where its outer edge takes one): its half level still lies in
/// the wall. At a sharp step the three-quarter point is 0.7 blur deep, a third of a
/// voxel of concrete left out rather than wall kept.
fn inner_edge(
    bins: &[(f64, f64, f64)],
    wall_start: f64,
    concrete_start: f64,
    concrete: impl Fn(f64) -> f64,
) -> f64 {
    let off = |&(d, m, _): &(f64, f64, f64)| (d, m - concrete(d));
    let Some(extreme) = bins
        .iter()
        .map(off)
        // A voxel clear of the air outside, up to a voxel into the concrete.
        .filter(|&(d, _)| d >= wall_start + 1.0 && d <= concrete_start + 1.0)
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
    else {
        return concrete_start;
    };
    let left = WALL_FADE * extreme.1;
    let mut previous = extreme;
    for (d, e) in bins.iter().map(off).filter(|&(d, _)| d > extreme.0) {
        if e * left.signum() <= left.abs() {
            // previous.1 and e lie on either side of `left`: the step is not zero.
            let t = (previous.1 - left) / (previous.1 - e);
            return previous.0 + t.clamp(0.0, 1.0) * (d - previous.0);
        }
        previous = (d, e);
    }
    concrete_start
}

/// Walls found by their homogeneity: lateral, bottom, top, in mm.
fn homogeneous_wall(values: &Array3<f32>, grid: &Grid, outer: &SampleShape) -> [f64; 3] {
    let h = grid.spacing[0];
    let hz = grid.spacing[2];
    let half_width_vox = outer.lateral_half_width() / h;
    let (lo, hi) = outer.z_range();
    let height_vox = (hi - lo) / hz;
    let lateral_bins = (2.0 * half_width_vox) as usize;
    let axial_bins = (0.5 * height_vox) as usize;
    let (lateral, _, _) = depth_profiles(values, grid, outer, lateral_bins, 0, 0.0);
    // The concrete's own variance: the middle of the lateral profile.
    let reference: Vec<f64> = (lateral_bins * 3 / 10..lateral_bins * 6 / 10)
        .filter_map(|b| variance(&lateral[b]))
        .collect();
    let Some(reference) = median(reference) else {
        return [0.0; 3];
    };
    let max_wall = (0.3 * lateral_bins as f64) as usize;
    let lateral_wall = wall_depth(&lateral[..max_wall], reference).map_or(0.0, |b| 0.5 * b * h);
    // The axial profile is taken inside the lateral wall, two voxels clear of it.
    let (_, bottom, top) =
        depth_profiles(values, grid, outer, 0, axial_bins, lateral_wall + 2.0 * h);
    let max_wall = (0.6 * axial_bins as f64) as usize;
    let mortar = concrete_mode(values, grid, outer, lateral_wall + 2.0 * h);
    let axial = |profile: &[Moments]| {
        wall_depth(&profile[..max_wall], reference)
            .filter(|&depth| mortar.is_none_or(|m| stands_apart(&profile[..depth as usize], m)))
            .map_or(0.0, |b| b * hz)
    };
    [lateral_wall, axial(&bottom), axial(&top)]
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Depth (in bins) of a container wall at the start of a depth profile: a run of at
/// least three bins whose variance is below 0.35^2 of the sample's `reference`
/// variance (a wall is homogeneous, concrete is not), starting within the first six
/// bins (the outer ones mix with air). The wall ends where the variance climbs
/// halfway from the wall's to the sample's, interpolated between bin centres.
fn wall_depth(profile: &[Moments], reference: f64) -> Option<f64> {
    let homogeneous = |b: usize| variance(&profile[b]).is_some_and(|v| v < 0.35 * 0.35 * reference);
    let start = (0..profile.len().min(6)).find(|&b| homogeneous(b))?;
    let end = (start..profile.len()).find(|&b| !homogeneous(b))?;
    if end - start < 3 {
        return None;
    }
    let wall = (start..end)
        .filter_map(|b| variance(&profile[b]))
        .sum::<f64>()
        / (end - start) as f64;
    let target = 0.5 * (wall + reference);
    let mut previous = (end as f64 - 0.5, wall);
    for (b, m) in profile.iter().enumerate().skip(end) {
        let Some(v) = variance(m) else { continue };
        let centre = b as f64 + 0.5;
        if v >= target {
            let t = (target - previous.1) / (v - previous.1).max(f64::MIN_POSITIVE);
            return Some(previous.0 + t.clamp(0.0, 1.0) * (centre - previous.0));
        }
        previous = (centre, v);
    }
    None
}
