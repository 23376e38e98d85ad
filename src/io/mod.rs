//! Volume readers and writers. Sizes are checked before anything large is allocated;
//! every writer goes through a temporary file renamed into place.

mod npy;
mod raw;
mod tiff;
mod vti;

use std::path::{Path, PathBuf};

pub use self::raw::{Endian, RawSpec};
pub use self::tiff::{write_tiff_stack, TiffSample};
pub use self::vti::{write_vti, VtiSample};

use crate::error::{Error, Result};
use crate::model::{AnyVolume, Grid};

/// A volume as read from disk, before a voxel size is settled.
#[derive(Debug, Clone)]
pub struct Scan {
    pub data: AnyVolume,
    /// Voxel size `(x, y, z)` in mm from the file's metadata, if it has any.
    pub voxel_size: Option<[f64; 3]>,
    pub path: PathBuf,
    /// What kind of file it was, for messages ("multi-page TIFF", ...).
    pub format: &'static str,
}

impl Scan {
    /// The grid of this scan: the voxel size given by the user wins over the file's;
    /// without either, this is an error (never silently 1).
    pub fn grid(&self, voxel_size_mm: Option<f64>) -> Result<Grid> {
        let spacing = match (voxel_size_mm, self.voxel_size) {
            (Some(v), _) => {
                check_voxel_size(v)?;
                [v; 3]
            }
            (None, Some(s)) => {
                if let Some(bad) = s.iter().find(|&&v| !VOXEL_SIZES_MM.contains(&v)) {
                    return Err(Error::input(
                        &self.path,
                        format!("the file's metadata gives a voxel edge of {bad} mm"),
                        "give `voxel_size` with the voxel edge in millimetres (from 1e-6 to 1000)",
                    ));
                }
                s
            }
            (None, None) => {
                return Err(Error::input(
                    &self.path,
                    "the voxel size is unknown: the file carries no spacing metadata",
                    "give `voxel_size` with the voxel edge in millimetres",
                ))
            }
        };
        Ok(Grid::new(self.data.shape(), spacing))
    }
}

/// Voxel edges tomomesh takes, in mm: from a nanometre (nano-CT) to a metre; beyond
/// either the number is a unit mistake.
pub const VOXEL_SIZES_MM: std::ops::RangeInclusive<f64> = 1e-6..=1000.0;

/// Refuses a voxel size that is not a positive length within [`VOXEL_SIZES_MM`].
pub fn check_voxel_size(v: f64) -> Result<()> {
    Error::check_option(
        VOXEL_SIZES_MM.contains(&v),
        "voxel_size",
        v,
        "a voxel edge from 1e-6 to 1000 mm",
        "give `voxel_size` as the scan's voxel edge in millimetres, e.g. 0.1",
    )
}

impl Scan {
    /// The scan as a label volume (0 outside, 1 matrix, particles from 2): any
    /// integer-valued sample type, with at least one matrix voxel.
    pub fn into_labels(self, grid: Grid) -> Result<crate::model::LabelVolume> {
        let data = match self.data {
            AnyVolume::U8(a) => a.mapv(u32::from),
            AnyVolume::U16(a) => a.mapv(u32::from),
            AnyVolume::U32(a) => a,
            AnyVolume::F32(a) => {
                if let Some(v) = a
                    .iter()
                    .find(|v| !(v.fract() == 0.0 && **v >= 0.0 && **v < 16_777_216.0))
                {
                    return Err(Error::input(
                        &self.path,
                        format!("{v} is not a label: labels are whole numbers from 0"),
                        "give the label volume written by `tomomesh label`, not the grey scan",
                    ));
                }
                a.mapv(|v| v as u32)
            }
        };
        if !data.iter().any(|&l| l == crate::model::MATRIX_LABEL) {
            return Err(Error::input(
                &self.path,
                "no voxel has label 1 (the matrix)",
                "labels must be 0 outside, 1 matrix, 2.. particles, as `tomomesh label` writes them",
            ));
        }
        Ok(crate::model::LabelVolume::new(grid, data))
    }
}

/// Options for reading a volume.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Required for raw files: dimensions, sample type and byte order.
    pub raw: Option<RawSpec>,
}

/// Reads a volume: a multi-page TIFF (ImageJ stacks included), a folder of TIFF
/// slices, `.npy`, `.npz`, or raw with a [`RawSpec`].
pub fn read_volume(path: &Path, options: &ReadOptions) -> Result<Scan> {
    if !path.exists() {
        return Err(Error::input(
            path,
            "no such file or folder",
            "check the path",
        ));
    }
    if path.is_dir() {
        return tiff::read_slice_folder(path);
    }
    if let Some(spec) = &options.raw {
        return raw::read_raw(path, spec);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    match ext.as_str() {
        "tif" | "tiff" => tiff::read_tiff_stack(path),
        "npy" => npy::read_npy_file(path),
        "npz" => npy::read_npz_file(path),
        "raw" | "bin" | "vol" => Err(Error::input(
            path,
            "a raw volume has no header to say its shape and sample type",
            "give `dims` Z,Y,X and `dtype` u8|u16|f32 (and `endian` little|big)",
        )),
        _ => Err(Error::input(
            path,
            format!("unknown volume format '.{ext}'"),
            "give a .tif/.tiff stack, a folder of TIFF slices, .npy, .npz, or a raw file with `dims` and `dtype`",
        )),
    }
}

/// Samples of `N` bytes each from raw bytes in the given byte order. The
/// conversions are generic, not function pointers, and the order is decided once:
/// the loop then compiles to a copy or a byte swap.
fn decode<const N: usize, T>(
    bytes: &[u8],
    big_endian: bool,
    little: impl Fn([u8; N]) -> T,
    big: impl Fn([u8; N]) -> T,
) -> Vec<T> {
    let words = bytes
        .chunks_exact(N)
        .map(|c| <[u8; N]>::try_from(c).expect("chunks of N bytes"));
    if big_endian {
        words.map(big).collect()
    } else {
        words.map(little).collect()
    }
}

/// 16-bit samples from raw bytes in the given byte order.
pub(crate) fn decode_u16(bytes: &[u8], big_endian: bool) -> Vec<u16> {
    decode(bytes, big_endian, u16::from_le_bytes, u16::from_be_bytes)
}

/// 32-bit unsigned samples from raw bytes in the given byte order.
pub(crate) fn decode_u32(bytes: &[u8], big_endian: bool) -> Vec<u32> {
    decode(bytes, big_endian, u32::from_le_bytes, u32::from_be_bytes)
}

/// 32-bit float samples from raw bytes in the given byte order.
pub(crate) fn decode_f32(bytes: &[u8], big_endian: bool) -> Vec<f32> {
    decode(bytes, big_endian, f32::from_le_bytes, f32::from_be_bytes)
}

/// Refuses allocations that cannot fit in the memory available now.
pub(crate) fn check_allocation(path: &Path, bytes: u64, what: &str) -> Result<()> {
    if let Some(available) = crate::shared::memory::available_bytes() {
        if bytes > available {
            return Err(Error::input(
                path,
                format!(
                    "{what} needs {:.2} GB but only {:.2} GB of memory is available",
                    bytes as f64 / 1e9,
                    available as f64 / 1e9
                ),
                "crop or downscale the volume first, or use a machine with more memory",
            ));
        }
    }
    Ok(())
}
