//! The C API (`cpp/capi/include/tomomesh.h`, generated from this module by cbindgen; the
//! C++ wrapper `tomomesh.hpp` sits on it). It wraps the same [`Job`] calls as the
//! command line, so no caller re-implements the order of stages.
//!
//! Conventions every function keeps:
//! - Handles are opaque, made by a `_new`/`_generate` function or a job run and freed
//!   by their `_free` function (which accepts NULL). Handles may be used from several
//!   threads at once; a job's configuration is copied when a run starts.
//! - Fallible functions return a [`TomomeshStatus`], whose values are the command
//!   line's exit codes. The message of a failure is kept per handle and per thread
//!   (`tomomesh_job_last_error`, `tomomesh_mesh_last_error`) and per thread for any
//!   call (`tomomesh_last_error`), until that thread's next call on the handle.
//! - No panic and no C++ exception crosses the boundary: both come back as a status
//!   (`TOMOMESH_STATUS_INTERNAL` for a panic). TetGen and CGAL run in a child process,
//!   so their crashes come back as `TOMOMESH_STATUS_BACKEND`.
//! - Arrays a handle returns are borrowed: valid, unchanged, until the handle is freed.
#![allow(unsafe_code)]

mod errors;
mod job;
mod mesh;
mod phantom;

pub use errors::{tomomesh_last_error, tomomesh_status_name, TomomeshStatus};
pub use job::{
    tomomesh_job_config_toml, tomomesh_job_free, tomomesh_job_last_error, tomomesh_job_load_config,
    tomomesh_job_mesh_file, tomomesh_job_mesh_volume, tomomesh_job_new, tomomesh_job_set,
    tomomesh_job_set_config_toml, tomomesh_job_set_progress, TomomeshJob, TomomeshProgressFn,
    TomomeshVolume, TOMOMESH_DTYPE_F32, TOMOMESH_DTYPE_U16, TOMOMESH_DTYPE_U8,
};
pub use mesh::{
    tomomesh_mesh_cohesive, tomomesh_mesh_free, tomomesh_mesh_last_error, tomomesh_mesh_region_id,
    tomomesh_mesh_regions, tomomesh_mesh_report_json, tomomesh_mesh_tag_id, tomomesh_mesh_tags,
    tomomesh_mesh_tets_i64, tomomesh_mesh_view, tomomesh_mesh_write, tomomesh_mesh_write_order,
    TomomeshCohesiveView, TomomeshMesh, TomomeshMeshView, TomomeshName,
};
pub use phantom::{
    tomomesh_phantom_free, tomomesh_phantom_generate, tomomesh_phantom_particles,
    tomomesh_phantom_volume, tomomesh_phantom_write, TomomeshPhantom,
};

use std::ffi::{c_char, CStr};

/// The version of the library, e.g. `"0.1.0"`; a static string.
#[no_mangle]
pub extern "C" fn tomomesh_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// Frees a string the library allocated for the caller (NULL is accepted).
///
/// # Safety
/// `text` is NULL or a string returned by a tomomesh function documented as
/// freed with this one, not freed before.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_string_free(text: *mut c_char) {
    if !text.is_null() {
        // SAFETY: the caller passes a string made by `CString::into_raw` below.
        drop(unsafe { std::ffi::CString::from_raw(text) });
    }
}

/// A C string argument as UTF-8, or the parameter error naming it.
///
/// # Safety
/// `text` is NULL or a NUL-terminated string.
unsafe fn text_arg<'a>(text: *const c_char, what: &str) -> crate::Result<&'a str> {
    if text.is_null() {
        return Err(crate::Error::parameter(
            format!("{what} is NULL"),
            format!("pass {what} as a NUL-terminated UTF-8 string"),
        ));
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract.
    unsafe { CStr::from_ptr(text) }.to_str().map_err(|_| {
        crate::Error::parameter(
            format!("{what} is not UTF-8"),
            format!("pass {what} encoded as UTF-8"),
        )
    })
}
