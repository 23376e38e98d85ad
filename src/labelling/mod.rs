//! From a binary particle mask to a stable label volume: connected components,
//! per-label measures, sieving, hole filling, downscaling, renumbering.

mod clean;
mod components;
mod edt;
mod measures;
mod watershed;

pub use clean::{
    close_particles, despeckle, enforce_gap, open_particles, remove_islands, ClosingReport,
    DespeckleReport, GapReport, IslandReport, OpeningReport,
};
pub use components::{
    components_by, connected_components, face_neighbours, Components, Connectivity,
};
pub use edt::distance_transform;
pub use measures::{
    downscale_labels, downscale_labels_within, fill_enclosed_matrix, fill_undecided,
    grow_particles, measure_array, measure_labels, neighbour_majority, renumber_by_volume, sieve,
    size_distribution, LabelMeasure, SieveReport,
};
pub use watershed::watershed;
