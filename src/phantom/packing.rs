//! Packing grains into the sample without overlap: a Fuller grading, and pairs
//! placed nearly touching.

use ndarray::Array3;

use super::grain::{Grain, Kind};
use super::rng::Rng;
use super::Sample;

pub(super) struct Packer {
    pub(super) n: usize,
    pub(super) owner: Array3<u32>,
    pub(super) grains: Vec<Grain>,
}

impl Packer {
    /// Whether `g` keeps `gap` voxels from every placed grain.
    pub(super) fn fits(&self, g: &Grain, gap: f64) -> bool {
        self.fits_with(g, gap, |_| gap)
    }

    /// Like `fits`, but grain `partner` (id, 0 for none) may be touched, not overlapped.
    pub(super) fn fits_beside(&self, g: &Grain, gap: f64, partner: u32) -> bool {
        self.fits_with(g, gap, |owner| if owner == partner { 0.0 } else { gap })
    }

    /// Whether pore `g` keeps `gap` voxels from every placed pore and overlaps no
    /// grain (it may touch one).
    pub(super) fn fits_pore(&self, g: &Grain, gap: f64) -> bool {
        self.fits_with(g, gap, |owner| {
            if self.grains[owner as usize - 1].kind == Kind::Pore {
                gap
            } else {
                0.0
            }
        })
    }

    /// Whether `g` keeps `gap_to(owner)` voxels (at most `max_gap`) from every
    /// placed grain.
    fn fits_with(&self, g: &Grain, max_gap: f64, gap_to: impl Fn(u32) -> f64) -> bool {
        let [rz, ry, rx] = g.bbox(max_gap, self.n);
        for z in rz {
            for y in ry.clone() {
                for x in rx.clone() {
                    let owner = self.owner[[z, y, x]];
                    if owner == 0 {
                        continue;
                    }
                    if g.signed([z as f64, y as f64, x as f64]) > -gap_to(owner) - 1e-9 {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// Whether `g` overlaps grain `id`.
    pub(super) fn overlaps(&self, g: &Grain, id: u32) -> bool {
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
    pub(super) fn inside_fraction(&self, g: &Grain, sample: &Sample) -> f64 {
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

    pub(super) fn place(&mut self, g: Grain) -> u32 {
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
pub(super) fn fuller_diameters(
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
pub(super) fn place_touching(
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
