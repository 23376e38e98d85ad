//! Image operations on grey volumes and masks: filters, thresholds, sample fitting.

mod filter;
mod resample;
mod sample;
mod threshold;

pub use crate::model::Cylinder;
pub use filter::{gaussian_blur, median_filter};
pub use resample::downscale_mean;
pub use sample::fit_cylinder;
pub use threshold::{class_stats, histogram, multi_otsu3, otsu, percentile, Histogram};
