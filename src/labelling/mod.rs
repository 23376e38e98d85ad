//! The labelling stage ([`label`]): from the imaging stage's phase masks to a stable
//! label volume (0 outside, 1 matrix, particles from 2 by decreasing volume, then
//! pores when they are a phase of their own), with
//! the separation, clean-up and sieving steps it is made of, and the majority-vote
//! downscaling of label volumes.

mod closing;
mod despeckle;
mod downscale;
mod fill;
mod gap;
mod islands;
mod label;
mod opening;
mod pores;
mod sieve;
mod watershed;

pub use crate::shared::edt::distance_transform;
pub use closing::{close_particles, ClosingReport};
pub use despeckle::{despeckle, DespeckleReport};
pub use downscale::{downscale_labels, downscale_labels_within};
pub use fill::{fill_enclosed_matrix, fill_undecided, grow_particles, neighbour_majority};
pub use gap::{enforce_gap, GapReport};
pub use islands::{remove_islands, IslandReport};
pub use label::{label, LabelOptions, LabelReport, Labels, Measures, Separation};
pub use opening::{open_particles, OpeningReport};
pub use pores::{label_pores, PoreMode, PoreReport};
pub use sieve::{renumber_by_volume, sieve, SieveReport};
pub use watershed::watershed;
