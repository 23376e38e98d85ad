//! Raw volumes: dimensions, sample type, byte order and header size from the user,
//! checked against the file size.

use std::io::Read;
use std::path::Path;

use ndarray::Array3;

use super::{check_allocation, Scan};
use crate::error::{Error, Result};
use crate::model::AnyVolume;

/// Byte order of a raw file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

/// How to interpret a raw file: `dims` as `[z, y, x]`, `dtype` one of u8, u16, f32.
#[derive(Debug, Clone)]
pub struct RawSpec {
    pub dims: [usize; 3],
    pub dtype: String,
    pub endian: Endian,
    /// Bytes to skip at the start of the file.
    pub header_bytes: u64,
}

/// Bytes read and decoded at a time: the file's bytes are never all in memory
/// beside its samples.
const CHUNK_BYTES: usize = 8 << 20;

/// `count` samples of `size` bytes each, read a chunk at a time and decoded by
/// `decode` into one buffer.
fn read_samples<T>(
    reader: &mut impl Read,
    count: usize,
    size: usize,
    decode: impl Fn(&[u8]) -> Vec<T>,
) -> std::io::Result<Vec<T>> {
    let mut samples = Vec::with_capacity(count);
    let mut chunk = vec![0u8; CHUNK_BYTES];
    while samples.len() < count {
        let bytes = (count - samples.len()).min(CHUNK_BYTES / size) * size;
        reader.read_exact(&mut chunk[..bytes])?;
        samples.extend(decode(&chunk[..bytes]));
    }
    Ok(samples)
}

pub(super) fn read_raw(path: &Path, spec: &RawSpec) -> Result<Scan> {
    let bytes_per_sample = match spec.dtype.as_str() {
        "u8" => 1,
        "u16" => 2,
        "f32" => 4,
        other => {
            return Err(Error::input(
                path,
                format!("unsupported raw sample type '{other}'"),
                "give `dtype` u8, u16 or f32 (convert other types first)",
            ))
        }
    };
    let [nz, ny, nx] = spec.dims;
    let count = (nz as u64)
        .checked_mul(ny as u64)
        .and_then(|n| n.checked_mul(nx as u64))
        .filter(|&n| n > 0)
        .ok_or_else(|| {
            Error::input(
                path,
                format!("dimensions {nz},{ny},{nx} are empty or too large"),
                "give `dims` Z,Y,X with positive sizes",
            )
        })?;
    let data_bytes = count.checked_mul(bytes_per_sample);
    let Some(expected) = data_bytes.and_then(|n| n.checked_add(spec.header_bytes)) else {
        return Err(Error::input(
            path,
            format!(
                "dimensions {nz},{ny},{nx} of `dtype` {} with a header of {} bytes are larger than any file",
                spec.dtype, spec.header_bytes
            ),
            "check `dims` (order Z,Y,X), `dtype` and `header_bytes`",
        ));
    };
    let actual = std::fs::metadata(path)
        .map_err(|e| {
            Error::input(
                path,
                format!("cannot read: {e}"),
                "check the file's permissions",
            )
        })?
        .len();
    if actual != expected {
        return Err(Error::input(
            path,
            format!(
                "file is {actual} bytes but `dims` {nz},{ny},{nx} and `dtype` {} need {expected} bytes",
                spec.dtype
            ),
            "check `dims` (order Z,Y,X), `dtype` and `header_bytes`",
        ));
    }
    check_allocation(path, count * bytes_per_sample, "the volume")?;
    let mut file = std::fs::File::open(path).map_err(|e| {
        Error::input(
            path,
            format!("cannot open: {e}"),
            "check the file's permissions",
        )
    })?;
    let mut skip = vec![0u8; spec.header_bytes as usize];
    file.read_exact(&mut skip).map_err(|e| {
        Error::input(
            path,
            format!("cannot read the header: {e}"),
            "check the header size",
        )
    })?;
    let big = spec.endian == Endian::Big;
    let count = count as usize;
    let incomplete = |e: std::io::Error| {
        Error::input(
            path,
            format!("cannot read the data: {e}"),
            "check that the file is complete",
        )
    };
    let shape = (nz, ny, nx);
    let mut reader = std::io::BufReader::with_capacity(CHUNK_BYTES, file);
    let data = match bytes_per_sample {
        1 => {
            let mut buf = vec![0u8; count];
            reader.read_exact(&mut buf).map_err(incomplete)?;
            AnyVolume::U8(Array3::from_shape_vec(shape, buf).expect("size checked"))
        }
        2 => {
            let samples = read_samples(&mut reader, count, 2, |b| super::decode_u16(b, big))
                .map_err(incomplete)?;
            AnyVolume::U16(Array3::from_shape_vec(shape, samples).expect("size checked"))
        }
        _ => {
            let samples = read_samples(&mut reader, count, 4, |b| super::decode_f32(b, big))
                .map_err(incomplete)?;
            AnyVolume::F32(Array3::from_shape_vec(shape, samples).expect("size checked"))
        }
    };
    Ok(Scan {
        data,
        voxel_size: None,
        path: path.to_path_buf(),
        format: "raw",
    })
}
