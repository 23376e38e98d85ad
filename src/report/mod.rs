//! Fidelity of results to the image and to ground truth.

mod fidelity;

pub use fidelity::{match_labels, LabelMatch};
