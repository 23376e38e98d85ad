//! Voxel grids, grey volumes of any sample type, and label volumes.

use ndarray::Array3;
use serde::Serialize;

/// The voxel grid: shape `[z, y, x]`, spacing and origin in mm as `(x, y, z)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Grid {
    pub shape: [usize; 3],
    pub spacing: [f64; 3],
    pub origin: [f64; 3],
}

impl Grid {
    pub fn new(shape: [usize; 3], spacing: [f64; 3]) -> Self {
        Grid {
            shape,
            spacing,
            origin: [0.0; 3],
        }
    }

    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// The grid of blocks of `factor^3` voxels (partial blocks at the far edges
    /// count): block 0's centre is the mean of its voxels' centres.
    pub fn downscaled(&self, factor: usize) -> Grid {
        let f = factor as f64;
        Grid {
            shape: self.shape.map(|n| n.div_ceil(factor)),
            spacing: self.spacing.map(|s| s * f),
            origin: [0, 1, 2].map(|k| self.origin[k] + 0.5 * (f - 1.0) * self.spacing[k]),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Volume of one voxel in mm^3.
    pub fn voxel_volume(&self) -> f64 {
        self.spacing.iter().product()
    }

    /// World position `(x, y, z)` of the centre of voxel `[z, y, x]`.
    pub fn world(&self, index: [usize; 3]) -> [f64; 3] {
        self.world_f([index[0] as f64, index[1] as f64, index[2] as f64])
    }

    /// World position of a fractional index `[z, y, x]`.
    pub fn world_f(&self, index: [f64; 3]) -> [f64; 3] {
        [
            self.origin[0] + index[2] * self.spacing[0],
            self.origin[1] + index[1] * self.spacing[1],
            self.origin[2] + index[0] * self.spacing[2],
        ]
    }
}

/// A scalar field on a grid.
#[derive(Debug, Clone)]
pub struct Volume<T> {
    pub grid: Grid,
    pub data: Array3<T>,
}

impl<T> Volume<T> {
    pub fn new(grid: Grid, data: Array3<T>) -> Self {
        assert_eq!(
            data.shape(),
            &grid.shape[..],
            "array shape must match the grid"
        );
        Volume { grid, data }
    }
}

/// Labels: 0 outside the sample, 1 matrix, 2.. particles (see docs/ARCHITECTURE.md).
pub type LabelVolume = Volume<u32>;

/// A grey volume of any supported sample type, as read from a file.
#[derive(Debug, Clone)]
pub enum AnyVolume {
    U8(Array3<u8>),
    U16(Array3<u16>),
    /// 32-bit unsigned: label volumes with more particles than u16 holds.
    U32(Array3<u32>),
    F32(Array3<f32>),
}

impl AnyVolume {
    pub fn shape(&self) -> [usize; 3] {
        let s = match self {
            AnyVolume::U8(a) => a.dim(),
            AnyVolume::U16(a) => a.dim(),
            AnyVolume::U32(a) => a.dim(),
            AnyVolume::F32(a) => a.dim(),
        };
        [s.0, s.1, s.2]
    }

    pub fn dtype(&self) -> &'static str {
        match self {
            AnyVolume::U8(_) => "u8",
            AnyVolume::U16(_) => "u16",
            AnyVolume::U32(_) => "u32",
            AnyVolume::F32(_) => "f32",
        }
    }

    pub fn bytes_per_voxel(&self) -> usize {
        match self {
            AnyVolume::U8(_) => 1,
            AnyVolume::U16(_) => 2,
            AnyVolume::U32(_) | AnyVolume::F32(_) => 4,
        }
    }

    /// The values as f32, without a copy when they already are.
    pub fn into_f32(self) -> Array3<f32> {
        match self {
            AnyVolume::F32(a) => a,
            other => other.to_f32(),
        }
    }

    /// The values as f32 (exact for u8, u16, and u32 up to 2^24), converted on
    /// every thread: at 1024^3 one thread takes seconds.
    pub fn to_f32(&self) -> Array3<f32> {
        use ndarray::Zip;
        match self {
            AnyVolume::U8(a) => Zip::from(a).par_map_collect(|&v| f32::from(v)),
            AnyVolume::U16(a) => Zip::from(a).par_map_collect(|&v| f32::from(v)),
            AnyVolume::U32(a) => Zip::from(a).par_map_collect(|&v| v as f32),
            AnyVolume::F32(a) => a.clone(),
        }
    }
}
