//! NumPy `.npy` and `.npz` volumes.

use std::io::Read;
use std::path::Path;

use ndarray::Array3;
use ndarray_npy::{ReadNpyError, ReadNpyExt};

use super::{check_allocation, Scan};
use crate::error::{Error, Result};
use crate::model::AnyVolume;

const FIX: &str =
    "save a 3D array of uint8, uint16 or float32, e.g. numpy.save(path, vol.astype('uint16'))";

#[derive(Clone, Copy)]
enum Dtype {
    U8,
    U16,
    F32,
}

/// Reads the `.npy` header: the sample type and shape, checked against the `len`
/// bytes the file (or archive member) holds before any data is allocated.
fn parse_header(path: &Path, head: &[u8], file_len: Option<u64>) -> Result<Dtype> {
    if !head.starts_with(b"\x93NUMPY") || head.len() < 10 {
        return Err(Error::input(
            path,
            "not a NumPy .npy array (bad magic bytes)",
            FIX,
        ));
    }
    // Version 1 has a 16-bit header length at byte 8, versions 2 and 3 a 32-bit one.
    let (header_len, header_start) = match head[6] {
        1 => (u64::from(u16::from_le_bytes([head[8], head[9]])), 10),
        2 | 3 if head.len() >= 12 => (
            u64::from(u32::from_le_bytes([head[8], head[9], head[10], head[11]])),
            12,
        ),
        v => {
            return Err(Error::input(
                path,
                format!("unsupported .npy format version {v}"),
                FIX,
            ))
        }
    };
    if let Some(len) = file_len {
        if header_start + header_len > len {
            return Err(Error::input(
                path,
                format!("the .npy header declares {header_len} bytes but the file has {len}: it is truncated or not an array"),
                "copy the file again",
            ));
        }
    }
    let text = String::from_utf8_lossy(head);
    let field = |key: &str| -> Option<String> {
        let start = text.find(&format!("'{key}':"))? + key.len() + 3;
        let rest = text[start..].trim_start();
        let end = if rest.starts_with('(') {
            rest.find(')')? + 1
        } else {
            rest.find([',', '}'])?
        };
        Some(rest[..end].trim().trim_matches('\'').to_string())
    };
    let descr =
        field("descr").ok_or_else(|| Error::input(path, "the .npy header has no 'descr'", FIX))?;
    let dtype = match descr.as_str() {
        "|u1" | "<u1" | "u1" => Dtype::U8,
        "<u2" => Dtype::U16,
        "<f4" => Dtype::F32,
        other => return Err(Error::input(path, format!("unsupported sample type '{other}' (tomomesh reads uint8, little-endian uint16 and float32)"), FIX)),
    };
    let shape = field("shape").unwrap_or_default();
    let dims: Vec<u64> = shape
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    if dims.len() != 3 {
        return Err(Error::input(
            path,
            format!(
                "the array has {} dimensions (shape {shape}), a volume needs 3",
                dims.len()
            ),
            FIX,
        ));
    }
    let bytes = dims
        .iter()
        .try_fold([1, 2, 4][dtype as usize], |n: u64, &d| n.checked_mul(d))
        .unwrap_or(u64::MAX);
    if let Some(len) = file_len {
        if bytes.saturating_add(header_start + header_len) > len {
            return Err(Error::input(path, format!("the header declares shape {shape} ({bytes} bytes of data) but the file has {len} bytes: it is truncated"), "copy the file again"));
        }
    }
    check_allocation(path, bytes, "the volume")?;
    Ok(dtype)
}

fn npy_problem(e: &ReadNpyError) -> String {
    match e {
        ReadNpyError::MissingData => "the file is truncated".into(),
        other => other.to_string(),
    }
}

pub(super) fn read_npy_file(path: &Path) -> Result<Scan> {
    let open = || {
        std::fs::File::open(path).map_err(|e| {
            Error::input(
                path,
                format!("cannot open: {e}"),
                "check the file's permissions",
            )
        })
    };
    let mut head = vec![0u8; 4096];
    let n = open()?.read(&mut head).unwrap_or(0);
    let dtype = parse_header(
        path,
        &head[..n],
        std::fs::metadata(path).ok().map(|m| m.len()),
    )?;
    let bad = |e: ReadNpyError| Error::input(path, npy_problem(&e), FIX);
    let data = match dtype {
        Dtype::U8 => AnyVolume::U8(Array3::<u8>::read_npy(open()?).map_err(bad)?),
        Dtype::U16 => AnyVolume::U16(Array3::<u16>::read_npy(open()?).map_err(bad)?),
        Dtype::F32 => AnyVolume::F32(Array3::<f32>::read_npy(open()?).map_err(bad)?),
    };
    Ok(Scan {
        data,
        voxel_size: None,
        path: path.to_path_buf(),
        format: "npy",
    })
}

pub(super) fn read_npz_file(path: &Path) -> Result<Scan> {
    let file = std::fs::File::open(path).map_err(|e| {
        Error::input(
            path,
            format!("cannot open: {e}"),
            "check the file's permissions",
        )
    })?;
    let not_npz = |e: zip::result::ZipError| {
        Error::input(path, format!("not a readable .npz archive: {e}"), FIX)
    };
    let mut archive = zip::ZipArchive::new(file).map_err(not_npz)?;
    let names: Vec<String> = archive.file_names().map(str::to_string).collect();
    let name = match names.as_slice() {
        [only] => only.clone(),
        _ => names
            .iter()
            .find(|n| ["volume", "volume.npy", "arr_0", "arr_0.npy"].contains(&n.as_str()))
            .cloned()
            .ok_or_else(|| {
                Error::input(path, format!("the archive holds several arrays ({}) and none is named 'volume' or 'arr_0'", names.join(", ")), "save the volume as the only array, or name it 'volume'")
            })?,
    };
    let member_len = member_size(path, &mut archive, &name)?;
    let mut head = Vec::new();
    archive
        .by_name(&name)
        .map_err(not_npz)?
        .take(4096)
        .read_to_end(&mut head)
        .map_err(|e| Error::input(path, format!("array '{name}': {e}"), FIX))?;
    let dtype = parse_header(path, &head, Some(member_len))?;
    let member = archive.by_name(&name).map_err(not_npz)?;
    let bad =
        |e: ReadNpyError| Error::input(path, format!("array '{name}': {}", npy_problem(&e)), FIX);
    let data = match dtype {
        Dtype::U8 => AnyVolume::U8(Array3::<u8>::read_npy(member).map_err(bad)?),
        Dtype::U16 => AnyVolume::U16(Array3::<u16>::read_npy(member).map_err(bad)?),
        Dtype::F32 => AnyVolume::F32(Array3::<f32>::read_npy(member).map_err(bad)?),
    };
    Ok(Scan {
        data,
        voxel_size: None,
        path: path.to_path_buf(),
        format: "npz",
    })
}

/// The bytes an archive member declares it holds, refused where that is more than
/// its compression could give (deflate expands at most about 1 032 times).
fn member_size(
    path: &Path,
    archive: &mut zip::ZipArchive<std::fs::File>,
    name: &str,
) -> Result<u64> {
    let member = archive
        .by_name(name)
        .map_err(|e| Error::input(path, format!("not a readable .npz archive: {e}"), FIX))?;
    let stored = member.compressed_size();
    let declared = member.size();
    let most = match member.compression() {
        zip::CompressionMethod::Stored => stored,
        _ => stored.saturating_mul(1100).saturating_add(1024),
    };
    if declared > most {
        return Err(Error::input(
            path,
            format!("array '{name}' declares {declared} bytes in {stored} stored: the archive is corrupted"),
            "copy the file again",
        ));
    }
    Ok(declared)
}
