//! Rendering a packed phantom to labels and a grey scan: partial volume, blur,
//! noise and cupping.

use ndarray::{Array3, Axis, Zip};
use rayon::prelude::*;

use super::grain::Kind;
use super::packing::Packer;
use super::rng::normal_at;
use super::truth::make_truth;
use super::{Phantom, PhantomOptions, Sample, I_WALL};
use crate::error::Result;
use crate::model::{Grid, LabelVolume, Volume, MATRIX_LABEL};
use crate::shared::gaussian::gaussian_blur;

/// Unit-variance Gaussian noise, white or coloured by a Gaussian of `correlation`
/// voxels (then rescaled to unit variance by its measured deviation, summed slice
/// by slice in order so that any thread count gives the same field).
fn noise_field(n: usize, seed: u64, correlation: f64) -> Array3<f32> {
    let mut noise = Array3::<f32>::zeros((n, n, n));
    Zip::indexed(&mut noise).par_for_each(|(z, y, x), e| {
        *e = normal_at(seed, ((z * n + y) * n + x) as u64) as f32;
    });
    if correlation <= 0.0 {
        return noise;
    }
    let mut noise = gaussian_blur(&noise, [correlation; 3]);
    let per_slice: Vec<f64> = noise
        .axis_iter(Axis(0))
        .into_par_iter()
        .map(|s| s.iter().map(|&e| f64::from(e).powi(2)).sum::<f64>())
        .collect();
    let deviation = (per_slice.iter().sum::<f64>() / noise.len() as f64).sqrt();
    let gain = (1.0 / deviation.max(1e-12)) as f32;
    noise.par_mapv_inplace(|e| e * gain);
    noise
}

/// Seeds of the texture's and the rings' random fields, apart from the noise's.
const TEXTURE_SEED: u64 = 0x7e87_0de5;
const RINGS_SEED: u64 = 0x41a6_5e11;
/// Correlation length of the phases' texture, in voxels.
const TEXTURE_CORRELATION_VOX: f64 = 2.0;

/// The share of the voxel at `p` inside a body of signed distance `signed` (positive
/// inside, in voxels): `k`^3 sub-samples where the boundary crosses the voxel, else
/// (k = 0) the ramp of the distance at its centre across one voxel.
fn partial_volume(s: f64, p: [f64; 3], k: usize, signed: impl Fn([f64; 3]) -> f64) -> f64 {
    if k < 2 || s.abs() >= 1.0 {
        return (s + 0.5).clamp(0.0, 1.0);
    }
    let offset = |i: usize| (i as f64 + 0.5) / k as f64 - 0.5;
    let mut inside = 0usize;
    for a in 0..k {
        for b in 0..k {
            for c in 0..k {
                let q = [p[0] + offset(a), p[1] + offset(b), p[2] + offset(c)];
                inside += usize::from(signed(q) > 0.0);
            }
        }
    }
    inside as f64 / (k * k * k) as f64
}

pub(super) fn render(
    options: &PhantomOptions,
    vs: f64,
    sample: Sample,
    packer: Packer,
    pairs: Vec<(u32, u32)>,
    pores: usize,
) -> Result<Phantom> {
    let n = options.size;
    let grid = Grid::new([n, n, n], [vs; 3]);
    let Rasterized {
        solid,
        pore,
        mut raw_labels,
        cut,
    } = rasterize(options, &sample, &packer);
    let scan = form_image(options, &sample, &solid, &pore);
    drop((solid, pore));
    let (order, map) = renumber(&mut raw_labels, &sample, packer.grains.len());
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

/// The grains on the voxel grid.
struct Rasterized {
    /// Partial-volume fractions of aggregate and of pore per voxel.
    solid: Array3<f32>,
    pore: Array3<f32>,
    /// Grain ids (1..) of the sample's voxels whose centre a grain owns.
    raw_labels: Array3<u32>,
    /// Per grain: cut by the lateral surface, the top, the bottom.
    cut: Vec<[bool; 3]>,
}

fn rasterize(options: &PhantomOptions, sample: &Sample, packer: &Packer) -> Rasterized {
    let n = options.size;
    let mut solid = Array3::<f32>::zeros((n, n, n));
    let mut pore = Array3::<f32>::zeros((n, n, n));
    let mut raw_labels = Array3::<u32>::zeros((n, n, n));
    let mut cut = vec![[false; 3]; packer.grains.len() + 1];
    let k = options.formation.supersample;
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
                    let f = partial_volume(s, p, k, |q| g.signed(q)) as f32;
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
    Rasterized {
        solid,
        pore,
        raw_labels,
        cut,
    }
}

/// The phantom's grey levels before the scan's scaling (air 0.05).
struct Greys {
    air: f64,
    mortar: f64,
    aggregate: f64,
    wall: f64,
    /// The mortar-air step (the grains' step in a granular packing): what texture,
    /// rings and noise are fractions of.
    step: f64,
}

impl Greys {
    fn of(options: &PhantomOptions) -> Greys {
        let air = 0.05;
        // A granular packing's matrix is the air; its grains take the x-ray step.
        let mortar = match (options.granular, options.xray) {
            (true, _) => air,
            (false, true) => 0.50,
            (false, false) => 0.75,
        };
        let step = if options.granular { 0.45 } else { mortar - air };
        let contrast = options.aggregate_contrast.unwrap_or(if options.xray {
            0.30 / 0.45
        } else {
            0.35 / 0.70
        });
        let aggregate = if options.xray || options.granular {
            mortar + contrast * step
        } else {
            mortar - contrast * step
        };
        Greys {
            air,
            mortar,
            aggregate,
            wall: options.container_grey.map_or(I_WALL, |g| g * mortar),
            step,
        }
    }
}

/// The scan: the phases' greys by their fractions, cupping, the container, then
/// texture, blur, rings and noise as the options ask, scaled to 16 bits.
fn form_image(
    options: &PhantomOptions,
    sample: &Sample,
    solid: &Array3<f32>,
    pore: &Array3<f32>,
) -> Array3<u16> {
    let n = options.size;
    let formation = options.formation;
    let g = Greys::of(options);
    let mut grey = Array3::<f32>::zeros((n, n, n));
    Zip::indexed(&mut grey)
        .and(solid)
        .and(pore)
        .par_for_each(|(z, y, x), v, &fa, &fp| {
            let p = [z as f64, y as f64, x as f64];
            let fs = sample.fraction(p);
            let (fa, fp) = (f64::from(fa), f64::from(fp));
            let inside = fa * g.aggregate + fp * g.air + (1.0 - fa - fp).max(0.0) * g.mortar;
            let r2 =
                ((p[1] - sample.cy).powi(2) + (p[2] - sample.cx).powi(2)) / (sample.r * sample.r);
            let cupping = 1.0 - formation.cupping * (1.0 - r2.min(1.0));
            let fw = sample
                .wall_fraction(p, options.container_wall_vox, options.container_gap_vox)
                .min(1.0 - fs);
            *v = (fs * inside * cupping + fw * g.wall + (1.0 - fs - fw) * g.air) as f32;
        });
    if formation.texture > 0.0 {
        // Inside the sample only: the phases' own grain, not the air's.
        let texture = noise_field(n, options.seed ^ TEXTURE_SEED, TEXTURE_CORRELATION_VOX);
        let amplitude = (formation.texture * g.step) as f32;
        Zip::indexed(&mut grey)
            .and(&texture)
            .par_for_each(|(z, y, x), v, &t| {
                let fs = sample.fraction([z as f64, y as f64, x as f64]) as f32;
                *v += fs * amplitude * t;
            });
    }
    let mut grey = if formation.blur_vox > 0.0 {
        gaussian_blur(&grey, [formation.blur_vox; 3])
    } else {
        grey
    };
    if formation.rings > 0.0 {
        // A reconstruction artefact: an offset per radius about the rotation axis
        // (the sample's), linear between whole voxels of radius.
        let amplitude = formation.rings * g.step;
        let ring = |i: u64| amplitude * normal_at(options.seed ^ RINGS_SEED, i);
        Zip::indexed(&mut grey).par_for_each(|(_, y, x), v| {
            let r = ((y as f64 - sample.cy).powi(2) + (x as f64 - sample.cx).powi(2)).sqrt();
            let (i, t) = (r.floor() as u64, r.fract());
            *v += ((1.0 - t) * ring(i) + t * ring(i + 1)) as f32;
        });
    }
    let sigma = options.noise.map_or(0.025, |f| f * g.step);
    let noise = noise_field(n, options.seed, options.noise_correlation_vox);
    let mut scan = Array3::<u16>::zeros((n, n, n));
    Zip::from(&mut scan)
        .and(&grey)
        .and(&noise)
        .par_for_each(|out, &v, &e| {
            let noisy = f64::from(v) + sigma * f64::from(e);
            *out = (noisy * 50_000.0 + 1000.0).round().clamp(0.0, 65535.0) as u16;
        });
    scan
}

/// Sample voxels no grain owns become matrix; grains are renumbered from 2 by
/// decreasing voxel count (ties by first voxel). The grain ids in that order, and
/// the new label of each grain id.
fn renumber(raw_labels: &mut Array3<u32>, sample: &Sample, grains: usize) -> (Vec<u32>, Vec<u32>) {
    Zip::indexed(&mut *raw_labels).par_for_each(|(z, y, x), l| {
        if *l == 0 && sample.contains([z as f64, y as f64, x as f64]) {
            *l = u32::MAX; // matrix, before renumbering
        }
    });
    let mut counts = vec![(0u64, usize::MAX); grains + 1];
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
    (order, map)
}
