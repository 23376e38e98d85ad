//! Image operations on grey volumes and masks: filters, thresholds, sample fitting.

mod filter;
mod flatten;
mod resample;
mod sample;
mod threshold;

pub use crate::model::Cylinder;
pub use filter::{blur_in_place, gaussian_blur, gaussian_blur_within, median_filter};
pub use flatten::{apply_flattening, measure_flattening, Flattening};
pub use resample::downscale_mean;
pub use sample::{fit_cylinder, fit_sample, SampleFit, ShapeKind};
pub use threshold::{class_stats, histogram, multi_otsu3, otsu, percentile, Histogram};
