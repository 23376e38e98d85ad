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
                if !(v > 0.0 && v.is_finite()) {
                    return Err(Error::parameter(
                        format!("voxel size {v} mm is not a positive number"),
                        "pass --voxel-size with the scan's voxel edge in millimetres, e.g. --voxel-size 0.1",
                    ));
                }
                [v; 3]
            }
            (None, Some(s)) => s,
            (None, None) => {
                return Err(Error::input(
                    &self.path,
                    "the voxel size is unknown: the file carries no spacing metadata",
                    "pass --voxel-size MM with the voxel edge in millimetres",
                ))
            }
        };
        Ok(Grid::new(self.data.shape(), spacing))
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
            "pass --dims Z,Y,X --dtype u8|u16|f32 [--endian little|big]",
        )),
        _ => Err(Error::input(
            path,
            format!("unknown volume format '.{ext}'"),
            "give a .tif/.tiff stack, a folder of TIFF slices, .npy, .npz, or a raw file with --dims and --dtype",
        )),
    }
}

/// 16-bit samples from raw bytes in the given byte order.
pub(crate) fn decode_u16(bytes: &[u8], big_endian: bool) -> Vec<u16> {
    bytes
        .chunks_exact(2)
        .map(|c| {
            if big_endian {
                u16::from_be_bytes([c[0], c[1]])
            } else {
                u16::from_le_bytes([c[0], c[1]])
            }
        })
        .collect()
}

/// 32-bit float samples from raw bytes in the given byte order.
pub(crate) fn decode_f32(bytes: &[u8], big_endian: bool) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| {
            let b = [c[0], c[1], c[2], c[3]];
            if big_endian {
                f32::from_be_bytes(b)
            } else {
                f32::from_le_bytes(b)
            }
        })
        .collect()
}

/// Refuses allocations that cannot fit in the memory available now.
pub(crate) fn check_allocation(path: &Path, bytes: u64, what: &str) -> Result<()> {
    if let Some(available) = available_memory() {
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

fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Writes a file through a temporary name in the same folder, then renames it, so
/// that a failure never leaves a partial file under the final name.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    use std::io::Write;
    let tmp = temporary_path(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut writer = std::io::BufWriter::new(file);
        write(&mut writer)?;
        writer.flush()?;
        writer.get_ref().sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::output(path, e));
    }
    Ok(())
}

/// `dir/.name.tmp-PID`, next to the final file.
pub(crate) fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}
