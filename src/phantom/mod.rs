//! Synthetic concrete scans with ground truth, for the demo, tests and benchmarks.
//!
//! A mortar cylinder (axis z) in air holds rough, randomly oriented ellipsoidal
//! aggregates with a Fuller-like grading, packed without overlap; some are cut by the
//! lateral surface and by the top and bottom faces, a few pairs nearly touch (0-1
//! voxel gap), sand grains lie below the sieve size and small pores sit in the mortar.
//! The grey scan has partial-volume edges, blur, noise and mild radial cupping.

mod grain;
mod packing;
mod render;
mod rng;
mod truth;

use ndarray::Array3;

use crate::error::{Error, Result};
use crate::model::{LabelVolume, Volume};
use grain::{make_grain, Kind};
use packing::{fuller_diameters, place_touching, Packer};
use rng::Rng;
pub use truth::{TouchingPair, Truth, TruthGrain, TruthPore, VolumeFractions};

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
    /// running the whole height (default 0: none).
    pub container_wall_vox: f64,
    /// Air between the sample and the container tube, in voxels (default 0: touching).
    pub container_gap_vox: f64,
    /// Grey level of the container as a multiple of the mortar's (1.25: a bright
    /// plastic mould in neutron images); None: between air and the phases (0.6 of
    /// the full scale, the same for both contrasts).
    pub container_grey: Option<f64>,
    /// Aggregate/mortar contrast as a fraction of the mortar-air step (0.1: an
    /// aggregate 10 % of that step brighter, or darker, than the mortar). None: the
    /// phantom's usual levels (0.5 for neutrons, 0.67 for x-rays).
    pub aggregate_contrast: Option<f64>,
    /// Noise standard deviation as a fraction of the mortar-air step. None: 0.025 of
    /// the full scale (3.6 % of the step for neutrons, 5.6 % for x-rays).
    pub noise: Option<f64>,
    /// Correlation length of the noise in voxels (sigma of the Gaussian that colours
    /// it; default 0: white). Reconstructed scans have noise correlated over 1-2 voxels.
    pub noise_correlation_vox: f64,
    /// Dark pores placed in the mortar (default 12).
    pub pore_count: usize,
    /// Range of the pores' diameters in voxels. None: the usual small pores, 2 to 5
    /// voxels and at most 5 % of the volume's edge.
    pub pore_diameter_vox: Option<[f64; 2]>,
    /// How the scan is formed from the sample: blur, partial volume, texture,
    /// cupping and rings (the defaults are the phantom's usual scan).
    pub formation: ImageFormation,
    /// A granular packing instead of concrete: touching grains in air, filling the
    /// whole field of view (a box; no air caps, container, sand or pores), the
    /// grains brighter than the air in either contrast.
    pub granular: bool,
}

/// The imaging model that turns the phantom's phases into grey values. Imaging
/// methods are tested on scans formed otherwise than the ones they were tuned on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageFormation {
    /// Sigma in voxels of the Gaussian point-spread function (default 0.8).
    pub blur_vox: f64,
    /// Partial volume from k^3 sub-samples per voxel at boundaries (2 or more); 0,
    /// the default: the linear ramp of the signed distance across one voxel.
    pub supersample: usize,
    /// Grey texture inside every phase: a smooth random field (correlated over two
    /// voxels) of this deviation, as a fraction of the mortar-air step (default 0).
    pub texture: f64,
    /// Cupping: the level at the sample's axis is this fraction below its level at
    /// the surface (default 0.06).
    pub cupping: f64,
    /// Ring artefacts: concentric rings about the sample's axis, a random offset per
    /// voxel of radius of this deviation, as a fraction of the mortar-air step
    /// (default 0).
    pub rings: f64,
}

impl Default for ImageFormation {
    fn default() -> Self {
        ImageFormation {
            blur_vox: 0.8,
            supersample: 0,
            texture: 0.0,
            cupping: 0.06,
            rings: 0.0,
        }
    }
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
            container_gap_vox: 0.0,
            container_grey: None,
            aggregate_contrast: None,
            noise: None,
            noise_correlation_vox: 0.0,
            pore_count: 12,
            pore_diameter_vox: None,
            formation: ImageFormation::default(),
            granular: false,
        }
    }
}

/// Grey value of the container wall (both contrasts) unless given: between the phases.
const I_WALL: f64 = 0.6;

/// Recommended sieve radius for phantoms: aggregates are larger, sand smaller.
pub const SIEVE_RADIUS_MM: f64 = 1.5;

/// A generated phantom.
pub struct Phantom {
    pub scan: Volume<u16>,
    pub labels: LabelVolume,
    pub truth: Truth,
}

/// The sample cylinder in index space; or, filling the view, the whole volume
/// (the cylinder is then the inscribed one, for the truth's description).
#[derive(Clone, Copy)]
struct Sample {
    cy: f64,
    cx: f64,
    r: f64,
    z0: f64,
    z1: f64,
    fills_view: bool,
}

impl Sample {
    pub(super) fn contains(&self, p: [f64; 3]) -> bool {
        let (dy, dx) = (p[1] - self.cy, p[2] - self.cx);
        (self.fills_view || dy * dy + dx * dx <= self.r * self.r)
            && p[0] >= self.z0
            && p[0] <= self.z1
    }

    /// Partial-volume fraction of a tube of `thickness` voxels around the sample,
    /// `gap` voxels away from it, the whole height of the volume.
    pub(super) fn wall_fraction(&self, p: [f64; 3], thickness: f64, gap: f64) -> f64 {
        if thickness <= 0.0 {
            return 0.0;
        }
        let r = ((p[1] - self.cy).powi(2) + (p[2] - self.cx).powi(2)).sqrt();
        let f = |s: f64| (s + 0.5).clamp(0.0, 1.0);
        let inner = self.r + gap;
        f(r - inner) * f(inner + thickness - r)
    }

    /// Partial-volume fraction of the voxel centred at `p`.
    pub(super) fn fraction(&self, p: [f64; 3]) -> f64 {
        let r = ((p[1] - self.cy).powi(2) + (p[2] - self.cx).powi(2)).sqrt();
        let f = |s: f64| (s + 0.5).clamp(0.0, 1.0);
        let lateral = if self.fills_view { 1.0 } else { f(self.r - r) };
        lateral * f(p[0] - self.z0) * f(self.z1 - p[0])
    }
}

/// The options' own checks, before any work; the voxel size in mm.
fn validate(options: &PhantomOptions) -> Result<f64> {
    let n = options.size;
    if !(24..=1024).contains(&n) {
        return Err(Error::parameter(
            format!("phantom size {n} is outside 24..1024"),
            "give `size` between 24 and 1024 (e.g. 128)",
        ));
    }
    let room = (0.07 * n as f64).floor();
    let (wall, gap) = (options.container_wall_vox, options.container_gap_vox);
    if options.granular && (wall > 0.0 || options.air_caps) {
        return Err(Error::parameter(
            "a granular packing fills the field of view: it has no container or air caps",
            "give `granular` with `air_caps = false` and no container wall",
        ));
    }
    if !(wall >= 0.0 && gap >= 0.0 && wall + gap <= room) {
        return Err(Error::parameter(
            format!(
                "container wall {wall} voxels with a gap of {gap} does not fit around the \
                 sample ({room} voxels of room)"
            ),
            format!("give `container_wall_vox` and `container_gap_vox` of 0 or more, together at most {room}"),
        ));
    }
    let positive_or_none = |v: Option<f64>| v.is_none_or(|v| v > 0.0 && v.is_finite());
    let valid = positive_or_none(options.aggregate_contrast)
        && positive_or_none(options.noise)
        && positive_or_none(options.container_grey)
        && (0.0..=8.0).contains(&options.noise_correlation_vox);
    if !valid {
        return Err(Error::parameter(
            "a phantom contrast, noise or container grey level is not positive, or the \
             noise correlation is outside 0..8 voxels",
            "give `aggregate_contrast`, `noise` and `container_grey` above 0 (e.g. 0.1, \
             0.02, 1.25) and `noise_correlation_vox` between 0 and 8",
        ));
    }
    let f = &options.formation;
    let formation_valid = (0.0..=4.0).contains(&f.blur_vox)
        && (f.supersample == 0 || (2..=8).contains(&f.supersample))
        && (0.0..=1.0).contains(&f.texture)
        && (-0.5..=0.5).contains(&f.cupping)
        && (0.0..=1.0).contains(&f.rings);
    if !formation_valid {
        return Err(Error::parameter(
            format!("the phantom's image formation is out of range: {f:?}"),
            "give a blur of 0..4 voxels, supersampling 0 (none) or 2..8, texture and \
             rings of 0..1 of the mortar-air step, and cupping within -0.5..0.5",
        ));
    }
    let vs = options.voxel_size.unwrap_or(48.0 / n as f64);
    if !(vs > 0.0 && vs.is_finite()) {
        return Err(Error::parameter(
            format!("voxel size {vs} mm is not positive"),
            "give `voxel_size` in mm, e.g. 0.2",
        ));
    }
    Ok(vs)
}

impl Sample {
    /// The sample of a phantom of `options.size` voxels: a cylinder a little off
    /// the volume's axis (or, for a granular packing, the whole view), with air
    /// above and below it when `air_caps`.
    fn for_phantom(options: &PhantomOptions) -> Sample {
        let nf = options.size as f64;
        let mid = (nf - 1.0) / 2.0;
        Sample {
            cy: mid + 0.37,
            cx: mid - 0.21,
            r: if options.granular {
                0.5 * nf
            } else {
                0.42 * nf
            },
            fills_view: options.granular,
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
        }
    }
}

/// Generates a phantom. Deterministic per options.
pub fn generate(options: &PhantomOptions) -> Result<Phantom> {
    let vs = validate(options)?;
    let n = options.size;
    let sample = Sample::for_phantom(options);
    let mut rng = Rng::new(options.seed);
    let mut packer = Packer {
        n,
        owner: Array3::zeros((n, n, n)),
        grains: Vec::new(),
    };
    if options.granular {
        pack_grains(&mut packer, &mut rng, &sample, vs);
        return render::render(options, vs, sample, packer, Vec::new(), 0);
    }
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
    let pores = place_pores(options, &mut packer, &mut rng, &sample);
    render::render(options, vs, sample, packer, pairs_grains, pores)
}

/// Small pores in the mortar (`options.pore_count` tries); how many were placed.
fn place_pores(
    options: &PhantomOptions,
    packer: &mut Packer,
    rng: &mut Rng,
    sample: &Sample,
) -> usize {
    let nf = options.size as f64;
    let mut pores = 0;
    for _ in 0..options.pore_count {
        let d = match options.pore_diameter_vox {
            Some([lo, hi]) => rng.range(lo, hi).max(1.5),
            None => rng.range(2.0, 5.0).min(0.05 * nf).max(1.5),
        };
        let mut g = make_grain(rng, Kind::Pore, d);
        // Larger pores than the usual need more tries to find room between grains,
        // and may touch them (real air voids sit against sand and aggregates), not
        // another pore.
        let custom = options.pore_diameter_vox.is_some();
        for _ in 0..if custom { 2000 } else { 100 } {
            let r = (sample.r - g.axes[0] - 1.0).max(0.0) * rng.unit().sqrt();
            let t = rng.range(0.0, std::f64::consts::TAU);
            g.centre = [
                rng.range(sample.z0 + g.axes[0] + 1.0, sample.z1 - g.axes[0] - 1.0),
                sample.cy + r * t.sin(),
                sample.cx + r * t.cos(),
            ];
            let fits = if custom {
                packer.fits_pore(&g, 1.0)
            } else {
                packer.fits(&g, 1.0)
            };
            if fits {
                packer.place(g.clone());
                pores += 1;
                break;
            }
        }
    }
    pores
}

/// A granular packing: grains of 2..5 mm radius (at least four voxels) by random
/// sequential addition over the whole volume, largest first, each allowed to touch
/// the others (so the labelling must separate them), to about 45 % of the volume.
fn pack_grains(packer: &mut Packer, rng: &mut Rng, sample: &Sample, vs: f64) {
    let n = packer.n as f64;
    let d_lo = (4.0 / vs).max(8.0);
    let d_hi = (10.0 / vs).max(1.6 * d_lo).min(0.25 * n);
    let volume = n * n * n;
    for d in fuller_diameters(rng, d_lo, d_hi, d_hi, 0.55 * volume) {
        let mut g = make_grain(rng, Kind::Aggregate, d);
        for _ in 0..200 {
            g.centre = [0, 1, 2].map(|_| rng.range(-0.3 * g.axes[0], n - 1.0 + 0.3 * g.axes[0]));
            if packer.inside_fraction(&g, sample) >= 0.4 && packer.fits(&g, 0.0) {
                packer.place(g.clone());
                break;
            }
        }
    }
}
