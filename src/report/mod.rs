//! Reports: fidelity of results to the image and to ground truth, tables and plots.

mod fidelity;
pub mod plot;
mod tables;

pub use fidelity::{dominant_label, match_labels, LabelMatch};
pub use tables::{write_histogram, write_measures_csv, write_sieve_curve};
