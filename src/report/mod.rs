//! Reports: fidelity of results to the image and to ground truth, tables and plots,
//! and the HTML report of a run.

mod compare;
mod cut_view;
mod fidelity;
mod figures;
mod page;
mod picture;
pub mod plot;
mod slices;
mod tables;

pub use compare::{
    compare, CompareOptions, Comparison, InterfaceDistance, MatchCounts, MeshSide, ParticlePair,
    ParticleSplit, DIHEDRAL_BINS,
};
pub use cut_view::cut_view;
pub use fidelity::{dominant_label, match_labels, LabelMatch};
pub use figures::{FigureInputs, Figures, HistogramFigure, ImageFigure, SieveFigure};
pub use page::render as render_html;
pub use picture::{Palette, Picture};
pub use slices::{GreySlices, SliceFigure};
pub use tables::{write_histogram, write_measures_csv, write_sieve_curve, FittedPhase};
