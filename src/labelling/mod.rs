//! From a binary particle mask to a stable label volume: connected components,
//! per-label measures, sieving, hole filling, downscaling, renumbering.

mod components;
mod measures;

pub use components::{components_by, connected_components, Components};
pub use measures::{
    downscale_labels, fill_enclosed_matrix, measure_labels, renumber_by_volume, sieve,
    LabelMeasure, SieveReport,
};
