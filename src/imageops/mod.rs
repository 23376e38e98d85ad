//! The imaging stage ([`segment`]): from a grey scan to phase masks, with the image
//! operations it is made of (filters, thresholds, sample fitting, flattening,
//! resampling).

mod boundary;
mod classes;
mod container;
mod container_floor;
mod contrast;
mod depth_bins;
mod diffusion;
mod filter;
mod flatten;
mod hysteresis;
mod locate;
mod options;
mod phase_gain;
mod phases;
mod polarity;
mod pores;
mod resample;
mod sample;
mod sample_surface;
mod segment;
mod threshold;

pub use crate::model::Cylinder;
pub use classes::{fit_phases, GreyClass, PhaseClasses};
pub use diffusion::{anisotropic_diffusion, diffusion_steps, robust_sigma};
pub use filter::{gaussian_blur_within, median_filter};
pub use flatten::{apply_flattening, measure_flattening, Flattening};
pub use options::{
    Denoise, ImagingOptions, Modality, PhaseModel, Polarity, SampleSpec, ShapeKind, Threshold,
};
pub use phases::NoiseReport;
pub use polarity::{PolarityEvidence, PolarityReading};
pub use pores::{pore_mask, PORE_GROWTH_VOX};
pub use resample::downscale_mean;
pub use sample::{bounding_box, fit_cylinder, fit_sample, SampleFit};
pub use segment::{segment, ImagingReport, Segmented};
pub use threshold::{class_stats, multi_otsu3, otsu};
