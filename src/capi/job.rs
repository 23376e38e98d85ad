//! The job handle: a configuration (the job file's keys), a progress callback, and
//! runs on a volume in memory or a scan file.

use std::ffi::{c_char, c_void, CString};
use std::path::Path;
use std::sync::{Arc, Mutex};

use ndarray::Array3;

use super::errors::{guarded, no_panic, null_handle, ErrorSlot, TomomeshStatus};
use super::mesh::TomomeshMesh;
use super::text_arg;
use crate::error::{Error, Result};
use crate::model::{Grid, Volume};
use crate::pipeline::{Job, JobConfig, Progress, ScanSource};

/// Sample types of [`TomomeshVolume::dtype`].
pub const TOMOMESH_DTYPE_U8: u32 = 1;
pub const TOMOMESH_DTYPE_U16: u32 = 2;
pub const TOMOMESH_DTYPE_F32: u32 = 3;

/// A grey volume in the caller's memory, read during the call only (copied).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct TomomeshVolume {
    /// `TOMOMESH_DTYPE_U8`, `TOMOMESH_DTYPE_U16` or `TOMOMESH_DTYPE_F32`.
    pub dtype: u32,
    /// `dims[0] * dims[1] * dims[2]` samples, C order: x varies fastest, then y, then z
    /// (slice z of a TIFF stack is the block `data + z * dims[1] * dims[2]`).
    pub data: *const c_void,
    /// Sizes `(z, y, x)` in voxels.
    pub dims: [usize; 3],
    /// Voxel edges `(x, y, z)` in mm, each > 0.
    pub spacing: [f64; 3],
    /// World position `(x, y, z)` in mm of voxel (0, 0, 0)'s centre.
    pub origin: [f64; 3],
}

/// Told as each stage of a run ends, on the thread that runs the job: `stage` is its
/// name (valid during the call), `fraction` the share of the job done (0..1, from
/// typical stage times). Return true to go on, false to cancel: the run then returns
/// `TOMOMESH_STATUS_CANCELLED` before the next stage. While TetGen works it is also
/// called about every 0.2 s, with that stage's name and the fraction done before it;
/// false then stops TetGen at once (its process is killed). It must not unwind (a C++
/// callback catches its exceptions).
pub type TomomeshProgressFn =
    Option<extern "C" fn(user_data: *mut c_void, stage: *const c_char, fraction: f64) -> bool>;

#[derive(Clone, Copy)]
struct Callback {
    function: extern "C" fn(*mut c_void, *const c_char, f64) -> bool,
    user_data: *mut c_void,
}

// SAFETY: the caller's contract (tomomesh_job_set_progress) is that the callback and
// its user data may be used from the threads that run the job.
unsafe impl Send for Callback {}
unsafe impl Sync for Callback {}

impl Progress for Callback {
    fn stage_done(&self, stage: &str, fraction: f64) -> bool {
        let stage = CString::new(stage).unwrap_or_default();
        (self.function)(self.user_data, stage.as_ptr(), fraction)
    }

    fn running(&self, stage: &str, fraction: f64) -> bool {
        self.stage_done(stage, fraction)
    }
}

/// A job: its configuration and progress callback. Thread-safe.
pub struct TomomeshJob {
    config: Mutex<JobConfig>,
    progress: Mutex<Option<Callback>>,
    errors: ErrorSlot,
}

impl TomomeshJob {
    /// The job to run now: a copy of the configuration, with the callback.
    fn job(&self) -> Result<Job> {
        let config = self
            .config
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone();
        let job = Job::new(config)?;
        Ok(
            match *self.progress.lock().unwrap_or_else(|p| p.into_inner()) {
                Some(callback) => job.with_progress(Arc::new(callback)),
                None => job,
            },
        )
    }

    fn update(&self, f: impl FnOnce(&mut JobConfig) -> Result<()>) -> Result<()> {
        let mut config = self.config.lock().unwrap_or_else(|p| p.into_inner());
        let mut changed = config.clone();
        f(&mut changed)?;
        *config = changed;
        Ok(())
    }
}

/// Runs `f` on the handle behind `job` under the guard (its failure recorded on the
/// handle), or says that the handle is NULL.
///
/// # Safety
/// `job` is NULL or a live handle.
unsafe fn with_job(
    job: *const TomomeshJob,
    f: impl FnOnce(&TomomeshJob) -> Result<()>,
) -> TomomeshStatus {
    // SAFETY: a live handle made by tomomesh_job_new, by the caller's contract.
    match unsafe { job.as_ref() } {
        Some(job) => guarded(Some(&job.errors), || f(job)),
        None => null_handle("job", "tomomesh_job_new"),
    }
}

/// A new job with every parameter at its default (`tomomesh config` prints them).
/// Never NULL. Free it with `tomomesh_job_free`.
#[no_mangle]
pub extern "C" fn tomomesh_job_new() -> *mut TomomeshJob {
    Box::into_raw(Box::new(TomomeshJob {
        config: Mutex::new(JobConfig::default()),
        progress: Mutex::new(None),
        errors: ErrorSlot::default(),
    }))
}

/// Frees a job (NULL is accepted). Meshes it made stay valid.
///
/// # Safety
/// `job` is NULL or a handle from `tomomesh_job_new`, not freed before and not in
/// use by another thread.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_free(job: *mut TomomeshJob) {
    if !job.is_null() {
        // SAFETY: made by Box::into_raw in tomomesh_job_new, freed once.
        drop(unsafe { Box::from_raw(job) });
    }
}

/// The calling thread's last failure on `job`, or NULL when that thread's last call
/// on it succeeded. Valid until the thread's next call on `job`.
///
/// # Safety
/// `job` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_last_error(job: *const TomomeshJob) -> *const c_char {
    // SAFETY: NULL or live, by the caller's contract.
    match unsafe { job.as_ref() } {
        Some(job) => job.errors.get(),
        None => std::ptr::null(),
    }
}

/// Replaces the whole configuration with a job file (TOML, the layout `tomomesh
/// config` prints; missing keys take their defaults, unknown keys are refused).
///
/// # Safety
/// `job` is NULL or a live handle; `path` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_load_config(
    job: *mut TomomeshJob,
    path: *const c_char,
) -> TomomeshStatus {
    let run = |job: &TomomeshJob| {
        // SAFETY: NULL or NUL-terminated, by the caller's contract.
        let path = unsafe { text_arg(path, "the job file path") }?;
        let config = JobConfig::from_file(Path::new(path))?;
        job.update(|c| {
            *c = config;
            Ok(())
        })
    };
    // SAFETY: `job` is NULL or live, by the caller's contract.
    unsafe { with_job(job, run) }
}

/// Replaces the whole configuration with TOML text in the job file's layout.
///
/// # Safety
/// `job` is NULL or a live handle; `toml` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_set_config_toml(
    job: *mut TomomeshJob,
    toml: *const c_char,
) -> TomomeshStatus {
    let run = |job: &TomomeshJob| {
        // SAFETY: NULL or NUL-terminated, by the caller's contract.
        let text = unsafe { text_arg(toml, "the configuration") }?;
        let config = JobConfig::from_toml(text)?;
        job.update(|c| {
            *c = config;
            Ok(())
        })
    };
    // SAFETY: `job` is NULL or live, by the caller's contract.
    unsafe { with_job(job, run) }
}

/// Sets one parameter: `key` dotted as `tomomesh config` prints it
/// (`"labelling.sieve_radius_mm"`), `value` a TOML value (`"1.5"`, `"true"`,
/// `"\"otsu\""`). A key that does not exist or a value of the wrong type is refused
/// and the configuration stays as it was.
///
/// # Safety
/// `job` is NULL or a live handle; `key` and `value` are NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_set(
    job: *mut TomomeshJob,
    key: *const c_char,
    value: *const c_char,
) -> TomomeshStatus {
    let run = |job: &TomomeshJob| {
        // SAFETY: NULL or NUL-terminated, by the caller's contract.
        let (key, value) = unsafe { (text_arg(key, "the key")?, text_arg(value, "the value")?) };
        job.update(|c| c.set(key, value))
    };
    // SAFETY: `job` is NULL or live, by the caller's contract.
    unsafe { with_job(job, run) }
}

/// The configuration as TOML, every key with its value; free it with
/// `tomomesh_string_free`. NULL when `job` is NULL.
///
/// # Safety
/// `job` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_config_toml(job: *const TomomeshJob) -> *mut c_char {
    // SAFETY: NULL or live, by the caller's contract.
    let Some(job) = (unsafe { job.as_ref() }) else {
        return std::ptr::null_mut();
    };
    no_panic(std::ptr::null_mut(), || {
        let text = job
            .config
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .to_toml();
        CString::new(text).map_or(std::ptr::null_mut(), CString::into_raw)
    })
}

/// Sets (or with `callback` NULL, removes) the progress callback of later runs.
/// `user_data` is passed back as is; the callback may run on any thread that runs
/// this job.
///
/// # Safety
/// `job` is NULL or a live handle; `callback` and `user_data` stay usable from
/// those threads while runs of the job can call them.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_set_progress(
    job: *mut TomomeshJob,
    callback: TomomeshProgressFn,
    user_data: *mut c_void,
) -> TomomeshStatus {
    let run = |job: &TomomeshJob| {
        *job.progress.lock().unwrap_or_else(|p| p.into_inner()) =
            callback.map(|function| Callback {
                function,
                user_data,
            });
        Ok(())
    };
    // SAFETY: `job` is NULL or live, by the caller's contract.
    unsafe { with_job(job, run) }
}

/// The whole job on a volume in memory: sample, labels, surfaces, tets. On success
/// `*mesh` is a new mesh handle (free it with `tomomesh_mesh_free`); on failure it is
/// set to NULL.
///
/// # Safety
/// `job` is NULL or a live handle; `volume` is NULL or points to a volume whose
/// `data` holds the samples its `dims` and `dtype` say; `mesh` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_mesh_volume(
    job: *mut TomomeshJob,
    volume: *const TomomeshVolume,
    mesh: *mut *mut TomomeshMesh,
) -> TomomeshStatus {
    let run = |job: &TomomeshJob| {
        let out = out_arg(mesh)?;
        // SAFETY: NULL or a valid volume description, by the caller's contract.
        let volume = unsafe { volume.as_ref() }.ok_or_else(|| {
            Error::parameter(
                "the volume is NULL",
                "pass a TomomeshVolume describing the scan",
            )
        })?;
        // SAFETY: the samples are there, by the caller's contract.
        let grey = unsafe { grey_volume(volume) }?;
        let output = job.job()?.run_owned(grey)?;
        // SAFETY: `out` is writable (checked non-NULL by out_arg).
        unsafe { *out = Box::into_raw(Box::new(TomomeshMesh::new(output)?)) };
        Ok(())
    };
    // SAFETY: `job` is NULL or live, by the caller's contract.
    unsafe { with_job(job, run) }
}

/// The whole job on a scan file (TIFF stack or folder, npy, npz, vti; a raw file
/// has no layout to read: read it yourself and pass a `TomomeshVolume`).
/// `voxel_size_mm` > 0 wins over the file's metadata; 0 takes the metadata (an
/// error when the file has none). On success `*mesh` is a new mesh handle; on
/// failure it is set to NULL.
///
/// # Safety
/// `job` is NULL or a live handle; `path` is NULL or NUL-terminated; `mesh` is NULL
/// or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_job_mesh_file(
    job: *mut TomomeshJob,
    path: *const c_char,
    voxel_size_mm: f64,
    mesh: *mut *mut TomomeshMesh,
) -> TomomeshStatus {
    let run = |job: &TomomeshJob| {
        let out = out_arg(mesh)?;
        // SAFETY: NULL or NUL-terminated, by the caller's contract.
        let path = unsafe { text_arg(path, "the scan path") }?;
        if !(voxel_size_mm >= 0.0 && voxel_size_mm.is_finite()) {
            return Err(Error::parameter(
                format!("voxel size {voxel_size_mm} mm is not a length"),
                "pass the voxel edge in mm, or 0 to take it from the file's metadata",
            ));
        }
        let mut scan = ScanSource::new(path);
        scan.voxel_size = (voxel_size_mm > 0.0).then_some(voxel_size_mm);
        let output = job.job()?.mesh_scan(&scan)?;
        // SAFETY: `out` is writable (checked non-NULL by out_arg).
        unsafe { *out = Box::into_raw(Box::new(TomomeshMesh::new(output)?)) };
        Ok(())
    };
    // SAFETY: `job` is NULL or live, by the caller's contract.
    unsafe { with_job(job, run) }
}

/// The output argument, set to NULL until a result is there.
fn out_arg(mesh: *mut *mut TomomeshMesh) -> Result<*mut *mut TomomeshMesh> {
    if mesh.is_null() {
        return Err(Error::parameter(
            "the output argument is NULL",
            "pass the address of a TomomeshMesh pointer",
        ));
    }
    // SAFETY: non-NULL and writable by the caller's contract.
    unsafe { *mesh = std::ptr::null_mut() };
    Ok(mesh)
}

/// The caller's samples as an f32 volume on its grid, checked.
///
/// # Safety
/// `volume.data` holds the samples `dims` and `dtype` say.
unsafe fn grey_volume(volume: &TomomeshVolume) -> Result<Volume<f32>> {
    let bad = |problem: String, fix: &str| Error::parameter(problem, fix);
    let [nz, ny, nx] = volume.dims;
    let count = nz
        .checked_mul(ny)
        .and_then(|n| n.checked_mul(nx))
        .filter(|&n| n > 0)
        .ok_or_else(|| {
            bad(
                format!(
                    "volume dims (z, y, x) = {:?} hold no voxels or overflow",
                    volume.dims
                ),
                "give three sizes of at least 1 whose product fits in memory",
            )
        })?;
    if volume.data.is_null() {
        return Err(bad(
            "the volume's data is NULL".into(),
            "point `data` at the samples",
        ));
    }
    if volume
        .spacing
        .iter()
        .any(|s| !crate::io::VOXEL_SIZES_MM.contains(s))
        || volume.origin.iter().any(|o| !o.is_finite())
    {
        return Err(bad(
            format!(
                "voxel spacing {:?} / origin {:?} mm is not usable",
                volume.spacing, volume.origin
            ),
            "give spacing (x, y, z) in mm, from 1e-6 to 1000, and a finite origin",
        ));
    }
    let samples: Vec<f32> = match volume.dtype {
        // SAFETY: `count` samples of the type are at `data`, by the caller's contract.
        TOMOMESH_DTYPE_U8 => unsafe { std::slice::from_raw_parts(volume.data.cast::<u8>(), count) }
            .iter()
            .map(|&v| f32::from(v))
            .collect(),
        // SAFETY: as above.
        TOMOMESH_DTYPE_U16 => {
            unsafe { std::slice::from_raw_parts(volume.data.cast::<u16>(), count) }
                .iter()
                .map(|&v| f32::from(v))
                .collect()
        }
        TOMOMESH_DTYPE_F32 => {
            // SAFETY: as above.
            let data = unsafe { std::slice::from_raw_parts(volume.data.cast::<f32>(), count) };
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    format!(
                        "the volume holds a non-finite sample ({}) at index {i}",
                        data[i]
                    ),
                    "replace NaN and infinite samples (e.g. by the air value) before meshing",
                ));
            }
            data.to_vec()
        }
        other => {
            return Err(bad(
                format!("volume dtype {other} is not a sample type"),
                "use TOMOMESH_DTYPE_U8 (1), TOMOMESH_DTYPE_U16 (2) or TOMOMESH_DTYPE_F32 (3)",
            ))
        }
    };
    let data = Array3::from_shape_vec((nz, ny, nx), samples)
        .map_err(|e| Error::internal(format!("volume shape: {e}")))?;
    let mut grid = Grid::new(volume.dims, volume.spacing);
    grid.origin = volume.origin;
    Ok(Volume::new(grid, data))
}
