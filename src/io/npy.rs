use std::path::Path;

use ndarray::Array3;
use ndarray_npy::{NpzReader, ReadNpyError, ReadNpyExt, ReadNpzError};

use super::{check_allocation, Scan};
use crate::error::{Error, Result};
use crate::model::AnyVolume;

const FIX: &str = "save a 3D array of uint8, uint16 or float32 in C order, e.g. numpy.save(path, vol.astype('uint16'))";

pub(super) fn read_npy_file(path: &Path) -> Result<Scan> {
    let open = || std::fs::File::open(path).map_err(|e| Error::input(path, format!("cannot open: {e}"), "check the file's permissions"));
    check_header(path)?;
    let data = if let Ok(a) = Array3::<u16>::read_npy(open()?) {
        AnyVolume::U16(a)
    } else if let Ok(a) = Array3::<u8>::read_npy(open()?) {
        AnyVolume::U8(a)
    } else {
        match Array3::<f32>::read_npy(open()?) {
            Ok(a) => AnyVolume::F32(a),
            Err(e) => return Err(Error::input(path, npy_problem(&e), FIX)),
        }
    };
    Ok(Scan { data, voxel_size: None, path: path.to_path_buf(), format: "npy" })
}

/// Reads the header to check the declared size against memory before reading data.
fn check_header(path: &Path) -> Result<()> {
    use std::io::Read;
    let mut head = vec![0u8; 4096];
    let mut f = std::fs::File::open(path).map_err(|e| Error::input(path, format!("cannot open: {e}"), "check the file's permissions"))?;
    let n = f.read(&mut head).unwrap_or(0);
    let text = String::from_utf8_lossy(&head[..n]);
    if !head.starts_with(b"\x93NUMPY") {
        return Err(Error::input(path, "not a NumPy .npy file (bad magic)", FIX));
    }
    if let Some(start) = text.find("'shape': (") {
        let rest = &text[start + 10..];
        let dims: Vec<u64> = rest[..rest.find(')').unwrap_or(0)]
            .split(',')
            .filter_map(|s| s.trim().parse().ok())
            .collect();
        let count: u64 = dims.iter().product();
        let file_len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        if dims.len() == 3 && count > file_len {
            return Err(Error::input(path, format!("header declares shape {dims:?} but the file has only {file_len} bytes: it is truncated"), "copy the file again"));
        }
        check_allocation(path, count.saturating_mul(4), "the volume")?;
    }
    Ok(())
}

fn npy_problem(e: &ReadNpyError) -> String {
    match e {
        ReadNpyError::WrongNdim(expected, actual) => format!("array has {actual} dimensions, expected {expected:?}"),
        ReadNpyError::WrongDescriptor(d) => format!("unsupported sample type {d}"),
        ReadNpyError::MissingData => "the file is truncated".into(),
        other => other.to_string(),
    }
}

pub(super) fn read_npz_file(path: &Path) -> Result<Scan> {
    let file = std::fs::File::open(path).map_err(|e| Error::input(path, format!("cannot open: {e}"), "check the file's permissions"))?;
    let mut npz = NpzReader::new(file).map_err(|e| Error::input(path, format!("not a readable .npz archive: {e}"), FIX))?;
    let names = npz.names().map_err(|e| Error::input(path, format!("cannot list the archive: {e}"), FIX))?;
    let name = match names.as_slice() {
        [only] => only.clone(),
        _ => names
            .iter()
            .find(|n| ["volume", "volume.npy", "arr_0", "arr_0.npy"].contains(&n.as_str()))
            .cloned()
            .ok_or_else(|| Error::input(path, format!("the archive holds several arrays ({}) and none is named 'volume' or 'arr_0'", names.join(", ")), "save the volume as the only array, or name it 'volume'"))?,
    };
    let problem = |e: ReadNpzError| match e {
        ReadNpzError::Npy(n) => npy_problem(&n),
        other => other.to_string(),
    };
    let data = if let Ok(a) = npz.by_name::<_, ndarray::Ix3>(&name) {
        AnyVolume::U16(a)
    } else if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<u8>, ndarray::Ix3>(&name) {
        AnyVolume::U8(a)
    } else {
        match npz.by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix3>(&name) {
            Ok(a) => AnyVolume::F32(a),
            Err(e) => return Err(Error::input(path, format!("array '{name}': {}", problem(e)), FIX)),
        }
    };
    Ok(Scan { data, voxel_size: None, path: path.to_path_buf(), format: "npz" })
}
