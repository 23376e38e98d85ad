//! Reports: fidelity of results to the image and to ground truth, tables and plots.

mod compare;
mod fidelity;
pub mod plot;
mod tables;

pub use compare::{
    compare, CompareOptions, Comparison, InterfaceDistance, MatchCounts, MeshSide, ParticlePair,
    ParticleSplit, DIHEDRAL_BINS,
};
pub use fidelity::{dominant_label, match_labels, LabelMatch};
pub use tables::{write_histogram, write_measures_csv, write_sieve_curve, FittedPhase};
