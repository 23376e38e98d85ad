//! NumPy `.npy` and `.npz` volumes.

use std::io::Read;
use std::path::Path;

use ndarray::{Array3, Ix3, OwnedRepr};
use ndarray_npy::{NpzReader, ReadNpyError, ReadNpyExt, ReadNpzError};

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

/// Reads the `.npy` header: the sample type and shape, checked before any data.
fn parse_header(path: &Path, head: &[u8], file_len: Option<u64>) -> Result<Dtype> {
    if !head.starts_with(b"\x93NUMPY") {
        return Err(Error::input(
            path,
            "not a NumPy .npy array (bad magic bytes)",
            FIX,
        ));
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
        if bytes > len {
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
    let mut npz = NpzReader::new(file)
        .map_err(|e| Error::input(path, format!("not a readable .npz archive: {e}"), FIX))?;
    let names = npz
        .names()
        .map_err(|e| Error::input(path, format!("cannot list the archive: {e}"), FIX))?;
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
    let problem = |e: ReadNpzError| match e {
        ReadNpzError::Npy(n) => npy_problem(&n),
        other => other.to_string(),
    };
    // The archive member's header says which type to read; try the three in turn.
    let data = if let Ok(a) = npz.by_name::<OwnedRepr<u16>, Ix3>(&name) {
        AnyVolume::U16(a)
    } else if let Ok(a) = npz.by_name::<OwnedRepr<u8>, Ix3>(&name) {
        AnyVolume::U8(a)
    } else {
        match npz.by_name::<OwnedRepr<f32>, Ix3>(&name) {
            Ok(a) => AnyVolume::F32(a),
            Err(e) => {
                return Err(Error::input(
                    path,
                    format!(
                        "array '{name}': {} (a 3D uint8, uint16 or float32 array is needed)",
                        problem(e)
                    ),
                    FIX,
                ))
            }
        }
    };
    Ok(Scan {
        data,
        voxel_size: None,
        path: path.to_path_buf(),
        format: "npz",
    })
}
