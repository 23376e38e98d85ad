//! The sizing field of the graded remeshing: a target edge length (mm) at every
//! vertex of the smoothed complex, fine where the geometry needs it and coarse
//! elsewhere, growing by at most `grading` mm per mm along the surface.
//!
//! At a free vertex the size is the least of
//! - `GAP_FACTOR` times the gap: the distance to the nearest vertex of a sheet
//!   facing it across a thin layer of one region (the matrix between two close
//!   particles, a thin particle, matrix between a particle and the sample
//!   surface). A chord of length h on a sheet of curvature radius R lies h^2 / 8R
//!   inside it, so sizes a small multiple of the gap keep facing sheets apart;
//! - the curvature size sqrt(8 e R), whose chords stay within `chord_error` e of
//!   the smoothed surface;
//! - `max_size`;
//!
//! and at a held vertex the mean length of its held edges, or, where the junction
//! curves are resampled to the sizes, nothing of its own. Then sizes are bounded below by `min_size` and graded from
//! the smallest outwards (Dijkstra over the surface edges).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::mesh_math::{cross, dot, norm, sub};
use crate::shared::buckets::BucketGrid;

/// Size per mm of gap between facing sheets.
const GAP_FACTOR: f64 = 2.0;
/// Averaging passes over the vertex normals before the curvature is read.
const NORMAL_SMOOTHING_PASSES: usize = 2;

/// Parameters of the graded remeshing (`[surface.sizing]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SizingOptions {
    /// Smallest edge length, mm; None: one voxel.
    pub min_size_mm: Option<f64>,
    /// Largest edge length, mm; None: four voxels.
    pub max_size_mm: Option<f64>,
    /// Largest growth of the size per unit of distance along the surface
    /// (default 0.3; 0.5 gave 25 % fewer tets on phantoms but missed the quality
    /// bound on one with a container).
    pub grading: f64,
    /// How far a chord may lie from the smoothed surface, in voxels (default 0.2).
    pub chord_error_vox: f64,
}

impl Default for SizingOptions {
    fn default() -> Self {
        SizingOptions {
            min_size_mm: None,
            max_size_mm: None,
            grading: 0.3,
            chord_error_vox: 0.2,
        }
    }
}

impl SizingOptions {
    /// The `--size S` shorthand: S away from gaps, junctions and curvature, down
    /// to S / 4 where they ask for it.
    pub fn from_size(size_mm: f64) -> SizingOptions {
        SizingOptions {
            min_size_mm: Some(size_mm / 4.0),
            max_size_mm: Some(size_mm),
            ..SizingOptions::default()
        }
    }

    /// Minimum and maximum size in mm for a voxel edge of `voxel` mm.
    pub(crate) fn bounds(&self, voxel: f64) -> (f64, f64) {
        let min = self.min_size_mm.unwrap_or(voxel);
        let max = self.max_size_mm.unwrap_or(4.0 * voxel).max(min);
        (min, max)
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let positive = |x: Option<f64>| x.is_none_or(|x| x.is_finite() && x > 0.0);
        if !positive(self.min_size_mm) || !positive(self.max_size_mm) {
            return Err(Error::parameter(
                "a surface size (`min_size_mm`, `max_size_mm` or `--size`) is not positive",
                "give sizes in mm, e.g. `--size` of four voxel edges",
            ));
        }
        if let (Some(a), Some(b)) = (self.min_size_mm, self.max_size_mm) {
            if a > b {
                return Err(Error::parameter(
                    format!("min_size_mm {a} is above max_size_mm {b}"),
                    "give a minimum size at most the maximum",
                ));
            }
        }
        if !(self.grading.is_finite() && self.grading > 0.0) {
            return Err(Error::parameter(
                format!("grading {} is not positive", self.grading),
                "use a grading between 0.1 (gentle) and 1 (steep); default 0.3",
            ));
        }
        if !(self.chord_error_vox.is_finite() && self.chord_error_vox > 0.0) {
            return Err(Error::parameter(
                format!("chord_error_vox {} is not positive", self.chord_error_vox),
                "use 0.2 voxel (the default), less for closer surfaces, up to about 0.3",
            ));
        }
        Ok(())
    }
}

/// The sizes the field gave, for the report.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SizingReport {
    pub min_size_mm: f64,
    pub max_size_mm: f64,
    pub grading: f64,
    /// Sizes at the vertices of the smoothed complex: smallest, median, largest.
    pub smallest_mm: f64,
    pub median_mm: f64,
    pub largest_mm: f64,
}

/// The size at every vertex. `patches[t]` is triangle t's patch and `sides[t]` its
/// (inside, outside) labels, `held[v]` whether vertex v stays. Held vertices on
/// curves that will be resampled (`resampled`) take their size from their
/// neighbours; others keep the length of their held edges.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sizes(
    positions: &[[f64; 3]],
    triangles: &[[u32; 3]],
    patches: &[u32],
    sides: &[(u32, u32)],
    held: &[bool],
    resampled: &(dyn Fn(usize) -> bool + Sync),
    options: &SizingOptions,
    voxel: f64,
) -> (Vec<f64>, SizingReport) {
    let n = positions.len();
    let (min_size, max_size) = options.bounds(voxel);
    let chord = options.chord_error_vox * voxel;
    let around = Surroundings::new(positions, triangles, patches, sides);
    let grid = PointGrid::new(positions, max_size / GAP_FACTOR);
    let initial: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|v| {
            if around.patches[v].is_empty() {
                return max_size;
            }
            if held[v] {
                if resampled(v) {
                    return max_size;
                }
                return around
                    .held_edge_length(v, held)
                    .map_or(min_size, |length| length.clamp(min_size, max_size));
            }
            let mut size = max_size;
            if let Some(gap) = around.gap(v, &grid) {
                size = size.min(GAP_FACTOR * gap);
            }
            let curvature = around.curvature(v);
            if curvature > 0.0 {
                size = size.min((8.0 * chord / curvature).sqrt());
            }
            size.clamp(min_size, max_size)
        })
        .collect();
    let graded = grade(positions, &around.neighbours, initial, options.grading);
    let mut sorted = graded.clone();
    sorted.sort_by(f64::total_cmp);
    let report = SizingReport {
        min_size_mm: min_size,
        max_size_mm: max_size,
        grading: options.grading,
        smallest_mm: sorted.first().copied().unwrap_or(0.0),
        median_mm: sorted.get(sorted.len() / 2).copied().unwrap_or(0.0),
        largest_mm: sorted.last().copied().unwrap_or(0.0),
    };
    (graded, report)
}

/// What the size at a vertex depends on: its patches, the sides of its triangles,
/// its neighbours along edges, and its normal smoothed over its patch.
struct Surroundings<'a> {
    positions: &'a [[f64; 3]],
    patches: Vec<Vec<u32>>,
    sides: Vec<(u32, u32)>,
    neighbours: Vec<Vec<u32>>,
    normals: Vec<[f64; 3]>,
}

impl<'a> Surroundings<'a> {
    fn new(
        positions: &'a [[f64; 3]],
        triangles: &[[u32; 3]],
        patches: &[u32],
        sides: &[(u32, u32)],
    ) -> Surroundings<'a> {
        let n = positions.len();
        // Per vertex: its patches, and an area-weighted normal (meaningful for a
        // vertex of one patch).
        let mut vertex_patches: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut vertex_sides = vec![(0u32, 0u32); n];
        let mut normals = vec![[0.0f64; 3]; n];
        for (t, tri) in triangles.iter().enumerate() {
            let p = tri.map(|v| positions[v as usize]);
            let normal = cross(sub(p[1], p[0]), sub(p[2], p[0]));
            for &v in tri {
                let list = &mut vertex_patches[v as usize];
                if !list.contains(&patches[t]) {
                    list.push(patches[t]);
                }
                let m = &mut normals[v as usize];
                *m = [0, 1, 2].map(|k| m[k] + normal[k]);
                vertex_sides[v as usize] = sides[t];
            }
        }
        for m in &mut normals {
            let len = norm(*m);
            if len > 0.0 {
                *m = m.map(|x| x / len);
            }
        }
        let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
        for tri in triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                if !neighbours[a as usize].contains(&b) {
                    neighbours[a as usize].push(b);
                    neighbours[b as usize].push(a);
                }
            }
        }
        let mut around = Surroundings {
            positions,
            patches: vertex_patches,
            sides: vertex_sides,
            neighbours,
            normals,
        };
        around.smooth_normals();
        around
    }

    /// Normals averaged over the neighbours of the same patch, twice: the smoothed
    /// voxel surface still has a voxel-scale ripple that would read as curvature.
    fn smooth_normals(&mut self) {
        let same_patch = |v: usize, u: usize| {
            self.patches[v].len() == 1 && self.patches[u].contains(&self.patches[v][0])
        };
        let mut smooth = self.normals.clone();
        for _ in 0..NORMAL_SMOOTHING_PASSES {
            smooth = (0..self.positions.len())
                .into_par_iter()
                .map(|v| {
                    let sum = self.neighbours[v]
                        .iter()
                        .map(|&u| u as usize)
                        .filter(|&u| same_patch(v, u))
                        .fold(smooth[v], |s, u| [0, 1, 2].map(|k| s[k] + smooth[u][k]));
                    let len = norm(sum);
                    if len > 0.0 {
                        sum.map(|x| x / len)
                    } else {
                        smooth[v]
                    }
                })
                .collect();
        }
        self.normals = smooth;
    }

    /// The mean length of the edges from held vertex `v` to held neighbours.
    fn held_edge_length(&self, v: usize, held: &[bool]) -> Option<f64> {
        let p = self.positions[v];
        let lengths: Vec<f64> = self.neighbours[v]
            .iter()
            .filter(|&&u| held[u as usize])
            .map(|&u| norm(sub(self.positions[u as usize], p)))
            .collect();
        (!lengths.is_empty()).then(|| lengths.iter().sum::<f64>() / lengths.len() as f64)
    }

    /// The distance across the thinnest layer of a region at `v`: to the nearest
    /// vertex u on a sheet that bounds the same region, whose normal into it faces
    /// v's, and that lies ahead of v's.
    fn gap(&self, v: usize, grid: &PointGrid) -> Option<f64> {
        let p = self.positions[v];
        let normal = self.normals[v];
        let (inside, outside) = self.sides[v];
        grid.nearest(p, |u| {
            let u = u as usize;
            if u == v || self.patches[u].len() != 1 || self.neighbours[v].contains(&(u as u32)) {
                return false;
            }
            let (i, o) = self.sides[u];
            let nu = self.normals[u];
            [inside, outside].into_iter().any(|r| {
                if r != i && r != o {
                    return false;
                }
                let into_v = if r == outside {
                    normal
                } else {
                    normal.map(|x| -x)
                };
                let into_u = if r == o { nu } else { nu.map(|x| -x) };
                dot(into_v, into_u) < -0.5 && dot(into_v, sub(self.positions[u], p)) > 0.0
            })
        })
    }

    /// The mean turn of the normal per mm from `v` to its neighbours of the same
    /// patch.
    fn curvature(&self, v: usize) -> f64 {
        let p = self.positions[v];
        let own = self.patches[v][0];
        let turns: Vec<f64> = self.neighbours[v]
            .iter()
            .map(|&u| u as usize)
            .filter(|&u| self.patches[u].contains(&own))
            .filter_map(|u| {
                let d = norm(sub(self.positions[u], p));
                (d > 0.0).then(|| {
                    dot(self.normals[u], self.normals[v])
                        .clamp(-1.0, 1.0)
                        .acos()
                        / d
                })
            })
            .collect();
        if turns.is_empty() {
            0.0
        } else {
            turns.iter().sum::<f64>() / turns.len() as f64
        }
    }
}

/// h(v) = min over u of h0(u) + grading |uv| along the edges: Dijkstra from every
/// vertex at once, smallest first (ties by vertex id).
fn grade(
    positions: &[[f64; 3]],
    neighbours: &[Vec<u32>],
    mut size: Vec<f64>,
    grading: f64,
) -> Vec<f64> {
    // Sizes are positive, so their bit patterns order as the numbers do. A vertex
    // at the largest size lowers none of its neighbours: it enters the heap only
    // once one lowers it.
    let largest = size.iter().copied().fold(0.0, f64::max);
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = size
        .iter()
        .enumerate()
        .filter(|(_, &h)| h < largest)
        .map(|(v, h)| Reverse((h.to_bits(), v as u32)))
        .collect();
    let mut done = vec![false; size.len()];
    while let Some(Reverse((bits, v))) = heap.pop() {
        let v = v as usize;
        if done[v] || f64::from_bits(bits) > size[v] {
            continue;
        }
        done[v] = true;
        for &u in &neighbours[v] {
            let u = u as usize;
            let through = size[v] + grading * norm(sub(positions[u], positions[v]));
            if through < size[u] {
                size[u] = through;
                heap.push(Reverse((through.to_bits(), u as u32)));
            }
        }
    }
    size
}

/// Points sorted into the cells of a grid over their bounding box, for the nearest
/// point that passes a test within a radius of at most one cell's edge.
struct PointGrid<'a> {
    points: &'a [[f64; 3]],
    radius: f64,
    grid: BucketGrid,
    /// Points of cell c: `members[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    members: Vec<u32>,
}

impl<'a> PointGrid<'a> {
    fn new(points: &'a [[f64; 3]], radius: f64) -> Self {
        // Cells of at least the search radius, and no more than 256 along an axis.
        let grid = BucketGrid::over(points, radius, 256);
        let cells: Vec<usize> = points.iter().map(|&p| grid.index(grid.coords(p))).collect();
        let mut starts = vec![0u32; grid.len() + 1];
        for &c in &cells {
            starts[c + 1] += 1;
        }
        for c in 1..starts.len() {
            starts[c] += starts[c - 1];
        }
        let mut next = starts.clone();
        let mut members = vec![0; points.len()];
        for (i, &c) in cells.iter().enumerate() {
            members[next[c] as usize] = i as u32;
            next[c] += 1;
        }
        PointGrid {
            points,
            radius,
            grid,
            starts,
            members,
        }
    }

    /// Distance to the nearest point within the radius that `accept` takes.
    fn nearest(&self, p: [f64; 3], accept: impl Fn(u32) -> bool) -> Option<f64> {
        let c = self.grid.coords(p);
        let range = |k: usize| c[k].saturating_sub(1)..=(c[k] + 1).min(self.grid.dims[k] - 1);
        let mut best: Option<f64> = None;
        for z in range(2) {
            for y in range(1) {
                for x in range(0) {
                    let cell = self.grid.index([x, y, z]);
                    let members =
                        &self.members[self.starts[cell] as usize..self.starts[cell + 1] as usize];
                    for &u in members {
                        let d = sub(self.points[u as usize], p);
                        let squared = dot(d, d);
                        let closer =
                            best.map_or(squared <= self.radius * self.radius, |b| squared < b);
                        if closer && accept(u) {
                            best = Some(squared);
                        }
                    }
                }
            }
        }
        best.map(f64::sqrt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_grid_finds_the_nearest_accepted_point_within_the_radius_only() {
        // The extent makes cells wider than the radius: the radius still holds.
        let points = [
            [0.0, 0.0, 0.0],
            [0.3, 0.0, 0.0],
            [0.05, 0.05, 0.0],
            [0.08, 0.0, 0.0],
            [100.0, 0.0, 0.0],
        ];
        let grid = PointGrid::new(&points, 0.1);
        assert!(grid.grid.cell > grid.radius);
        let from_origin = |accept: &dyn Fn(u32) -> bool| grid.nearest([0.0; 3], accept);
        assert_eq!(from_origin(&|u| u == 1), None);
        let near = |d: Option<f64>, expected: f64| d.is_some_and(|d| (d - expected).abs() < 1e-12);
        assert!(near(from_origin(&|u| u != 0), 0.05f64.hypot(0.05)));
        assert!(near(from_origin(&|u| u == 3), 0.08));
    }

    #[test]
    fn grading_bounds_the_growth_and_keeps_the_smallest() {
        // A line of ten points 1 mm apart, one small size at the start.
        let positions: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, 0.0, 0.0]).collect();
        let neighbours: Vec<Vec<u32>> = (0..10u32)
            .map(|i| {
                [i.checked_sub(1), (i < 9).then_some(i + 1)]
                    .into_iter()
                    .flatten()
                    .collect()
            })
            .collect();
        let mut initial = vec![5.0; 10];
        initial[0] = 0.5;
        initial[6] = 0.1;
        let graded = grade(&positions, &neighbours, initial, 0.25);
        let expected = [0.5, 0.75, 1.0, 0.85, 0.6, 0.35, 0.1, 0.35, 0.6, 0.85];
        for (g, e) in graded.iter().zip(expected) {
            assert!((g - e).abs() < 1e-12, "{graded:?}");
        }
    }

    #[test]
    fn two_facing_sheets_get_sizes_from_their_gap() {
        // Two parallel 20 x 20 mm grids (1 mm spacing) 0.5 mm apart, patches 0 and 1.
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        let mut patches = Vec::new();
        for (sheet, z) in [0.0, 0.5].into_iter().enumerate() {
            let base = positions.len() as u32;
            for j in 0..21 {
                for i in 0..21 {
                    positions.push([i as f64, j as f64, z]);
                }
            }
            for j in 0..20u32 {
                for i in 0..20u32 {
                    let a = base + j * 21 + i;
                    let t = if sheet == 0 {
                        [[a, a + 1, a + 22], [a, a + 22, a + 21]]
                    } else {
                        [[a, a + 22, a + 1], [a, a + 21, a + 22]]
                    };
                    triangles.extend(t);
                    patches.extend([sheet as u32; 2]);
                }
            }
        }
        let held = vec![false; positions.len()];
        let options = SizingOptions {
            min_size_mm: Some(0.1),
            max_size_mm: Some(4.0),
            ..SizingOptions::default()
        };
        let sides: Vec<(u32, u32)> = patches.iter().map(|&p| (p + 2, 1)).collect();
        let none = |_: usize| false;
        let (sizes, report) = sizes(
            &positions, &triangles, &patches, &sides, &held, &none, &options, 1.0,
        );
        assert!(sizes.iter().all(|&h| (h - 1.0).abs() < 1e-9), "{report:?}");
        // 30 mm apart the other sheet is out of reach: flat sheets take the largest size.
        let far: Vec<[f64; 3]> = positions
            .iter()
            .map(|p| [p[0], p[1], if p[2] > 0.0 { 30.0 } else { 0.0 }])
            .collect();
        let (sizes, _) = super::sizes(
            &far, &triangles, &patches, &sides, &held, &none, &options, 1.0,
        );
        assert!(sizes.iter().all(|&h| (h - 4.0).abs() < 1e-9));
    }
}
