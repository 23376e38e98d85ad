//! The polarity, when it is not given: which reading of the fitted phases
//! (aggregates darker, or brighter, than the mortar) gives separate bodies.

use ndarray::Array3;
use serde::Serialize;

use super::classes::PhaseClasses;
use super::hysteresis::aggregate_mask;
use super::options::Polarity;
use crate::shared::components::{connected_components, Connectivity};

/// Why the polarity was inferred as it was: each reading of the histogram's second
/// solid phase (aggregates darker, or brighter, than the mortar) as a mask at its
/// half level. Aggregates are many separate bodies; a reading whose "aggregates"
/// are few and hold together is the mortar (or the sample's rim) read the wrong way.
#[derive(Debug, Clone, Serialize)]
pub struct PolarityEvidence {
    /// The darker reading (None: no darker second phase was fitted).
    pub dark: Option<PolarityReading>,
    pub bright: Option<PolarityReading>,
    /// Set when the evidence is weak: the two readings' body counts are close, or
    /// the chosen reading's aggregates are most of the solid.
    pub warning: Option<String>,
}

/// One reading's aggregate mask.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct PolarityReading {
    /// 6-connected pieces of at least the smallest kept particle's volume (27
    /// voxels at least).
    pub bodies: usize,
}

/// The polarity the fitted phases say.
pub(super) fn polarity_of(c: &PhaseClasses) -> Polarity {
    if c.aggregate_brighter() {
        Polarity::Bright
    } else {
        Polarity::Dark
    }
}

/// Below this ratio of the two readings' body counts the polarity is called weakly
/// supported.
const POLARITY_CLEAR_RATIO: f64 = 1.5;

/// The smallest piece of a reading's aggregate mask that counts as a body, in
/// voxels, when the job keeps every size: 3^3, below which a piece is as likely
/// noise. Else a body holds the smallest kept particle's volume: pores and specks
/// of the mortar are smaller.
const BODY_VOXELS: f64 = 27.0;

/// Of the two readings of the phases (aggregates darker, brighter), the one whose
/// aggregate mask at its half level on `values` within `inside` holds more separate
/// bodies. Aggregates are many bodies; the same mask of the other reading is the
/// brighter or darker part of the mortar, or a rim darkened by the reconstruction,
/// which holds together in few large pieces and noise specks.
pub(super) fn infer_polarity(
    [dark, bright]: [Option<PhaseClasses>; 2],
    values: &Array3<f32>,
    inside: &Array3<bool>,
    smallest_particle_vox: Option<f64>,
) -> (Option<PhaseClasses>, Option<PolarityEvidence>) {
    let body_voxels = smallest_particle_vox.map_or(BODY_VOXELS, |r| {
        BODY_VOXELS.max(4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
    }) as u64;
    let bodies = |c: &PhaseClasses| {
        let mask = aggregate_mask(values, inside, polarity_of(c), c.half_level());
        let pieces = connected_components(&mask, Connectivity::Six);
        let mut sizes = vec![0u64; pieces.count as usize + 1];
        for &id in &pieces.ids {
            sizes[id as usize] += 1;
        }
        PolarityReading {
            bodies: sizes[1..].iter().filter(|&&n| n >= body_voxels).count(),
        }
    };
    let dark_reading = dark.as_ref().map(bodies);
    let bright_reading = bright.as_ref().map(bodies);
    let bimodal = |c: &Option<PhaseClasses>| c.as_ref().is_some_and(|c| c.is_bimodal());
    let (chosen, warning) = match (&dark_reading, &bright_reading) {
        // One reading's phases are two peaks, the other's one peak split in two:
        // the split peak's "aggregates" are the mortar's noise, however many bodies.
        (Some(_), Some(_)) if bimodal(&dark) != bimodal(&bright) => {
            (if bimodal(&dark) { dark } else { bright }, None)
        }
        (Some(d), Some(b)) => {
            let chosen = if d.bodies >= b.bodies { dark } else { bright };
            let (more, fewer) = (d.bodies.max(b.bodies), d.bodies.min(b.bodies));
            let weak = (more as f64) < POLARITY_CLEAR_RATIO * fewer as f64;
            let warning = weak.then(|| {
                format!(
                    "the polarity is uncertain: read with darker aggregates the scan holds {} \
                     bodies, with brighter ones {}; give --modality neutron|xray \
                     (imaging.modality) or --polarity dark|bright",
                    d.bodies, b.bodies
                )
            });
            (chosen, warning)
        }
        (Some(_), None) => (dark, None),
        (None, Some(_)) => (bright, None),
        (None, None) => (None, None),
    };
    let evidence = chosen.map(|c| PolarityEvidence {
        dark: dark_reading,
        bright: bright_reading,
        warning: [warning, majority_warning(&c)]
            .into_iter()
            .flatten()
            .reduce(|a, b| format!("{a}; {b}")),
    });
    (chosen, evidence)
}

/// Above this share of the solid phases' voxels, a phase read as the aggregates
/// is more than concrete's aggregates take in a scan (a third to two fifths).
const AGGREGATE_MAJORITY: f64 = 0.5;

/// A warning when the phase read as the aggregates holds most of the solid: the
/// reading may have swapped them with the matrix, or the matrix (air in a packing)
/// is the minority.
fn majority_warning(c: &PhaseClasses) -> Option<String> {
    let solid = c.aggregate.weight + c.mortar.weight;
    let share = c.aggregate.weight / solid.max(f64::MIN_POSITIVE);
    (share > AGGREGATE_MAJORITY).then(|| {
        format!(
            "the phase read as the aggregates holds {:.0} % of the solid voxels, more than \
             the matrix: if that is not so, the polarity is wrong; give --modality \
             neutron|xray (imaging.modality) or --polarity dark|bright",
            100.0 * share
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::imageops::classes::GreyClass;

    fn classes(aggregate: f64) -> PhaseClasses {
        let class = |mean, weight| GreyClass {
            mean,
            sigma: 1.0,
            weight,
        };
        PhaseClasses {
            pores: class(0.0, 0.0),
            mortar: class(50.0, 1.0 - aggregate),
            aggregate: class(30.0, aggregate),
        }
    }

    #[test]
    fn aggregates_read_as_most_of_the_solid_are_warned_about() {
        // The real neutron scan's reading: a quarter aggregates, no warning.
        assert_eq!(majority_warning(&classes(0.25)), None);
        let warning = majority_warning(&classes(0.6)).expect("a warning");
        assert!(
            warning.contains("60 %") && warning.contains("--modality"),
            "{warning}"
        );
    }
}
