//! Synthetic concrete scans with ground truth, for the demo, tests and benchmarks.
//!
//! A mortar cylinder (axis z) in air holds rough, randomly oriented ellipsoidal
//! aggregates with a Fuller-like grading, packed without overlap; some are cut by the
//! lateral surface and by the top and bottom faces, a few pairs nearly touch (0-1
//! voxel gap), sand grains lie below the sieve size and small pores sit in the mortar.
//! The grey scan has partial-volume edges, blur, noise and mild radial cupping.

mod rng;

use std::path::Path;

use ndarray::{Array3, Zip};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::imageops::gaussian_blur;
use crate::model::{Grid, LabelVolume, Volume, MATRIX_LABEL};
use rng::{normal_at, Rng};

/// Phantom parameters.
#[derive(Debug, Clone)]
pub struct PhantomOptions {
    /// Edge of the cubic volume in voxels.
    pub size: usize,
    pub seed: u64,
    /// X-ray contrast (aggregates brighter than mortar) instead of neutron contrast.
    pub xray: bool,
    /// Voxel edge in mm; default 48 / size, which makes a sample about 40 mm across.
    pub voxel_size: Option<f64>,
    /// Air above and below the sample (default); else the sample fills the height.
    pub air_caps: bool,
    /// Thickness in voxels of a homogeneous container tube around the sample,
    /// touching it and running the whole height (default 0: none).
    pub container_wall_vox: f64,
}

impl Default for PhantomOptions {
    fn default() -> Self {
        PhantomOptions {
            size: 128,
            seed: 1,
            xray: false,
            voxel_size: None,
            air_caps: true,
            container_wall_vox: 0.0,
        }
    }
}

/// Grey value of the container wall (both contrasts): between the phases.
const I_WALL: f64 = 0.6;

/// Recommended sieve radius for phantoms: aggregates are larger, sand smaller.
pub const SIEVE_RADIUS_MM: f64 = 1.5;

/// A generated phantom.
pub struct Phantom {
    pub scan: Volume<u16>,
    pub labels: LabelVolume,
    pub truth: Truth,
}

/// Ground truth written to `truth.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Truth {
    pub seed: u64,
    pub shape: [usize; 3],
    pub voxel_size_mm: f64,
    pub contrast: &'static str,
    pub cylinder: TruthCylinder,
    pub sieve_radius_mm: f64,
    pub volume_fractions: VolumeFractions,
    pub aggregates: Vec<TruthGrain>,
    pub near_touching_pairs: Vec<TouchingPair>,
    pub pores: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct TruthCylinder {
    pub centre_mm: [f64; 2],
    pub radius_mm: f64,
    pub z_min_mm: f64,
    pub z_max_mm: f64,
}

/// Fractions of the sample volume (voxels inside the cylinder).
#[derive(Debug, Clone, Serialize)]
pub struct VolumeFractions {
    pub aggregates: f64,
    pub aggregates_above_sieve: f64,
    pub sand: f64,
    pub pores: f64,
    pub mortar: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct TruthGrain {
    pub label: u32,
    pub sand: bool,
    pub above_sieve: bool,
    pub volume_voxels: u64,
    pub volume_mm3: f64,
    pub equivalent_radius_mm: f64,
    pub centroid_mm: [f64; 3],
    pub semi_axes_mm: [f64; 3],
    pub cut_lateral: bool,
    pub cut_top: bool,
    pub cut_bottom: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct TouchingPair {
    pub a: u32,
    pub b: u32,
    pub gap_voxels: u32,
}

#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Aggregate,
    Sand,
    Pore,
}

/// A rough ellipsoid in index space `(z, y, x)`, sizes in voxels.
#[derive(Clone)]
struct Grain {
    kind: Kind,
    centre: [f64; 3],
    /// Rows are the local axes.
    rot: [[f64; 3]; 3],
    axes: [f64; 3],
    rough: Vec<([f64; 3], f64, f64)>,
}

impl Grain {
    /// Approximate signed distance in voxels, positive inside.
    fn signed(&self, p: [f64; 3]) -> f64 {
        let d = [
            p[0] - self.centre[0],
            p[1] - self.centre[1],
            p[2] - self.centre[2],
        ];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if len < 1e-9 {
            return self.axes[2];
        }
        let mut q2 = 0.0;
        for k in 0..3 {
            let l = self.rot[k][0] * d[0] + self.rot[k][1] * d[1] + self.rot[k][2] * d[2];
            q2 += (l / self.axes[k]).powi(2);
        }
        let q = q2.sqrt();
        let u = [d[0] / len, d[1] / len, d[2] / len];
        let rough: f64 = 1.0
            + self
                .rough
                .iter()
                .map(|(f, phase, amp)| {
                    amp * (f[0] * u[0] + f[1] * u[1] + f[2] * u[2] + phase).sin()
                })
                .sum::<f64>();
        (rough - q) * len / q
    }

    fn bound(&self) -> f64 {
        self.axes[0] * (1.0 + self.rough.iter().map(|r| r.2).sum::<f64>()) + 1.0
    }

    /// Index bounds of voxels within `margin` of the grain, clipped to the grid.
    fn bbox(&self, margin: f64, n: usize) -> [std::ops::Range<usize>; 3] {
        let b = self.bound() + margin;
        [0, 1, 2].map(|k| {
            let lo = (self.centre[k] - b).floor().max(0.0) as usize;
            let hi = ((self.centre[k] + b).ceil() + 1.0).clamp(0.0, n as f64) as usize;
            lo.min(hi)..hi
        })
    }
}

/// The sample cylinder in index space.
#[derive(Clone, Copy)]
struct Sample {
    cy: f64,
    cx: f64,
    r: f64,
    z0: f64,
    z1: f64,
}

impl Sample {
    fn contains(&self, p: [f64; 3]) -> bool {
        let (dy, dx) = (p[1] - self.cy, p[2] - self.cx);
        dy * dy + dx * dx <= self.r * self.r && p[0] >= self.z0 && p[0] <= self.z1
    }

    /// Partial-volume fraction of a tube of `thickness` voxels around the sample,
    /// the whole height of the volume.
    fn wall_fraction(&self, p: [f64; 3], thickness: f64) -> f64 {
        if thickness <= 0.0 {
            return 0.0;
        }
        let r = ((p[1] - self.cy).powi(2) + (p[2] - self.cx).powi(2)).sqrt();
        let f = |s: f64| (s + 0.5).clamp(0.0, 1.0);
        f(r - self.r) * f(self.r + thickness - r)
    }

    /// Partial-volume fraction of the voxel centred at `p`.
    fn fraction(&self, p: [f64; 3]) -> f64 {
        let r = ((p[1] - self.cy).powi(2) + (p[2] - self.cx).powi(2)).sqrt();
        let f = |s: f64| (s + 0.5).clamp(0.0, 1.0);
        f(self.r - r) * f(p[0] - self.z0) * f(self.z1 - p[0])
    }
}

fn random_rotation(rng: &mut Rng) -> [[f64; 3]; 3] {
    // Shoemake's uniform random unit quaternion.
    let (u1, u2, u3) = (
        rng.unit(),
        rng.unit() * std::f64::consts::TAU,
        rng.unit() * std::f64::consts::TAU,
    );
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) = (a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos());
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn make_grain(rng: &mut Rng, kind: Kind, diameter_vox: f64) -> Grain {
    let (r1, r2, amp) = match kind {
        Kind::Pore => (1.0, 1.0, 0.0),
        _ => {
            let r1 = rng.range(0.7, 0.95);
            (r1, rng.range(0.55, 0.85).min(r1), rng.range(0.015, 0.035))
        }
    };
    let a = 0.5 * diameter_vox / (r1 * r2).cbrt();
    let rough = (0..if amp > 0.0 { 3 } else { 0 })
        .map(|_| {
            let d = rng.direction();
            let k = rng.range(2.0, 4.0);
            (
                [d[0] * k, d[1] * k, d[2] * k],
                rng.range(0.0, std::f64::consts::TAU),
                amp,
            )
        })
        .collect();
    Grain {
        kind,
        centre: [0.0; 3],
        rot: random_rotation(rng),
        axes: [a, a * r1, a * r2],
        rough,
    }
}

struct Packer {
    n: usize,
    owner: Array3<u32>,
    grains: Vec<Grain>,
}

impl Packer {
    /// Whether `g` keeps `gap` voxels from every placed grain.
    fn fits(&self, g: &Grain, gap: f64) -> bool {
        self.fits_beside(g, gap, 0)
    }

    /// Like `fits`, but grain `partner` (id, 0 for none) may be touched, not overlapped.
    fn fits_beside(&self, g: &Grain, gap: f64, partner: u32) -> bool {
        let [rz, ry, rx] = g.bbox(gap, self.n);
        for z in rz {
            for y in ry.clone() {
                for x in rx.clone() {
                    let owner = self.owner[[z, y, x]];
                    if owner == 0 {
                        continue;
                    }
                    let allowed = if owner == partner { 0.0 } else { gap };
                    if g.signed([z as f64, y as f64, x as f64]) > -allowed - 1e-9 {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Whether `g` overlaps grain `id`.
    fn overlaps(&self, g: &Grain, id: u32) -> bool {
        let [rz, ry, rx] = g.bbox(0.0, self.n);
        for z in rz {
            for y in ry.clone() {
                for x in rx.clone() {
                    if self.owner[[z, y, x]] == id && g.signed([z as f64, y as f64, x as f64]) > 0.0
                    {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Fraction of the grain's voxels inside the sample.
    fn inside_fraction(&self, g: &Grain, sample: &Sample) -> f64 {
        let [rz, ry, rx] = g.bbox(0.0, self.n);
        let (mut total, mut inside) = (0usize, 0usize);
        for z in rz {
            for y in ry.clone() {
                for x in rx.clone() {
                    let p = [z as f64, y as f64, x as f64];
                    if g.signed(p) > 0.0 {
                        total += 1;
                        inside += usize::from(sample.contains(p));
                    }
                }
            }
        }
        if total == 0 {
            0.0
        } else {
            inside as f64 / total as f64
        }
    }

    fn place(&mut self, g: Grain) -> u32 {
        let id = self.grains.len() as u32 + 1;
        let [rz, ry, rx] = g.bbox(0.0, self.n);
        for z in rz {
            for y in ry.clone() {
                for x in rx.clone() {
                    if g.signed([z as f64, y as f64, x as f64]) > 0.0 {
                        self.owner[[z, y, x]] = id;
                    }
                }
            }
        }
        self.grains.push(g);
        id
    }
}

/// Diameters (voxels) following a Fuller curve P(d) = sqrt(d / d_max) by volume
/// between `d_lo` and `d_hi`, filling `target_volume` voxels, largest first.
fn fuller_diameters(
    rng: &mut Rng,
    d_lo: f64,
    d_hi: f64,
    d_max: f64,
    target_volume: f64,
) -> Vec<f64> {
    let classes = 6;
    let p = |d: f64| (d / d_max).sqrt();
    let edges: Vec<f64> = (0..=classes)
        .map(|i| d_lo * (d_hi / d_lo).powf(i as f64 / classes as f64))
        .collect();
    let mut out = Vec::new();
    for i in (0..classes).rev() {
        let share = (p(edges[i + 1]) - p(edges[i])) / (p(d_hi) - p(d_lo));
        let mut volume = 0.0;
        while volume < share * target_volume {
            let d = rng.range(edges[i], edges[i + 1]);
            volume += std::f64::consts::PI / 6.0 * d * d * d;
            out.push(d);
        }
    }
    out.sort_by(|a, b| b.total_cmp(a));
    out
}

/// Slides `g` towards grain `target` along random directions until the next quarter
/// voxel step would overlap it, and places it there if it clears all other grains.
fn place_touching(
    packer: &mut Packer,
    rng: &mut Rng,
    sample: &Sample,
    target: u32,
    mut g: Grain,
) -> Option<u32> {
    let base = packer.grains[target as usize - 1].centre;
    let start = packer.grains[target as usize - 1].bound() + g.bound() + 1.0;
    for _ in 0..24 {
        let dir = rng.direction();
        let at = |d: f64| {
            [
                base[0] + dir[0] * d,
                base[1] + dir[1] * d,
                base[2] + dir[2] * d,
            ]
        };
        let mut dist = start;
        loop {
            g.centre = at(dist - 0.25);
            if dist <= 0.25 || packer.overlaps(&g, target) {
                break;
            }
            dist -= 0.25;
        }
        g.centre = at(dist);
        if sample.contains(g.centre)
            && packer.inside_fraction(&g, sample) > 0.9
            && packer.fits_beside(&g, 2.0, target)
        {
            return Some(packer.place(g));
        }
    }
    None
}

/// Generates a phantom. Deterministic per options.
pub fn generate(options: &PhantomOptions) -> Result<Phantom> {
    let n = options.size;
    if !(24..=1024).contains(&n) {
        return Err(Error::parameter(
            format!("phantom size {n} is outside 24..1024"),
            "use --size between 24 and 1024 (e.g. 128)",
        ));
    }
    let room = (0.07 * n as f64).floor();
    if !(0.0..=room).contains(&options.container_wall_vox) {
        return Err(Error::parameter(
            format!(
                "container wall {} voxels does not fit around the sample ({room} voxels of room)",
                options.container_wall_vox
            ),
            format!("give --container-wall between 0 and {room}"),
        ));
    }
    let vs = options.voxel_size.unwrap_or(48.0 / n as f64);
    if !(vs > 0.0 && vs.is_finite()) {
        return Err(Error::parameter(
            format!("voxel size {vs} mm is not positive"),
            "give --voxel-size in mm, e.g. 0.2",
        ));
    }
    let nf = n as f64;
    let mid = (nf - 1.0) / 2.0;
    let sample = Sample {
        cy: mid + 0.37,
        cx: mid - 0.21,
        r: 0.42 * nf,
        z0: if options.air_caps {
            (0.06 * nf).round() + 0.3
        } else {
            -0.5
        },
        z1: if options.air_caps {
            nf - 1.0 - (0.06 * nf).round() - 0.3
        } else {
            nf - 0.5
        },
    };
    let mut rng = Rng::new(options.seed);
    let mut packer = Packer {
        n,
        owner: Array3::zeros((n, n, n)),
        grains: Vec::new(),
    };
    let sample_volume = std::f64::consts::PI * sample.r * sample.r * (sample.z1 - sample.z0);
    let mm = |d_mm: f64| d_mm / vs;
    let sample_diameter_mm = 2.0 * sample.r * vs;
    let d_max = mm(12.0f64.min(0.3 * sample_diameter_mm));
    let d_agg_lo = mm(3.6).min(0.6 * d_max);

    // Aggregates, largest first, by random sequential addition. Early on, while there
    // is room, three of them get a partner placed 0-1 voxel away.
    let mut pairs_grains = Vec::new();
    for d in fuller_diameters(&mut rng, d_agg_lo, d_max, d_max, 0.40 * sample_volume) {
        let mut g = make_grain(&mut rng, Kind::Aggregate, d);
        for _ in 0..300 {
            let r = (sample.r + 0.2 * g.axes[0]) * rng.unit().sqrt();
            let t = rng.range(0.0, std::f64::consts::TAU);
            g.centre = [
                rng.range(sample.z0 - 0.3 * g.axes[0], sample.z1 + 0.3 * g.axes[0]),
                sample.cy + r * t.sin(),
                sample.cx + r * t.cos(),
            ];
            if packer.inside_fraction(&g, &sample) >= 0.4 && packer.fits(&g, 2.0) {
                let id = packer.place(g.clone());
                if pairs_grains.len() < 3 && id >= 4 && sample.contains(g.centre) {
                    let partner = make_grain(&mut rng, Kind::Aggregate, 1.3 * d_agg_lo);
                    if let Some(pid) = place_touching(&mut packer, &mut rng, &sample, id, partner) {
                        pairs_grains.push((id, pid));
                    }
                }
                break;
            }
        }
    }
    // Sand below the sieve size.
    let d_sand_hi = mm(2.6).min(0.8 * d_agg_lo);
    let d_sand_lo = mm(1.0).min(0.5 * d_sand_hi).max(1.0);
    for d in fuller_diameters(
        &mut rng,
        d_sand_lo,
        d_sand_hi.max(d_sand_lo * 1.2),
        d_max,
        0.04 * sample_volume,
    ) {
        let mut g = make_grain(&mut rng, Kind::Sand, d);
        for _ in 0..100 {
            let r = sample.r * rng.unit().sqrt();
            let t = rng.range(0.0, std::f64::consts::TAU);
            g.centre = [
                rng.range(sample.z0, sample.z1),
                sample.cy + r * t.sin(),
                sample.cx + r * t.cos(),
            ];
            if packer.fits(&g, 1.0) && packer.inside_fraction(&g, &sample) > 0.0 {
                packer.place(g.clone());
                break;
            }
        }
    }
    // Small pores in the mortar.
    let mut pores = 0;
    for _ in 0..12 {
        let d = rng.range(2.0, 5.0).min(0.05 * nf).max(1.5);
        let mut g = make_grain(&mut rng, Kind::Pore, d);
        for _ in 0..100 {
            let r = (sample.r - g.axes[0] - 1.0).max(0.0) * rng.unit().sqrt();
            let t = rng.range(0.0, std::f64::consts::TAU);
            g.centre = [
                rng.range(sample.z0 + g.axes[0] + 1.0, sample.z1 - g.axes[0] - 1.0),
                sample.cy + r * t.sin(),
                sample.cx + r * t.cos(),
            ];
            if packer.fits(&g, 1.0) {
                packer.place(g.clone());
                pores += 1;
                break;
            }
        }
    }
    render(options, vs, sample, packer, pairs_grains, pores)
}

fn render(
    options: &PhantomOptions,
    vs: f64,
    sample: Sample,
    packer: Packer,
    pairs: Vec<(u32, u32)>,
    pores: usize,
) -> Result<Phantom> {
    let n = options.size;
    let grid = Grid::new([n, n, n], [vs; 3]);
    let mut solid = Array3::<f32>::zeros((n, n, n));
    let mut pore = Array3::<f32>::zeros((n, n, n));
    let mut raw_labels = Array3::<u32>::zeros((n, n, n));
    // Per grain: cut flags (lateral, top, bottom).
    let mut cut = vec![[false; 3]; packer.grains.len() + 1];
    for (i, g) in packer.grains.iter().enumerate() {
        let id = i as u32 + 1;
        let target = if g.kind == Kind::Pore {
            &mut pore
        } else {
            &mut solid
        };
        let [rz, ry, rx] = g.bbox(1.0, n);
        for z in rz {
            for y in ry.clone() {
                for x in rx.clone() {
                    let p = [z as f64, y as f64, x as f64];
                    let s = g.signed(p);
                    let f = (s + 0.5).clamp(0.0, 1.0) as f32;
                    if f > target[[z, y, x]] {
                        target[[z, y, x]] = f;
                    }
                    if s > 0.0 && g.kind != Kind::Pore {
                        if sample.contains(p) {
                            raw_labels[[z, y, x]] = id;
                        } else {
                            let r2 = (p[1] - sample.cy).powi(2) + (p[2] - sample.cx).powi(2);
                            cut[id as usize][0] |= r2 > sample.r * sample.r;
                            cut[id as usize][1] |= p[0] > sample.z1;
                            cut[id as usize][2] |= p[0] < sample.z0;
                        }
                    }
                }
            }
        }
    }
    let (i_air, i_agg, i_mortar) = if options.xray {
        (0.05, 0.80, 0.50)
    } else {
        (0.05, 0.40, 0.75)
    };
    let mut grey = Array3::<f32>::zeros((n, n, n));
    Zip::indexed(&mut grey)
        .and(&solid)
        .and(&pore)
        .par_for_each(|(z, y, x), v, &fa, &fp| {
            let p = [z as f64, y as f64, x as f64];
            let fs = sample.fraction(p);
            let (fa, fp) = (f64::from(fa), f64::from(fp));
            let inside = fa * i_agg + fp * i_air + (1.0 - fa - fp).max(0.0) * i_mortar;
            let r2 =
                ((p[1] - sample.cy).powi(2) + (p[2] - sample.cx).powi(2)) / (sample.r * sample.r);
            let cupping = 1.0 - 0.06 * (1.0 - r2.min(1.0));
            let fw = sample
                .wall_fraction(p, options.container_wall_vox)
                .min(1.0 - fs);
            *v = (fs * inside * cupping + fw * I_WALL + (1.0 - fs - fw) * i_air) as f32;
        });
    let mut grey = gaussian_blur(&grey, [0.8; 3]);
    let seed = options.seed;
    let mut scan = Array3::<u16>::zeros((n, n, n));
    Zip::indexed(&mut scan)
        .and(&mut grey)
        .par_for_each(|(z, y, x), out, v| {
            let index = ((z * n + y) * n + x) as u64;
            let noisy = f64::from(*v) + 0.025 * normal_at(seed, index);
            *out = (noisy * 50_000.0 + 1000.0).round().clamp(0.0, 65535.0) as u16;
        });

    // Sample voxels are matrix unless a grain owns them; then renumber grains.
    Zip::indexed(&mut raw_labels).par_for_each(|(z, y, x), l| {
        if *l == 0 && sample.contains([z as f64, y as f64, x as f64]) {
            *l = u32::MAX; // matrix, before renumbering
        }
    });
    let mut counts = vec![(0u64, usize::MAX); packer.grains.len() + 1];
    for (i, &l) in raw_labels.iter().enumerate() {
        if l != 0 && l != u32::MAX {
            let c = &mut counts[l as usize];
            c.0 += 1;
            c.1 = c.1.min(i);
        }
    }
    let mut order: Vec<u32> = (1..counts.len() as u32)
        .filter(|&id| counts[id as usize].0 > 0)
        .collect();
    order.sort_by(|&a, &b| {
        counts[b as usize]
            .0
            .cmp(&counts[a as usize].0)
            .then(counts[a as usize].1.cmp(&counts[b as usize].1))
    });
    let mut map = vec![0u32; counts.len()];
    for (rank, &id) in order.iter().enumerate() {
        map[id as usize] = rank as u32 + 2;
    }
    raw_labels.par_mapv_inplace(|l| match l {
        0 => 0,
        u32::MAX => MATRIX_LABEL,
        id => map[id as usize],
    });
    let labels = LabelVolume::new(grid, raw_labels);
    let truth = make_truth(
        options, vs, sample, &packer, &labels, &order, &cut, &pairs, &map, pores,
    );
    Ok(Phantom {
        scan: Volume::new(grid, scan),
        labels,
        truth,
    })
}

#[allow(clippy::too_many_arguments)]
fn make_truth(
    options: &PhantomOptions,
    vs: f64,
    sample: Sample,
    packer: &Packer,
    labels: &LabelVolume,
    order: &[u32],
    cut: &[[bool; 3]],
    pairs: &[(u32, u32)],
    map: &[u32],
    pores: usize,
) -> Truth {
    let measures = crate::labelling::measure_labels(labels);
    let sample_voxels = labels.data.iter().filter(|&&l| l != 0).count() as f64;
    let mut aggregates = Vec::new();
    let (mut agg, mut above, mut sand) = (0u64, 0u64, 0u64);
    for (m, &id) in measures.iter().zip(order) {
        let g = &packer.grains[id as usize - 1];
        let is_sand = g.kind == Kind::Sand;
        let above_sieve = m.equivalent_radius_mm >= SIEVE_RADIUS_MM;
        agg += m.voxels;
        if above_sieve {
            above += m.voxels;
        }
        if is_sand {
            sand += m.voxels;
        }
        let c = cut[id as usize];
        aggregates.push(TruthGrain {
            label: m.label,
            sand: is_sand,
            above_sieve,
            volume_voxels: m.voxels,
            volume_mm3: m.volume_mm3,
            equivalent_radius_mm: m.equivalent_radius_mm,
            centroid_mm: m.centroid_mm,
            semi_axes_mm: g.axes.map(|a| a * vs),
            cut_lateral: c[0],
            cut_top: c[1],
            cut_bottom: c[2],
        });
    }
    let pore_voxels: usize = labels
        .data
        .indexed_iter()
        .filter(|(_, &l)| l == MATRIX_LABEL)
        .filter(|((z, y, x), _)| {
            packer.owner[[*z, *y, *x]] != 0
                && packer.grains[packer.owner[[*z, *y, *x]] as usize - 1].kind == Kind::Pore
        })
        .count();
    let near_touching_pairs = pairs
        .iter()
        .filter(|(a, b)| map[*a as usize] != 0 && map[*b as usize] != 0)
        .map(|&(a, b)| TouchingPair {
            a: map[a as usize],
            b: map[b as usize],
            gap_voxels: gap_between(labels, map[a as usize], map[b as usize]),
        })
        .collect();
    let f = |v: f64| v / sample_voxels;
    Truth {
        seed: options.seed,
        shape: labels.grid.shape,
        voxel_size_mm: vs,
        contrast: if options.xray { "x-ray" } else { "neutron" },
        cylinder: TruthCylinder {
            centre_mm: [sample.cx * vs, sample.cy * vs],
            radius_mm: sample.r * vs,
            z_min_mm: sample.z0.max(-0.5) * vs,
            z_max_mm: sample.z1 * vs,
        },
        sieve_radius_mm: SIEVE_RADIUS_MM,
        volume_fractions: VolumeFractions {
            aggregates: f(agg as f64),
            aggregates_above_sieve: f(above as f64),
            sand: f(sand as f64),
            pores: f(pore_voxels as f64),
            mortar: 1.0 - f(agg as f64),
        },
        aggregates,
        near_touching_pairs,
        pores,
    }
}

/// Voxels of matrix between two labels: 0 if 26-adjacent, 1 if within two voxels, else 2+.
fn gap_between(labels: &LabelVolume, a: u32, b: u32) -> u32 {
    let (nz, ny, nx) = labels.data.dim();
    let mut best = 2u32;
    for ((z, y, x), &l) in labels.data.indexed_iter() {
        if l != a {
            continue;
        }
        for r in 1..=2i64 {
            if r as u32 > best {
                break;
            }
            let hit = (-r..=r).any(|dz| {
                (-r..=r).any(|dy| {
                    (-r..=r).any(|dx| {
                        let (qz, qy, qx) = (z as i64 + dz, y as i64 + dy, x as i64 + dx);
                        qz >= 0
                            && qy >= 0
                            && qx >= 0
                            && (qz as usize) < nz
                            && (qy as usize) < ny
                            && (qx as usize) < nx
                            && labels.data[[qz as usize, qy as usize, qx as usize]] == b
                    })
                })
            });
            if hit {
                best = best.min(r as u32 - 1);
            }
        }
    }
    best
}

/// Writes `scan.tif`, `truth_labels.tif` and `truth.json` into `dir`.
pub fn write(phantom: &Phantom, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::output(dir, e))?;
    let spacing = phantom.scan.grid.spacing;
    crate::io::write_tiff_stack(&dir.join("scan.tif"), &phantom.scan.data, spacing)?;
    let max_label = phantom.labels.data.iter().copied().max().unwrap_or(0);
    if max_label <= u32::from(u16::MAX) {
        crate::io::write_tiff_stack(
            &dir.join("truth_labels.tif"),
            &phantom.labels.data.mapv(|l| l as u16),
            spacing,
        )?;
    } else {
        crate::io::write_tiff_stack(&dir.join("truth_labels.tif"), &phantom.labels.data, spacing)?;
    }
    let json = serde_json::to_vec_pretty(&phantom.truth).expect("truth serialises");
    crate::io::write_atomic(&dir.join("truth.json"), |w| {
        std::io::Write::write_all(w, &json)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grain_signed_distance_is_positive_at_centre_and_negative_far_away() {
        let mut rng = Rng::new(3);
        let mut g = make_grain(&mut rng, Kind::Aggregate, 10.0);
        g.centre = [20.0, 20.0, 20.0];
        assert!(g.signed([20.0, 20.0, 20.0]) > 0.0);
        assert!(g.signed([20.0, 20.0, 40.0]) < 0.0);
    }
}
