//! The phantom's ground truth: per-grain measures, volume fractions, near-touching
//! pairs, as written to `truth.json`.

use serde::Serialize;

use super::grain::Kind;
use super::packing::Packer;
use super::{PhantomOptions, Sample, SIEVE_RADIUS_MM};
use crate::model::{Cylinder, LabelVolume, MATRIX_LABEL};

/// Ground truth written to `truth.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Truth {
    pub seed: u64,
    pub shape: [usize; 3],
    pub voxel_size_mm: f64,
    pub contrast: &'static str,
    /// The sample cylinder; for a granular packing, which fills the view (a box,
    /// the whole volume), the inscribed one.
    pub cylinder: Cylinder,
    /// A granular packing filling the view: grains in air, the air the matrix.
    pub granular: bool,
    pub sieve_radius_mm: f64,
    pub volume_fractions: VolumeFractions,
    pub aggregates: Vec<TruthGrain>,
    pub near_touching_pairs: Vec<TouchingPair>,
    pub pores: usize,
    /// Each placed pore's voxels inside the sample (they are matrix in the labels).
    pub pore_list: Vec<TruthPore>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TruthPore {
    pub volume_voxels: u64,
    pub volume_mm3: f64,
    pub equivalent_radius_mm: f64,
    pub centroid_mm: [f64; 3],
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

#[allow(clippy::too_many_arguments)]
pub(super) fn make_truth(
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
    let measures = crate::shared::measures::measure_labels(labels);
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
    // Per pore grain: voxel count and the sum of its [z, y, x] indices.
    let mut per_pore: Vec<(u64, [f64; 3])> = vec![(0, [0.0; 3]); packer.grains.len() + 1];
    for ((z, y, x), &l) in labels.data.indexed_iter() {
        let owner = packer.owner[[z, y, x]] as usize;
        if l == MATRIX_LABEL && owner != 0 && packer.grains[owner - 1].kind == Kind::Pore {
            let p = &mut per_pore[owner];
            p.0 += 1;
            p.1[0] += z as f64;
            p.1[1] += y as f64;
            p.1[2] += x as f64;
        }
    }
    let pore_voxels: u64 = per_pore.iter().map(|p| p.0).sum();
    let grid = labels.grid;
    let pore_list = per_pore
        .iter()
        .filter(|p| p.0 > 0)
        .map(|&(n, s)| {
            let volume_mm3 = n as f64 * grid.voxel_volume();
            TruthPore {
                volume_voxels: n,
                volume_mm3,
                equivalent_radius_mm: crate::shared::measures::equivalent_radius(volume_mm3),
                centroid_mm: grid.world_f(s.map(|c| c / n as f64)),
            }
        })
        .collect();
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
        cylinder: Cylinder {
            centre: [sample.cx * vs, sample.cy * vs],
            radius: sample.r * vs,
            z_min: sample.z0.max(-0.5) * vs,
            z_max: sample.z1 * vs,
        },
        granular: options.granular,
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
        pore_list,
    }
}

/// Voxels of matrix between two labels: 0 if 26-adjacent, 1 if within two voxels, else 2+.
pub(super) fn gap_between(labels: &LabelVolume, a: u32, b: u32) -> u32 {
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
