//! `compare`: two tet meshes of one sample (from any workflow) held against each
//! other. Particles are matched by overlap on a common grid; interfaces are compared
//! by distance, sampled on one and measured to the other's triangles; volumes,
//! centroids and tet quality come from the tets themselves.

use std::collections::HashMap;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::model::mesh_math::{bounding_box, closest_on_triangle, cross, dot, norm, sub};
use crate::model::TetMesh;
use crate::shared::raster::CellGrid;
use crate::shared::tet_shape::dihedral_range;

/// How particles are found in a mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ParticleSplit {
    /// Each non-matrix region is a particle, unless the mesh has only one: then its
    /// connected pieces are (a mesh that puts every aggregate in one region, as the
    /// seed's MATLAB workflow does).
    Auto,
    /// Each face-connected piece of a non-matrix region is a particle.
    Components,
    /// Each non-matrix region is a particle.
    Regions,
}

/// Parameters of [`compare`].
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Edge of the common grid's cells in mm; `None`: the longest side of the two
    /// meshes' bounding box over 160.
    pub grid_step_mm: Option<f64>,
    /// Least intersection over union for two particles to count as matched 1:1.
    pub min_iou: f64,
    pub split: ParticleSplit,
    /// B's coordinates are multiplied by this, then `offset_b_mm` is added: for a
    /// mesh in other units (1000 for metres, the voxel size for voxel units) or frame.
    pub scale_b: f64,
    pub offset_b_mm: [f64; 3],
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            grid_step_mm: None,
            min_iou: 0.5,
            split: ParticleSplit::Auto,
            scale_b: 1.0,
            offset_b_mm: [0.0; 3],
        }
    }
}

/// Bin edges (degrees) of the minimum-dihedral histograms.
pub const DIHEDRAL_BINS: [f64; 10] = [0.0, 1.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 60.0];

/// One mesh as `compare` sees it.
#[derive(Debug, Clone, Serialize)]
pub struct MeshSide {
    pub nodes: usize,
    pub tets: usize,
    pub regions: usize,
    /// The region taken as matrix: the one named `matrix`, else the largest.
    pub matrix_region: u32,
    pub matrix_region_name: String,
    /// Whether particles are the connected pieces of regions.
    pub particles_from_components: bool,
    pub particles: usize,
    /// Bounding box (B's after `scale_b` and `offset_b_mm`).
    pub bbox_min_mm: [f64; 3],
    pub bbox_max_mm: [f64; 3],
    pub volume_mm3: f64,
    /// Particle volume over total volume.
    pub aggregate_fraction: f64,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    /// Tets per bin of [`DIHEDRAL_BINS`] (the last bin is open).
    pub min_dihedral_histogram: Vec<usize>,
}

/// A particle of A matched 1:1 with one of B.
#[derive(Debug, Clone, Serialize)]
pub struct ParticlePair {
    /// Region ids (and, for particles split by connectivity, piece numbers from 0).
    pub region_a: u32,
    pub piece_a: u32,
    pub region_b: u32,
    pub piece_b: u32,
    pub volume_a_mm3: f64,
    pub volume_b_mm3: f64,
    /// (B - A) / A.
    pub volume_difference: f64,
    pub centroid_distance_mm: f64,
    pub iou: f64,
}

/// How the particles of one side relate to the other's.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MatchCounts {
    /// Matched 1:1 (mutual best overlap, IoU at least `min_iou`).
    pub matched: usize,
    /// Whose larger part lies in a particle of the other mesh that also holds the
    /// larger part of another of this side's particles.
    pub merged: usize,
    /// Holding the larger part of two or more of the other mesh's particles.
    pub split: usize,
    /// None of the above (mostly matrix in the other mesh, or a poor overlap).
    pub unmatched: usize,
}

/// Distances between the two meshes' interfaces (faces between matrix and
/// particles and between particles), in mm.
#[derive(Debug, Clone, Serialize)]
pub struct InterfaceDistance {
    pub hausdorff_mm: f64,
    /// Area-weighted mean, averaged over the two directions.
    pub mean_mm: f64,
    pub a_to_b_max_mm: f64,
    pub b_to_a_max_mm: f64,
    pub a_to_b_mean_mm: f64,
    pub b_to_a_mean_mm: f64,
    pub samples_a: usize,
    pub samples_b: usize,
}

/// The result of [`compare`]; its top-level fields are the keys scripts read.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Share of A's particles matched 1:1 in B.
    pub matched_fraction: f64,
    pub aggregate_fraction_a: f64,
    pub aggregate_fraction_b: f64,
    /// `None` when the frames differ (see `frames_differ`): not measured.
    pub interface_hausdorff_mm: Option<f64>,
    pub interface_mean_mm: Option<f64>,
    /// (B - A) / A of the total volume.
    pub total_volume_difference: f64,
    /// Of matched pairs: the median and largest |volume difference|, centroid
    /// distance, and the median and smallest IoU.
    pub median_abs_volume_difference: f64,
    pub max_abs_volume_difference: f64,
    pub median_centroid_distance_mm: f64,
    pub max_centroid_distance_mm: f64,
    pub median_iou: f64,
    pub min_iou: f64,
    /// IoU of the union of all particles (the aggregate phase) on the grid.
    pub aggregate_iou: f64,
    pub grid_step_mm: f64,
    /// The two meshes' bounding boxes share less than half of the smaller one: they
    /// are likely in different units or frames (see `scale_b`, `offset_b_mm`).
    pub frames_differ: bool,
    pub a: MeshSide,
    pub b: MeshSide,
    pub matches_a: MatchCounts,
    pub matches_b: MatchCounts,
    pub interface: Option<InterfaceDistance>,
    pub pairs: Vec<ParticlePair>,
    pub dihedral_bins_deg: Vec<f64>,
}

/// The particles of a mesh: per tet its particle (`None`: matrix).
struct Particles {
    matrix_region: u32,
    from_components: bool,
    of_tet: Vec<Option<u32>>,
    /// Region and piece of each particle.
    keys: Vec<(u32, u32)>,
    volume: Vec<f64>,
    centroid: Vec<[f64; 3]>,
}

fn tet_points(mesh: &TetMesh, t: usize) -> [[f64; 3]; 4] {
    mesh.tets[t].map(|v| mesh.points[v as usize])
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

/// Tet faces as sorted vertex triples, with the tets that share them (one or two).
fn face_map(mesh: &TetMesh) -> HashMap<[u32; 3], (u32, u32)> {
    let mut faces: HashMap<[u32; 3], (u32, u32)> = HashMap::with_capacity(mesh.tets.len() * 2);
    for (t, tet) in mesh.tets.iter().enumerate() {
        for skip in 0..4 {
            let mut f = [0u32; 3];
            let mut k = 0;
            for (i, &v) in tet.iter().enumerate() {
                if i != skip {
                    f[k] = v;
                    k += 1;
                }
            }
            f.sort_unstable();
            faces
                .entry(f)
                .and_modify(|e| e.1 = t as u32)
                .or_insert((t as u32, u32::MAX));
        }
    }
    faces
}

fn find_particles(
    mesh: &TetMesh,
    split: ParticleSplit,
    faces: &HashMap<[u32; 3], (u32, u32)>,
) -> Particles {
    let mut region_volume: HashMap<u32, f64> = HashMap::new();
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        *region_volume.entry(r).or_default() += mesh.tet_volume(t);
    }
    let named = mesh
        .tags
        .regions
        .iter()
        .find(|(_, n)| n.eq_ignore_ascii_case("matrix"))
        .map(|(id, _)| *id)
        .filter(|id| region_volume.contains_key(id));
    let matrix_region = named.unwrap_or_else(|| {
        let mut v: Vec<(u32, f64)> = region_volume.iter().map(|(&r, &v)| (r, v)).collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        v[0].0
    });
    let from_components = match split {
        ParticleSplit::Components => true,
        ParticleSplit::Regions => false,
        ParticleSplit::Auto => region_volume.len() <= 2,
    };
    // Union-find over tets joined across faces inside one region.
    let mut piece_root: Vec<u32> = (0..mesh.tets.len() as u32).collect();
    if from_components {
        let mut pairs: Vec<(u32, u32)> = faces
            .values()
            .filter(|&&(a, b)| {
                b != u32::MAX && mesh.tet_region[a as usize] == mesh.tet_region[b as usize]
            })
            .copied()
            .collect();
        pairs.sort_unstable();
        for (a, b) in pairs {
            let (ra, rb) = (find(&mut piece_root, a), find(&mut piece_root, b));
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            piece_root[hi as usize] = lo;
        }
    }
    // Particles numbered by region, then by first tet of the piece.
    let mut key_of_tet: Vec<Option<(u32, u32)>> = vec![None; mesh.tets.len()];
    let mut pieces_per_region: HashMap<u32, HashMap<u32, u32>> = HashMap::new();
    for (t, key) in key_of_tet.iter_mut().enumerate() {
        let region = mesh.tet_region[t];
        if region == matrix_region {
            continue;
        }
        let root = if from_components {
            find(&mut piece_root, t as u32)
        } else {
            0
        };
        let pieces = pieces_per_region.entry(region).or_default();
        let next = pieces.len() as u32;
        let piece = *pieces.entry(root).or_insert(next);
        *key = Some((region, piece));
    }
    let mut keys: Vec<(u32, u32)> = key_of_tet.iter().flatten().copied().collect();
    keys.sort_unstable();
    keys.dedup();
    let index: HashMap<(u32, u32), u32> = keys
        .iter()
        .enumerate()
        .map(|(i, &k)| (k, i as u32))
        .collect();
    let of_tet: Vec<Option<u32>> = key_of_tet.iter().map(|k| k.map(|k| index[&k])).collect();
    let mut volume = vec![0.0; keys.len()];
    let mut moment = vec![[0.0; 3]; keys.len()];
    for (t, p) in of_tet.iter().enumerate() {
        if let Some(p) = *p {
            let v = mesh.tet_volume(t);
            let pts = tet_points(mesh, t);
            volume[p as usize] += v;
            for k in 0..3 {
                moment[p as usize][k] += v * (pts[0][k] + pts[1][k] + pts[2][k] + pts[3][k]) / 4.0;
            }
        }
    }
    let centroid = moment
        .iter()
        .zip(&volume)
        .map(|(m, &v)| if v > 0.0 { m.map(|c| c / v) } else { [0.0; 3] })
        .collect();
    Particles {
        matrix_region,
        from_components,
        of_tet,
        keys,
        volume,
        centroid,
    }
}

/// Per cell of `grid`: 0 outside the mesh, 1 matrix, `2 + p` particle `p`. Tets
/// are rasterised in parallel and written in tet order, so the result does not
/// depend on the thread count.
fn rasterise(grid: &CellGrid, mesh: &TetMesh, particles: &Particles) -> Vec<u32> {
    let cells_of: Vec<Vec<usize>> = (0..mesh.tets.len())
        .into_par_iter()
        .map(|t| grid.tet_cells(tet_points(mesh, t)))
        .collect();
    let mut values = vec![0u32; grid.len()];
    for (t, cells) in cells_of.iter().enumerate() {
        let value = particles.of_tet[t].map_or(1, |p| p + 2);
        for &c in cells {
            values[c] = value;
        }
    }
    values
}

fn side(mesh: &TetMesh, particles: &Particles) -> MeshSide {
    let shapes: Vec<(f64, f64)> = (0..mesh.tets.len())
        .into_par_iter()
        .map(|t| dihedral_range(tet_points(mesh, t)))
        .collect();
    let mut histogram = vec![0usize; DIHEDRAL_BINS.len()];
    for (lo, _) in &shapes {
        let bin = DIHEDRAL_BINS
            .iter()
            .rposition(|&edge| *lo >= edge)
            .unwrap_or(0);
        histogram[bin] += 1;
    }
    let volume: f64 = (0..mesh.tets.len()).map(|t| mesh.tet_volume(t)).sum();
    let particle_volume: f64 = particles.volume.iter().sum();
    let mut regions = mesh.tet_region.clone();
    regions.sort_unstable();
    regions.dedup();
    let (bbox_min_mm, bbox_max_mm) = bounding_box(&mesh.points);
    MeshSide {
        bbox_min_mm,
        bbox_max_mm,
        nodes: mesh.points.len(),
        tets: mesh.tets.len(),
        regions: regions.len(),
        matrix_region: particles.matrix_region,
        matrix_region_name: mesh.tags.region_name(particles.matrix_region).map_or_else(
            || format!("region_{}", particles.matrix_region),
            str::to_string,
        ),
        particles_from_components: particles.from_components,
        particles: particles.keys.len(),
        volume_mm3: volume,
        aggregate_fraction: if volume > 0.0 {
            particle_volume / volume
        } else {
            0.0
        },
        min_dihedral_deg: shapes.iter().map(|s| s.0).fold(f64::INFINITY, f64::min),
        max_dihedral_deg: shapes.iter().map(|s| s.1).fold(0.0, f64::max),
        min_dihedral_histogram: histogram,
    }
}

/// Best partner and the overlap counts of each particle with the other side's.
struct Overlaps {
    /// Cells of each particle on each side.
    size_a: Vec<u64>,
    size_b: Vec<u64>,
    /// (particle of A, particle of B) -> shared cells.
    shared: HashMap<(u32, u32), u64>,
}

impl Overlaps {
    fn new(grid_a: &[u32], grid_b: &[u32], na: usize, nb: usize) -> Self {
        let mut size_a = vec![0u64; na];
        let mut size_b = vec![0u64; nb];
        let mut shared = HashMap::new();
        for (&a, &b) in grid_a.iter().zip(grid_b) {
            if a >= 2 {
                size_a[(a - 2) as usize] += 1;
            }
            if b >= 2 {
                size_b[(b - 2) as usize] += 1;
            }
            if a >= 2 && b >= 2 {
                *shared.entry((a - 2, b - 2)).or_insert(0) += 1;
            }
        }
        Overlaps {
            size_a,
            size_b,
            shared,
        }
    }

    /// Per particle of one side, the partner with the largest overlap (ties: the
    /// smaller index) and that overlap.
    fn best(&self, a_side: bool) -> Vec<Option<(u32, u64)>> {
        let n = if a_side {
            self.size_a.len()
        } else {
            self.size_b.len()
        };
        let mut best: Vec<Option<(u32, u64)>> = vec![None; n];
        let mut entries: Vec<(&(u32, u32), &u64)> = self.shared.iter().collect();
        entries.sort_unstable();
        for (&(a, b), &count) in entries {
            let (me, other) = if a_side { (a, b) } else { (b, a) };
            let slot = &mut best[me as usize];
            if slot.is_none_or(|(o, c)| count > c || (count == c && other < o)) {
                *slot = Some((other, count));
            }
        }
        best
    }

    fn iou(&self, a: u32, b: u32) -> f64 {
        let shared = self.shared.get(&(a, b)).copied().unwrap_or(0) as f64;
        let union = (self.size_a[a as usize] + self.size_b[b as usize]) as f64 - shared;
        if union > 0.0 {
            shared / union
        } else {
            0.0
        }
    }
}

/// Counts matched, merged, split and unmatched particles of one side, given the
/// mutual matches.
fn classify(
    best_here: &[Option<(u32, u64)>],
    best_there: &[Option<(u32, u64)>],
    size_here: &[u64],
    size_there: &[u64],
    matched: &[bool],
) -> MatchCounts {
    // Particles of the other side holding the larger part of each of ours.
    let majority_here: Vec<Option<u32>> = best_here
        .iter()
        .zip(size_here)
        .map(|(b, &s)| b.filter(|(_, c)| 2 * c > s).map(|(o, _)| o))
        .collect();
    let mut holders: HashMap<u32, usize> = HashMap::new();
    for o in majority_here.iter().flatten() {
        *holders.entry(*o).or_default() += 1;
    }
    // Ours that hold the larger part of two or more of theirs.
    let mut held: HashMap<u32, usize> = HashMap::new();
    for (b, &s) in best_there.iter().zip(size_there) {
        if let Some((me, c)) = b {
            if 2 * c > s {
                *held.entry(*me).or_default() += 1;
            }
        }
    }
    let mut counts = MatchCounts::default();
    for (i, m) in majority_here.iter().enumerate() {
        if matched[i] {
            counts.matched += 1;
        } else if held.get(&(i as u32)).is_some_and(|&n| n >= 2) {
            counts.split += 1;
        } else if m.is_some_and(|o| holders[&o] >= 2) {
            counts.merged += 1;
        } else {
            counts.unmatched += 1;
        }
    }
    counts
}

/// Interface triangles of a mesh: faces between tets of different particles
/// (the matrix counts as one), as point triples.
fn interfaces(
    mesh: &TetMesh,
    particles: &Particles,
    faces: &HashMap<[u32; 3], (u32, u32)>,
) -> Vec<[[f64; 3]; 3]> {
    let mut out: Vec<([u32; 3], [[f64; 3]; 3])> = faces
        .iter()
        .filter(|(_, &(a, b))| {
            b != u32::MAX && particles.of_tet[a as usize] != particles.of_tet[b as usize]
        })
        .map(|(f, _)| (*f, f.map(|v| mesh.points[v as usize])))
        .collect();
    out.sort_unstable_by_key(|(f, _)| *f);
    out.into_iter().map(|(_, t)| t).collect()
}

/// Distance from `p` to triangle `t`.
fn distance_to_triangle(p: [f64; 3], t: &[[f64; 3]; 3]) -> f64 {
    norm(sub(p, closest_on_triangle(p, *t).0))
}

/// Triangles bucketed in cubic cells for nearest-triangle queries.
struct TriangleGrid<'a> {
    triangles: &'a [[[f64; 3]; 3]],
    cell: f64,
    buckets: HashMap<[i64; 3], Vec<u32>>,
    lo: [i64; 3],
    hi: [i64; 3],
}

impl<'a> TriangleGrid<'a> {
    fn new(triangles: &'a [[[f64; 3]; 3]], cell: f64) -> Self {
        let mut buckets: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for (i, t) in triangles.iter().enumerate() {
            let mut a = [0i64; 3];
            let mut b = [0i64; 3];
            for k in 0..3 {
                let (mn, mx) = t
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(m, x), p| {
                        (m.min(p[k]), x.max(p[k]))
                    });
                a[k] = (mn / cell).floor() as i64;
                b[k] = (mx / cell).floor() as i64;
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        buckets.entry([x, y, z]).or_default().push(i as u32);
                    }
                }
            }
        }
        TriangleGrid {
            triangles,
            cell,
            buckets,
            lo,
            hi,
        }
    }

    fn distance(&self, p: [f64; 3]) -> f64 {
        let c = p.map(|x| (x / self.cell).floor() as i64);
        let mut best = f64::INFINITY;
        // Cells at Chebyshev distance r hold every triangle nearer than r cells; none
        // is nearer than the occupied box.
        let reach = (0..3)
            .map(|k| (c[k] - self.lo[k]).abs().max((self.hi[k] - c[k]).abs()))
            .max()
            .unwrap_or(0);
        let start = (0..3)
            .map(|k| (self.lo[k] - c[k]).max(c[k] - self.hi[k]).max(0))
            .max()
            .unwrap_or(0);
        for r in start..=reach {
            // Only the shell's cells inside the occupied box.
            let span = |k: usize| (c[k] - r).max(self.lo[k])..=(c[k] + r).min(self.hi[k]);
            for z in span(2) {
                for y in span(1) {
                    for x in span(0) {
                        let shell = (x - c[0]).abs().max((y - c[1]).abs()).max((z - c[2]).abs());
                        if shell != r {
                            continue;
                        }
                        if let Some(list) = self.buckets.get(&[x, y, z]) {
                            for &t in list {
                                best =
                                    best.min(distance_to_triangle(p, &self.triangles[t as usize]));
                            }
                        }
                    }
                }
            }
            if best <= r as f64 * self.cell {
                break;
            }
        }
        best
    }
}

/// Points on each triangle at spacing at most `spacing` (a barycentric lattice),
/// each with its share of the triangle's area.
fn samples(triangles: &[[[f64; 3]; 3]], spacing: f64) -> Vec<([f64; 3], f64)> {
    let mut out = Vec::new();
    for t in triangles {
        let edge = |i: usize, j: usize| {
            let d = sub(t[i], t[j]);
            dot(d, d).sqrt()
        };
        let longest = edge(0, 1).max(edge(1, 2)).max(edge(2, 0));
        let n = ((longest / spacing).ceil() as usize).clamp(1, 64);
        let area = 0.5 * {
            let c = cross(sub(t[1], t[0]), sub(t[2], t[0]));
            dot(c, c).sqrt()
        };
        let count = (n + 1) * (n + 2) / 2;
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let w = 1.0 - u - v;
                let p = [0, 1, 2].map(|k| w * t[0][k] + u * t[1][k] + v * t[2][k]);
                out.push((p, area / count as f64));
            }
        }
    }
    out
}

/// Max and area-weighted mean distance from samples of `from` to `to`.
fn directed(from: &[([f64; 3], f64)], to: &TriangleGrid) -> (f64, f64) {
    if from.is_empty() || to.triangles.is_empty() {
        return (0.0, 0.0);
    }
    let d: Vec<f64> = from.par_iter().map(|(p, _)| to.distance(*p)).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    let weight: f64 = from.iter().map(|s| s.1).sum();
    let mean =
        d.iter().zip(from).map(|(d, s)| d * s.1).sum::<f64>() / weight.max(f64::MIN_POSITIVE);
    (max, mean)
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Whether two boxes share less than half of the smaller one's volume.
fn boxes_differ(a: ([f64; 3], [f64; 3]), b: ([f64; 3], [f64; 3])) -> bool {
    let volume =
        |lo: [f64; 3], hi: [f64; 3]| (0..3).map(|k| (hi[k] - lo[k]).max(0.0)).product::<f64>();
    let shared = volume(
        [0, 1, 2].map(|k| a.0[k].max(b.0[k])),
        [0, 1, 2].map(|k| a.1[k].min(b.1[k])),
    );
    shared < 0.5 * volume(a.0, a.1).min(volume(b.0, b.1))
}

/// Holds mesh `b` against mesh `a` (see the module's description).
pub fn compare(a: &TetMesh, b: &TetMesh, options: &CompareOptions) -> Result<Comparison> {
    if !(options.scale_b > 0.0 && options.scale_b.is_finite())
        || options.offset_b_mm.iter().any(|c| !c.is_finite())
    {
        return Err(Error::parameter(
            format!(
                "B's scale {} and offset {:?} mm are not a positive factor and finite numbers",
                options.scale_b, options.offset_b_mm
            ),
            "give e.g. a scale of 1000 for a mesh in metres",
        ));
    }
    let moved;
    let b = if options.scale_b != 1.0 || options.offset_b_mm != [0.0; 3] {
        let mut m = b.clone();
        for p in &mut m.points {
            *p = [0, 1, 2].map(|k| p[k] * options.scale_b + options.offset_b_mm[k]);
        }
        moved = m;
        &moved
    } else {
        b
    };
    if !(options.min_iou > 0.0 && options.min_iou <= 1.0) {
        return Err(Error::parameter(
            format!(
                "the least IoU for a match, {}, is not in (0, 1]",
                options.min_iou
            ),
            "give e.g. 0.5",
        ));
    }
    let faces_a = face_map(a);
    let faces_b = face_map(b);
    let pa = find_particles(a, options.split, &faces_a);
    let pb = find_particles(b, options.split, &faces_b);

    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in a.points.iter().chain(&b.points) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let longest = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let step = options.grid_step_mm.unwrap_or(longest / 160.0);
    if !(step > 0.0 && step.is_finite()) {
        return Err(Error::parameter(
            format!("grid step {step} mm is not positive"),
            "give a grid step in mm, e.g. 0.25",
        ));
    }
    let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / step).ceil() as usize).max(1));
    let cells = dims.iter().product::<usize>();
    if cells > 1 << 30 {
        return Err(Error::parameter(
            format!("a grid step of {step} mm makes {cells} cells"),
            "give a coarser grid step",
        ));
    }
    let grid = CellGrid {
        min: lo,
        step,
        dims,
    };
    let grid_a = rasterise(&grid, a, &pa);
    let grid_b = rasterise(&grid, b, &pb);
    let overlaps = Overlaps::new(&grid_a, &grid_b, pa.keys.len(), pb.keys.len());
    let (agg_shared, agg_union) =
        grid_a
            .iter()
            .zip(&grid_b)
            .fold((0u64, 0u64), |(s, u), (&x, &y)| {
                (
                    s + u64::from(x >= 2 && y >= 2),
                    u + u64::from(x >= 2 || y >= 2),
                )
            });

    let best_a = overlaps.best(true);
    let best_b = overlaps.best(false);
    let mut matched_a = vec![false; pa.keys.len()];
    let mut matched_b = vec![false; pb.keys.len()];
    let mut pairs = Vec::new();
    for (i, best) in best_a.iter().enumerate() {
        let Some((j, _)) = *best else { continue };
        if best_b[j as usize].map(|(k, _)| k) != Some(i as u32) {
            continue;
        }
        let iou = overlaps.iou(i as u32, j);
        if iou < options.min_iou {
            continue;
        }
        matched_a[i] = true;
        matched_b[j as usize] = true;
        let (va, vb) = (pa.volume[i], pb.volume[j as usize]);
        let d = sub(pb.centroid[j as usize], pa.centroid[i]);
        pairs.push(ParticlePair {
            region_a: pa.keys[i].0,
            piece_a: pa.keys[i].1,
            region_b: pb.keys[j as usize].0,
            piece_b: pb.keys[j as usize].1,
            volume_a_mm3: va,
            volume_b_mm3: vb,
            volume_difference: if va > 0.0 { (vb - va) / va } else { 0.0 },
            centroid_distance_mm: dot(d, d).sqrt(),
            iou,
        });
    }
    let matches_a = classify(
        &best_a,
        &best_b,
        &overlaps.size_a,
        &overlaps.size_b,
        &matched_a,
    );
    let matches_b = classify(
        &best_b,
        &best_a,
        &overlaps.size_b,
        &overlaps.size_a,
        &matched_b,
    );

    let side_a = side(a, &pa);
    let side_b = side(b, &pb);
    let frames_differ = boxes_differ(
        (side_a.bbox_min_mm, side_a.bbox_max_mm),
        (side_b.bbox_min_mm, side_b.bbox_max_mm),
    );
    // Distances between meshes in different frames measure the frames, not the
    // interfaces (and take long): left out.
    let interface = (!frames_differ).then(|| {
        let tri_a = interfaces(a, &pa, &faces_a);
        let tri_b = interfaces(b, &pb, &faces_b);
        // Samples at the grid step: the Hausdorff distance is then exact to ~step / 2.
        let spacing = step;
        let (samples_a, samples_b) = (samples(&tri_a, spacing), samples(&tri_b, spacing));
        let (grid_tri_a, grid_tri_b) = (
            TriangleGrid::new(&tri_a, step * 2.0),
            TriangleGrid::new(&tri_b, step * 2.0),
        );
        let (ab_max, ab_mean) = directed(&samples_a, &grid_tri_b);
        let (ba_max, ba_mean) = directed(&samples_b, &grid_tri_a);
        InterfaceDistance {
            hausdorff_mm: ab_max.max(ba_max),
            mean_mm: 0.5 * (ab_mean + ba_mean),
            a_to_b_max_mm: ab_max,
            b_to_a_max_mm: ba_max,
            a_to_b_mean_mm: ab_mean,
            b_to_a_mean_mm: ba_mean,
            samples_a: samples_a.len(),
            samples_b: samples_b.len(),
        }
    });

    let mut vol: Vec<f64> = pairs.iter().map(|p| p.volume_difference.abs()).collect();
    let mut dist: Vec<f64> = pairs.iter().map(|p| p.centroid_distance_mm).collect();
    let mut ious: Vec<f64> = pairs.iter().map(|p| p.iou).collect();
    Ok(Comparison {
        matched_fraction: if pa.keys.is_empty() {
            1.0
        } else {
            matches_a.matched as f64 / pa.keys.len() as f64
        },
        aggregate_fraction_a: side_a.aggregate_fraction,
        aggregate_fraction_b: side_b.aggregate_fraction,
        interface_hausdorff_mm: interface.as_ref().map(|i| i.hausdorff_mm),
        interface_mean_mm: interface.as_ref().map(|i| i.mean_mm),
        total_volume_difference: (side_b.volume_mm3 - side_a.volume_mm3) / side_a.volume_mm3,
        max_abs_volume_difference: vol.iter().copied().fold(0.0, f64::max),
        median_abs_volume_difference: median(&mut vol),
        max_centroid_distance_mm: dist.iter().copied().fold(0.0, f64::max),
        median_centroid_distance_mm: median(&mut dist),
        min_iou: ious
            .iter()
            .copied()
            .fold(if ious.is_empty() { 0.0 } else { 1.0 }, f64::min),
        median_iou: median(&mut ious),
        aggregate_iou: if agg_union > 0 {
            agg_shared as f64 / agg_union as f64
        } else {
            1.0
        },
        grid_step_mm: step,
        frames_differ,
        a: side_a,
        b: side_b,
        matches_a,
        matches_b,
        interface,
        pairs,
        dihedral_bins_deg: DIHEDRAL_BINS.to_vec(),
    })
}
