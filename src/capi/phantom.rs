//! Synthetic concrete scans (the demo's phantom), for examples and tests of callers:
//! a scan in memory to mesh, and its truth.

use std::ffi::c_char;
use std::path::Path;

use super::errors::{guarded, no_panic, TomomeshStatus};
use super::job::{TomomeshVolume, TOMOMESH_DTYPE_U16};
use super::text_arg;
use crate::error::Error;
use crate::phantom::{Phantom, PhantomOptions};

/// A phantom scan (16-bit grey values) with its ground truth.
pub struct TomomeshPhantom {
    phantom: Phantom,
}

/// Makes a phantom: a `size`^3 scan (at least 32) of a concrete cylinder about 40 mm
/// across, neutron contrast (aggregates dark) or with `xray` x-ray contrast
/// (aggregates bright). On success `*phantom` is a new handle (free it with
/// `tomomesh_phantom_free`); on failure it is NULL and `tomomesh_last_error` says why.
///
/// # Safety
/// `phantom` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_phantom_generate(
    size: usize,
    seed: u64,
    xray: bool,
    phantom: *mut *mut TomomeshPhantom,
) -> TomomeshStatus {
    guarded(None, || {
        if phantom.is_null() {
            return Err(Error::parameter(
                "the output argument is NULL",
                "pass the address of a TomomeshPhantom pointer",
            ));
        }
        // SAFETY: non-NULL and writable, by the caller's contract.
        unsafe { *phantom = std::ptr::null_mut() };
        let made = crate::phantom::generate(&PhantomOptions {
            size,
            seed,
            xray,
            ..PhantomOptions::default()
        })?;
        // SAFETY: as above.
        unsafe { *phantom = Box::into_raw(Box::new(TomomeshPhantom { phantom: made })) };
        Ok(())
    })
}

/// Frees a phantom (NULL is accepted).
///
/// # Safety
/// `phantom` is NULL or a handle from `tomomesh_phantom_generate`, not freed before.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_phantom_free(phantom: *mut TomomeshPhantom) {
    if !phantom.is_null() {
        // SAFETY: made by Box::into_raw in tomomesh_phantom_generate, freed once.
        drop(unsafe { Box::from_raw(phantom) });
    }
}

/// The phantom's scan as a volume (u16 samples, borrowed until the phantom is
/// freed), ready for `tomomesh_job_mesh_volume`. All zero when `phantom` is NULL.
///
/// # Safety
/// `phantom` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_phantom_volume(
    phantom: *const TomomeshPhantom,
) -> TomomeshVolume {
    // SAFETY: NULL or live, by the caller's contract.
    let empty = TomomeshVolume {
        dtype: 0,
        data: std::ptr::null(),
        dims: [0; 3],
        spacing: [0.0; 3],
        origin: [0.0; 3],
    };
    let Some(p) = (unsafe { phantom.as_ref() }) else {
        return empty;
    };
    no_panic(empty, || {
        let scan = &p.phantom.scan;
        TomomeshVolume {
            dtype: TOMOMESH_DTYPE_U16,
            // The array is in standard (C) order: made so by the phantom's renderer.
            data: scan
                .data
                .as_slice()
                .map_or(std::ptr::null(), |s| s.as_ptr())
                .cast(),
            dims: scan.grid.shape,
            spacing: scan.grid.spacing,
            origin: scan.grid.origin,
        }
    })
}

/// The number of aggregates the phantom holds: all of them, or with `above_sieve`
/// those above its sieve radius (`sieve_radius_mm` of `truth.json`). 0 for NULL.
///
/// # Safety
/// `phantom` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_phantom_particles(
    phantom: *const TomomeshPhantom,
    above_sieve: bool,
) -> usize {
    // SAFETY: NULL or live, by the caller's contract.
    unsafe { phantom.as_ref() }.map_or(0, |p| {
        let aggregates = &p.phantom.truth.aggregates;
        aggregates
            .iter()
            .filter(|a| a.above_sieve || !above_sieve)
            .count()
    })
}

/// Writes the phantom into the folder `dir` as `tomomesh phantom` does (`scan.tif`
/// with its voxel size, `truth_labels.tif`, `truth.json`).
///
/// # Safety
/// `phantom` is NULL or a live handle; `dir` is NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_phantom_write(
    phantom: *const TomomeshPhantom,
    dir: *const c_char,
) -> TomomeshStatus {
    guarded(None, || {
        // SAFETY: NULL or live, by the caller's contract.
        let p = unsafe { phantom.as_ref() }.ok_or_else(|| {
            Error::parameter(
                "the phantom handle is NULL",
                "pass a handle made by tomomesh_phantom_generate",
            )
        })?;
        // SAFETY: NULL or NUL-terminated, by the caller's contract.
        let dir = unsafe { text_arg(dir, "the folder") }?;
        crate::pipeline::write_phantom(&p.phantom, Path::new(dir)).map(|_| ())
    })
}
