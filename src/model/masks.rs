//! The masks the imaging stage hands to the labelling stage.

use ndarray::Array3;

use super::Grid;

/// Where a voxel lies relative to the sample, one byte per voxel.
pub mod zone {
    /// Outside the sample: label 0.
    pub const OUTSIDE: u8 = 0;
    /// In the sample, but where the grey value says little (mixed with the air at
    /// the surface): labelled from its inner neighbours.
    pub const RIM: u8 = 1;
    /// In the sample, inside the rim.
    pub const INNER: u8 = 2;
}

/// The phases of a segmented scan, on the scan's grid.
#[derive(Debug, Clone)]
pub struct PhaseMasks {
    pub grid: Grid,
    /// [`zone`] of every voxel.
    pub zone: Array3<u8>,
    /// Aggregate voxels of the denoised scan: they decide which particles exist
    /// and where they touch.
    pub particles: Array3<bool>,
    /// Aggregate voxels of a sharper scan: they decide the particles' extent
    /// (`None`: keep the denoised extent).
    pub extent: Option<Array3<bool>>,
    /// Pore (air void) voxels, apart from the particles, when pores are a phase
    /// of their own (`None`: pores are matrix).
    pub pores: Option<Array3<bool>>,
}
