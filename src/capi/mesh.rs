//! The mesh handle: a job's tet mesh with its region and tag tables and its JSON
//! report, as borrowed arrays, and writers for every mesh format.

use std::ffi::{c_char, CStr, CString};
use std::path::Path;
use std::sync::OnceLock;

use super::errors::{guarded, no_panic, null_handle, ErrorSlot, TomomeshStatus};
use super::text_arg;
use crate::error::{Error, Result};
use crate::export::{split_for_cohesive, CohesiveFaces, CohesiveSplit, MeshFormat};
use crate::model::TetMesh;
use crate::pipeline::MeshOutput;

/// An id and its name, as the region and tag tables hold them. `name` is valid until
/// the mesh is freed.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct TomomeshName {
    pub id: i32,
    pub name: *const c_char,
}

/// The arrays of a mesh, borrowed: valid and unchanged until the mesh is freed.
/// Indices are 0-based; node, tet and face `i` start at `3i`, `nodes_per_tet * i` and
/// `3i`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct TomomeshMeshView {
    pub n_nodes: usize,
    /// `3 * n_nodes` coordinates `x, y, z` in mm.
    pub nodes: *const f64,
    pub n_tets: usize,
    /// 4 (linear tets).
    pub nodes_per_tet: usize,
    /// `nodes_per_tet * n_tets` node indices, each tet positively oriented:
    /// `(b - a) . ((c - a) x (d - a)) > 0`.
    pub tets: *const i32,
    /// `n_tets` region ids (1 matrix, 2.. particles; see `tomomesh_mesh_regions`).
    pub tet_region: *const i32,
    pub n_faces: usize,
    /// `3 * n_faces` node indices of the boundary and interface triangles.
    pub faces: *const i32,
    /// `n_faces` face tag ids (see `tomomesh_mesh_tags`): a face on the sample
    /// surface has the id of `top`, `bottom` or `lateral`, whatever region is
    /// behind it.
    pub face_tag: *const i32,
    /// `n_faces` ids of each face's own tag: the same as `face_tag`, but
    /// `particle_<l>_cut_top` (`_bottom`, `_lateral`) where the sample surface
    /// cuts particle `l`.
    pub face_patch: *const i32,
}

/// The mesh split for cohesive elements (see `tomomesh_mesh_cohesive`), borrowed:
/// valid and unchanged until the mesh is freed. Indices are 0-based.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct TomomeshCohesiveView {
    /// The mesh's nodes, then the copies: `3 * n_nodes` coordinates in mm.
    pub n_nodes: usize,
    pub nodes: *const f64,
    /// `n_nodes` indices of the mesh node each node is (a copy's original).
    pub node_original: *const i32,
    /// `4 * n_tets` node indices: the mesh's tets (same order, regions and
    /// orientation as the view's), each on its own region's copies.
    pub n_tets: usize,
    pub tets: *const i32,
    /// `6 * n_wedges` node indices: nodes 0-2 on the lower region's side, ordered
    /// so that their normal points to the higher region, 3-5 the same points'
    /// copies on the other side (Abaqus `COH3D6` order).
    pub n_wedges: usize,
    pub wedges: *const i32,
    /// `n_wedges` face tag ids (`interface_<l>`, `contact_<a>_<b>`).
    pub wedge_tag: *const i32,
}

/// A tet mesh made by a job run. Immutable, so thread-safe.
pub struct TomomeshMesh {
    mesh: TetMesh,
    /// The group of each face (`face_tag` of the view).
    face_group: Vec<u32>,
    tets_i64: OnceLock<Vec<i64>>,
    /// The cohesive splits made so far: interfaces, contacts, all.
    cohesive: [OnceLock<CohesiveSplit>; 3],
    /// Owned names; `regions` and `tags` point into them.
    _names: Vec<CString>,
    regions: Vec<TomomeshName>,
    tags: Vec<TomomeshName>,
    report_json: CString,
    errors: ErrorSlot,
}

// SAFETY: the raw pointers in `regions` and `tags` point into `_names`, which the
// handle owns and never changes; everything else is Send + Sync.
unsafe impl Send for TomomeshMesh {}
unsafe impl Sync for TomomeshMesh {}

impl TomomeshMesh {
    pub(crate) fn new(output: MeshOutput) -> Result<TomomeshMesh> {
        let MeshOutput { mesh, summary, .. } = output;
        if mesh.points.len() > i32::MAX as usize || mesh.tets.len() > i32::MAX as usize {
            return Err(Error::parameter(
                format!(
                    "the mesh has {} nodes and {} tets, beyond 32-bit indices",
                    mesh.points.len(),
                    mesh.tets.len()
                ),
                "coarsen it (`surface.remesh.edge_length_mm`, `downscale`) or write it to a file",
            ));
        }
        let json = serde_json::to_string_pretty(&summary)
            .map_err(|e| Error::internal(format!("the report does not serialise: {e}")))?;
        let report_json = CString::new(json)
            .map_err(|e| Error::internal(format!("the report holds a NUL: {e}")))?;
        let mut names = Vec::new();
        let mut table = |entries: &[(u32, String)]| -> Result<Vec<TomomeshName>> {
            entries
                .iter()
                .map(|(id, name)| {
                    let name = CString::new(name.as_str())
                        .map_err(|e| Error::internal(format!("a name holds a NUL: {e}")))?;
                    let entry = TomomeshName {
                        id: *id as i32,
                        // The heap buffer stays put when the CString moves into `names`.
                        name: name.as_ptr(),
                    };
                    names.push(name);
                    Ok(entry)
                })
                .collect()
        };
        let regions = table(&mesh.tags.regions)?;
        let tags = table(&mesh.tags.faces)?;
        let face_group = mesh
            .face_tag
            .iter()
            .map(|&t| mesh.tags.group_of(t))
            .collect();
        Ok(TomomeshMesh {
            face_group,
            mesh,
            tets_i64: OnceLock::new(),
            cohesive: Default::default(),
            _names: names,
            regions,
            tags,
            report_json,
            errors: ErrorSlot::default(),
        })
    }

    fn view(&self) -> TomomeshMeshView {
        let m = &self.mesh;
        // u32 indices below 2^31 (checked in `new`) are the same bits as i32, and
        // `[u32; N]` arrays are contiguous: the arrays are lent as they are.
        TomomeshMeshView {
            n_nodes: m.points.len(),
            nodes: m.points.as_ptr().cast(),
            n_tets: m.tets.len(),
            nodes_per_tet: 4,
            tets: m.tets.as_ptr().cast(),
            tet_region: m.tet_region.as_ptr().cast(),
            n_faces: m.faces.len(),
            faces: m.faces.as_ptr().cast(),
            face_tag: self.face_group.as_ptr().cast(),
            face_patch: m.face_tag.as_ptr().cast(),
        }
    }
}

/// # Safety
/// `mesh` is NULL or a live handle.
unsafe fn handle<'a>(mesh: *const TomomeshMesh) -> Option<&'a TomomeshMesh> {
    // SAFETY: a live handle made by a job run, by the caller's contract.
    unsafe { mesh.as_ref() }
}

/// Runs `f` on the handle behind `mesh` under the guard, or says that it is NULL.
///
/// # Safety
/// `mesh` is NULL or a live handle.
unsafe fn with_mesh(
    mesh: *const TomomeshMesh,
    f: impl FnOnce(&TomomeshMesh) -> Result<()>,
) -> TomomeshStatus {
    // SAFETY: by the caller's contract.
    match unsafe { handle(mesh) } {
        Some(mesh) => guarded(Some(&mesh.errors), || f(mesh)),
        None => null_handle("mesh", "tomomesh_job_mesh_volume or tomomesh_job_mesh_file"),
    }
}

/// Frees a mesh (NULL is accepted); its arrays and names go with it.
///
/// # Safety
/// `mesh` is NULL or a handle from a job run, not freed before and not in use by
/// another thread.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_free(mesh: *mut TomomeshMesh) {
    if !mesh.is_null() {
        // SAFETY: made by Box::into_raw in a job run, freed once.
        drop(unsafe { Box::from_raw(mesh) });
    }
}

/// The calling thread's last failure on `mesh`, or NULL. Valid until the thread's
/// next call on `mesh`.
///
/// # Safety
/// `mesh` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_last_error(mesh: *const TomomeshMesh) -> *const c_char {
    // SAFETY: by the caller's contract.
    unsafe { handle(mesh) }.map_or(std::ptr::null(), |m| m.errors.get())
}

/// Fills `*view` with the mesh's arrays (borrowed, valid until the mesh is freed).
///
/// # Safety
/// `mesh` is NULL or a live handle; `view` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_view(
    mesh: *const TomomeshMesh,
    view: *mut TomomeshMeshView,
) -> TomomeshStatus {
    let run = |mesh: &TomomeshMesh| {
        if view.is_null() {
            return Err(Error::parameter(
                "the view argument is NULL",
                "pass the address of a TomomeshMeshView",
            ));
        }
        // SAFETY: non-NULL and writable, by the caller's contract.
        unsafe { *view = mesh.view() };
        Ok(())
    };
    // SAFETY: `mesh` is NULL or live, by the caller's contract.
    unsafe { with_mesh(mesh, run) }
}

/// Fills `*view` with the mesh split for zero-thickness cohesive elements on the
/// faces `faces` names: `"interfaces"` (matrix/particle), `"contacts"`
/// (particle/particle) or `"all"`. Every node on such a face has one copy per
/// group of tets joined through faces without a wedge (N regions at a node, N
/// copies); each face is a 6-node wedge. Made on the first call for each choice,
/// borrowed until the mesh is freed. To write them to files instead, set
/// `export.cohesive` on the job.
///
/// # Safety
/// `mesh` is NULL or a live handle; `faces` is NULL or NUL-terminated; `view` is
/// NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_cohesive(
    mesh: *const TomomeshMesh,
    faces: *const c_char,
    view: *mut TomomeshCohesiveView,
) -> TomomeshStatus {
    let run =
        |mesh: &TomomeshMesh| {
            // SAFETY: NULL or NUL-terminated, by the caller's contract.
            let name = unsafe { text_arg(faces, "the faces") }?;
            let (slot, which) = match name {
                "interfaces" => (0, CohesiveFaces::Interfaces),
                "contacts" => (1, CohesiveFaces::Contacts),
                "all" => (2, CohesiveFaces::All),
                other => {
                    return Err(Error::parameter(
                        format!("`{other}` names no set of faces for cohesive elements"),
                        "pass \"interfaces\", \"contacts\" or \"all\"",
                    ))
                }
            };
            if view.is_null() {
                return Err(Error::parameter(
                    "the view argument is NULL",
                    "pass the address of a TomomeshCohesiveView",
                ));
            }
            let split = mesh.cohesive[slot].get_or_init(|| split_for_cohesive(&mesh.mesh, which));
            if split.points.len() > i32::MAX as usize {
                return Err(Error::parameter(
                format!("the split mesh has {} nodes, beyond 32-bit indices", split.points.len()),
                "coarsen the mesh, or write the cohesive elements to a file (`export.cohesive`)",
            ));
            }
            // SAFETY: non-NULL and writable, by the caller's contract; the arrays are
            // u32 below 2^31, the same bits as i32, and live as long as the handle.
            unsafe {
                *view = TomomeshCohesiveView {
                    n_nodes: split.points.len(),
                    nodes: split.points.as_ptr().cast(),
                    node_original: split.original.as_ptr().cast(),
                    n_tets: split.tets.len(),
                    tets: split.tets.as_ptr().cast(),
                    n_wedges: split.wedges.len(),
                    wedges: split.wedges.as_ptr().cast(),
                    wedge_tag: split.wedge_tags.as_ptr().cast(),
                }
            };
            Ok(())
        };
    // SAFETY: `mesh` is NULL or live, by the caller's contract.
    unsafe { with_mesh(mesh, run) }
}

/// The tets' node indices as 64-bit integers (`nodes_per_tet * n_tets`), for codes
/// that index with `int64_t`; made on the first call, borrowed until the mesh is
/// freed. NULL when `mesh` is NULL.
///
/// # Safety
/// `mesh` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_tets_i64(mesh: *const TomomeshMesh) -> *const i64 {
    // SAFETY: by the caller's contract.
    let Some(mesh) = (unsafe { handle(mesh) }) else {
        return std::ptr::null();
    };
    no_panic(std::ptr::null(), || {
        mesh.tets_i64
            .get_or_init(|| {
                mesh.mesh
                    .tets
                    .iter()
                    .flatten()
                    .map(|&v| i64::from(v))
                    .collect()
            })
            .as_ptr()
    })
}

/// The region table (id and name, `matrix` and `particle_<label>`, in id order):
/// returns its length and points `*names` at it (borrowed). 0 when `mesh` is NULL.
///
/// # Safety
/// `mesh` is NULL or a live handle; `names` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_regions(
    mesh: *const TomomeshMesh,
    names: *mut *const TomomeshName,
) -> usize {
    // SAFETY: by the caller's contract.
    unsafe { table(handle(mesh).map(|m| &m.regions[..]), names) }
}

/// The face tag table (`top`, `bottom`, `lateral`, `interface_<label>`,
/// `particle_<label>_cut_top`, `contact_<a>_<b>`): returns its length and points
/// `*names` at it (borrowed). 0 when `mesh` is NULL.
///
/// # Safety
/// `mesh` is NULL or a live handle; `names` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_tags(
    mesh: *const TomomeshMesh,
    names: *mut *const TomomeshName,
) -> usize {
    // SAFETY: by the caller's contract.
    unsafe { table(handle(mesh).map(|m| &m.tags[..]), names) }
}

/// # Safety
/// `names` is NULL or writable.
unsafe fn table(entries: Option<&[TomomeshName]>, names: *mut *const TomomeshName) -> usize {
    let entries = entries.unwrap_or(&[]);
    if !names.is_null() {
        // SAFETY: non-NULL and writable, by the caller's contract.
        unsafe { *names = entries.as_ptr() };
    }
    entries.len()
}

fn find_id(entries: &[TomomeshName], name: *const c_char) -> i32 {
    if name.is_null() {
        return -1;
    }
    // SAFETY: non-NULL and NUL-terminated by the caller's contract; the entries'
    // names are the handle's own CStrings.
    let wanted = unsafe { CStr::from_ptr(name) };
    entries
        .iter()
        .find(|e| unsafe { CStr::from_ptr(e.name) } == wanted)
        .map_or(-1, |e| e.id)
}

/// The id of the face tag called `name` (`"top"`, `"interface_7"`...), or -1.
///
/// # Safety
/// `mesh` is NULL or a live handle; `name` is NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_tag_id(
    mesh: *const TomomeshMesh,
    name: *const c_char,
) -> i32 {
    // SAFETY: by the caller's contract.
    unsafe { handle(mesh) }.map_or(-1, |m| no_panic(-1, || find_id(&m.tags, name)))
}

/// The id of the region called `name` (`"matrix"`, `"particle_7"`), or -1.
///
/// # Safety
/// `mesh` is NULL or a live handle; `name` is NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_region_id(
    mesh: *const TomomeshMesh,
    name: *const c_char,
) -> i32 {
    // SAFETY: by the caller's contract.
    unsafe { handle(mesh) }.map_or(-1, |m| no_panic(-1, || find_id(&m.regions, name)))
}

/// The run's summary as JSON (the `OUT.json` of `tomomesh mesh`: counts, quality,
/// volumes, timings), borrowed until the mesh is freed. NULL when `mesh` is NULL.
///
/// # Safety
/// `mesh` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_report_json(mesh: *const TomomeshMesh) -> *const c_char {
    // SAFETY: by the caller's contract.
    unsafe { handle(mesh) }.map_or(std::ptr::null(), |m| m.report_json.as_ptr())
}

/// Writes the mesh to `path` in `format`: `"msh"` (Gmsh 2.2), `"msh41"`, `"msh41b"`
/// (Gmsh 4.1 ASCII, binary), `"vtu"` (VTK XML, cell data `region`), `"inp"` (Abaqus /
/// CalculiX), `"mesh"` (MEDIT), `"xdmf"` (FEniCSx: with its heavy data beside it,
/// `.h5`), `"dem"` (sphere and inertia CSV, with a LIGGGHTS `.data` beside it),
/// `"stl"` (`path` is a folder: one STL per particle), `"ply"` (the faces with the
/// regions on both sides and their tag); or with `format` NULL the one the path's
/// extension names (`.msh` is Gmsh 2.2). 4-node tets. A file appears whole or not at
/// all.
///
/// # Safety
/// `mesh` is NULL or a live handle; `path` and `format` are NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_write(
    mesh: *const TomomeshMesh,
    path: *const c_char,
    format: *const c_char,
) -> TomomeshStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe { tomomesh_mesh_write_order(mesh, path, format, 1) }
}

/// [`tomomesh_mesh_write`] with the element order: 1 (4-node tets) or 2 (10-node
/// tets and 6-node faces in the Gmsh, VTU, Abaqus `C3D10` and XDMF files, mid-side
/// nodes of the sample wall on its cylinder; refused for MEDIT).
///
/// # Safety
/// `mesh` is NULL or a live handle; `path` and `format` are NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn tomomesh_mesh_write_order(
    mesh: *const TomomeshMesh,
    path: *const c_char,
    format: *const c_char,
    order: u32,
) -> TomomeshStatus {
    let run = |mesh: &TomomeshMesh| {
        // SAFETY: NULL or NUL-terminated, by the caller's contract.
        let path = Path::new(unsafe { text_arg(path, "the output path") }?);
        let names: Vec<&str> = MeshFormat::ALL.iter().map(|f| f.name()).collect();
        let format = if format.is_null() {
            MeshFormat::from_path(path).ok_or_else(|| {
                Error::parameter(
                    format!("{}: the extension names no mesh format", path.display()),
                    format!("end the path in one of {names:?} or pass the format"),
                )
            })?
        } else {
            // SAFETY: non-NULL and NUL-terminated, by the caller's contract.
            let name = unsafe { text_arg(format, "the format") }?;
            MeshFormat::from_name(name).ok_or_else(|| {
                Error::parameter(
                    format!("'{name}' is not a mesh format"),
                    format!("pass one of {names:?}"),
                )
            })?
        };
        let order = u8::try_from(order)
            .ok()
            .filter(|o| matches!(o, 1 | 2))
            .ok_or_else(|| {
                Error::parameter(
                    format!("element order {order} is not 1 or 2"),
                    "pass 1 or 2",
                )
            })?;
        crate::export::write_format_order(&mesh.mesh, format, order, path)
    };
    // SAFETY: `mesh` is NULL or live, by the caller's contract.
    unsafe { with_mesh(mesh, run) }
}
