//! The labelling stage: from the phase masks to a stable label volume of particles.
//!
//! Particles are separated (watershed of the distance map, or plain components),
//! the rim takes its inner neighbours' labels, each particle is clipped to and
//! grown into the sharper extent mask, cleaned (despeckle, opening, closing, gap,
//! islands, enclosed pockets), sieved, and renumbered by decreasing volume; pores,
//! when the imaging found them apart, are labelled last (see [`label_pores`]).

use ndarray::Zip;
use serde::{Deserialize, Serialize};

use super::closing::{close_particles, ClosingReport};
use super::despeckle::{despeckle, DespeckleReport};
use super::fill::{fill_enclosed_matrix, fill_undecided, grow_particles};
use super::gap::{enforce_gap, GapReport};
use super::islands::{remove_islands, IslandReport};
use super::opening::{open_particles, OpeningReport};
use super::pores::{label_pores, PoreMode, PoreReport};
use super::sieve::{renumber_by_volume, sieve, SieveReport};
use super::watershed::watershed;
use crate::error::{Error, Result};
use crate::model::{zone, Grid, LabelVolume, PhaseMasks, MATRIX_LABEL, OUTSIDE_LABEL};
use crate::shared::components::{connected_components, Connectivity};
use crate::shared::edt::distance_transform;
use crate::shared::measures::{measure_labels, LabelMeasure};

/// How touching particles are told apart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Separation {
    /// 6-connected components: touching particles stay one.
    Components,
    /// Watershed of the distance map (see [`watershed`]): two particles
    /// stay apart if both rise `h_mm` above their saddle (None: half a voxel edge),
    /// or if the saddle is below `neck_ratio` times the smaller peak (a neck
    /// narrower than that fraction of the smaller grain; default 0: off).
    Watershed {
        h_mm: Option<f64>,
        #[serde(default)]
        neck_ratio: f64,
    },
}

/// Parameters of the labelling stage (the `[labelling]` table of a job file).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelOptions {
    /// How the particle mask becomes particles (default: watershed, h = half a voxel).
    pub separation: Separation,
    /// Particles with a smaller equivalent-sphere radius become matrix. Default:
    /// three voxel edges, which removes noise specks only.
    pub sieve_radius_mm: Option<f64>,
    /// Also sieve particles smaller than this volume, in mm^3 (default 0).
    pub sieve_volume_mm3: f64,
    /// Opening of every particle by a ball of this radius in mm, which cuts off thin
    /// appendages and small grains attached to large ones (default 0: none).
    pub opening_radius_mm: f64,
    /// Closing of every particle by a ball of this radius in mm, after the opening:
    /// fills notches, cracks and pits narrower than the ball, without making new
    /// contacts (default 0: none).
    pub closing_radius_mm: f64,
    /// Passes of a 3x3x3 majority vote of the label map (despeckle), which removes
    /// specks and spurs and fills pinholes; no particle is erased (default 0).
    pub despeckle_passes: usize,
    /// Leave at least this many voxels of matrix between any two particles (across
    /// faces, edges and corners); the smaller particle gives way (default 0: none).
    pub min_gap_vox: usize,
    /// What becomes of the pores inside the sample: matrix (default), holes in the
    /// mesh (`void`) or regions of their own (`region`).
    pub pores: PoreMode,
    /// With pores as voids or regions: pores with a smaller equivalent-sphere radius
    /// stay matrix. Default: three voxel edges.
    pub pore_min_radius_mm: Option<f64>,
}

impl LabelOptions {
    /// The sieve radius in mm on `grid`: the one given, else three voxels.
    pub fn sieve_radius_on(&self, grid: &Grid) -> f64 {
        self.sieve_radius_mm.unwrap_or(3.0 * grid.spacing[0])
    }

    /// Every labelling option's own check, before any work.
    pub fn validate(&self) -> Result<()> {
        let length = |v: f64| v.is_finite() && v >= 0.0;
        let lengths = [
            (
                "labelling.sieve_radius_mm",
                self.sieve_radius_mm,
                "the default (three voxels) or the sieve's radius, e.g. 2.5",
            ),
            (
                "labelling.sieve_volume_mm3",
                Some(self.sieve_volume_mm3),
                "0 (none) or a volume in mm^3",
            ),
            (
                "labelling.opening_radius_mm",
                Some(self.opening_radius_mm),
                "0 (none) or a radius in mm",
            ),
            (
                "labelling.closing_radius_mm",
                Some(self.closing_radius_mm),
                "0 (none) or a radius in mm",
            ),
            (
                "labelling.pore_min_radius_mm",
                self.pore_min_radius_mm,
                "the default (three voxels) or a radius in mm",
            ),
        ];
        for (key, value, fix) in lengths {
            if let Some(v) = value {
                Error::check_option(
                    length(v),
                    key,
                    v,
                    "a finite size of 0 or more",
                    &format!("give {fix}"),
                )?;
            }
        }
        Error::check_option(
            self.despeckle_passes <= MAX_PASSES,
            "labelling.despeckle_passes",
            self.despeckle_passes,
            &format!("a count of passes up to {MAX_PASSES}"),
            "use 0 (none) to 3: each pass changes less than the last",
        )?;
        Error::check_option(
            self.min_gap_vox <= MAX_GAP_VOX,
            "labelling.min_gap_vox",
            self.min_gap_vox,
            &format!("a gap in voxels up to {MAX_GAP_VOX}"),
            "use 0 (none), 1 or 2",
        )?;
        if let Separation::Watershed { h_mm, neck_ratio } = self.separation {
            if let Some(h) = h_mm {
                Error::check_option(
                    length(h),
                    "labelling.separation.h_mm",
                    h,
                    "a height of 0 or more in mm",
                    "leave it unset (half a voxel edge) or give e.g. 0.5",
                )?;
            }
            Error::check_option(
                (0.0..1.0).contains(&neck_ratio),
                "labelling.neck_ratio",
                neck_ratio,
                "a fraction from 0 to below 1",
                "give a fraction such as 0.6, or 0 to turn the neck rule off",
            )?;
        }
        Ok(())
    }
}

/// Most despeckle passes: the vote settles within a few.
const MAX_PASSES: usize = 100;
/// Widest gap between particles, in voxels: wider erases the particles it parts.
const MAX_GAP_VOX: usize = 10;

impl Default for LabelOptions {
    fn default() -> Self {
        LabelOptions {
            separation: Separation::Watershed {
                h_mm: None,
                neck_ratio: 0.0,
            },
            sieve_radius_mm: None,
            sieve_volume_mm3: 0.0,
            opening_radius_mm: 0.0,
            closing_radius_mm: 0.0,
            despeckle_passes: 0,
            min_gap_vox: 0,
            pores: PoreMode::Matrix,
            pore_min_radius_mm: None,
        }
    }
}

/// What the labelling stage changed, for the reports.
#[derive(Debug, Clone, Serialize)]
pub struct LabelReport {
    pub particles_labelled: usize,
    pub opening: OpeningReport,
    pub closing: ClosingReport,
    pub gap: GapReport,
    pub despeckle: DespeckleReport,
    /// Fragments of particles given to a neighbour or to the matrix.
    pub islands: IslandReport,
    /// Matrix voxels enclosed by one particle given to it (before and after the sieve).
    pub enclosed_voxels_filled: u64,
    pub sieve: SieveReport,
    /// None: pores are matrix.
    pub pores: Option<PoreReport>,
}

/// The labelling stage's result.
pub struct Labels {
    pub labels: LabelVolume,
    pub report: LabelReport,
    pub measures: Measures,
}

/// What was measured of the regions of a label volume, in mm.
#[derive(Debug, Clone, Default)]
pub struct Measures {
    /// The particles, in label order.
    pub particles: Vec<LabelMeasure>,
    /// Particles as labelled, before sieving (for the sieve curve).
    pub before_sieve: Vec<LabelMeasure>,
    /// The pores, in label order (after the particles); empty when pores are matrix.
    pub pores: Vec<LabelMeasure>,
    /// Every pore before the pore cutoff (for the pores' size curve).
    pub pores_before_cutoff: Vec<LabelMeasure>,
}

/// The labelling stage. Takes the masks to free each as soon as it is used (the
/// particle mask once the distance map holds it).
pub fn label(masks: PhaseMasks, options: &LabelOptions) -> Result<Labels> {
    let PhaseMasks {
        grid,
        zone: zones,
        particles,
        extent: fine,
        pores,
    } = masks;
    let comps = match options.separation {
        Separation::Watershed { h_mm, neck_ratio } => {
            let distance = distance_transform(&particles, grid.spacing);
            // The distance map says which voxels are particle.
            drop(particles);
            let h =
                h_mm.unwrap_or(0.5 * grid.spacing.iter().copied().fold(f64::INFINITY, f64::min));
            watershed(&distance, h as f32, neck_ratio as f32)
        }
        Separation::Components => connected_components(&particles, Connectivity::Six),
    };
    let particles_labelled = comps.count as usize;
    // The component ids become the labels in place.
    let mut data = comps.ids;
    Zip::from(&mut data).and(&zones).par_for_each(|l, &z| {
        let c = *l;
        *l = match z {
            zone::OUTSIDE => OUTSIDE_LABEL,
            zone::RIM => u32::MAX, // decided from the inside
            _ if c == 0 => MATRIX_LABEL,
            _ => c + 1,
        };
    });
    if let Some(fine) = fine {
        // Clip each particle to the sharper mask, unless nothing of it would remain:
        // a particle is never lost here.
        let mut retained = vec![false; particles_labelled + 2];
        Zip::from(&data).and(&fine).for_each(|&l, &f| {
            if f && l > MATRIX_LABEL && l != u32::MAX {
                retained[l as usize] = true;
            }
        });
        Zip::from(&mut data)
            .and(&fine)
            .and(&zones)
            .for_each(|l, &f, &z| {
                let inner = z == zone::INNER;
                if inner && !f && *l > MATRIX_LABEL && *l != u32::MAX && retained[*l as usize] {
                    *l = MATRIX_LABEL;
                }
            });
        grow_particles(&mut data, &fine, 3);
    }
    drop(zones);
    fill_undecided(&mut data, u32::MAX);
    let despeckle = despeckle(&mut data, options.despeckle_passes);
    let opening = open_particles(&mut data, grid.spacing, options.opening_radius_mm);
    let closing = close_particles(&mut data, grid.spacing, options.closing_radius_mm);
    let gap = enforce_gap(&mut data, options.min_gap_vox);
    let islands = remove_islands(&mut data);
    let mut labels = LabelVolume::new(grid, data);
    let enclosed_voxels_filled = fill_enclosed_matrix(&mut labels);
    let measures_before_sieve = measure_labels(&labels);
    let sieve_radius = options.sieve_radius_on(&grid);
    let (sieve, mut kept) = sieve(
        &mut labels,
        &measures_before_sieve,
        sieve_radius,
        options.sieve_volume_mm3,
    );
    // A sieved fragment inside one particle leaves a matrix pocket there: a speck of
    // mortar inside an aggregate that the surfaces would shrink to a sliver.
    let filled_after_sieve = fill_enclosed_matrix(&mut labels);
    if filled_after_sieve > 0 {
        kept = measure_labels(&labels);
    }
    let enclosed_voxels_filled = enclosed_voxels_filled + filled_after_sieve;
    let measures = renumber_by_volume(&mut labels, kept);
    let (pores, pore_measures, pore_measures_before_cutoff) = match pores {
        Some(mask) => {
            let first = measures.len() as u32 + 2;
            let min_radius = options.pore_min_radius_mm.unwrap_or(3.0 * grid.spacing[0]);
            let (report, kept, all) = label_pores(&mut labels, &mask, first, min_radius);
            (Some(report), kept, all)
        }
        None => (None, Vec::new(), Vec::new()),
    };
    Ok(Labels {
        labels,
        report: LabelReport {
            particles_labelled,
            opening,
            closing,
            gap,
            despeckle,
            islands,
            enclosed_voxels_filled,
            sieve,
            pores,
        },
        measures: Measures {
            particles: measures,
            before_sieve: measures_before_sieve,
            pores: pore_measures,
            pores_before_cutoff: pore_measures_before_cutoff,
        },
    })
}

#[cfg(test)]
mod tests {
    use ndarray::Array3;

    use super::*;

    /// A cube with a one-voxel grain in a cavity at its centre: the cavity touches
    /// both, so it is not a pocket until the sieve removes the grain.
    #[test]
    fn a_sieved_grain_inside_a_particle_leaves_no_matrix_pocket() {
        let n = 20;
        let c = n as isize / 2;
        let particles = Array3::from_shape_fn((n, n, n), |(z, y, x)| {
            let inside = [z, y, x].iter().all(|&i| (4..16).contains(&i));
            let d = [z, y, x].map(|i| (i as isize - c).abs());
            let shell = d.iter().all(|&e| e <= 1) && d.iter().any(|&e| e > 0);
            inside && !shell
        });
        let masks = PhaseMasks {
            grid: Grid::new([n, n, n], [1.0; 3]),
            zone: Array3::from_elem((n, n, n), zone::INNER),
            particles,
            extent: None,
            pores: None,
        };
        let options = LabelOptions {
            separation: Separation::Components,
            ..LabelOptions::default()
        };
        let labelled = label(masks, &options).unwrap();
        assert_eq!(labelled.measures.particles.len(), 1);
        assert_eq!(labelled.report.sieve.particles_removed, 1);
        assert_eq!(labelled.labels.data[[10, 10, 10]], 2);
        assert_eq!(labelled.measures.particles[0].voxels, 12 * 12 * 12);
        assert_eq!(labelled.report.enclosed_voxels_filled, 27);
    }
}
