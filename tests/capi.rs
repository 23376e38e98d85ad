//! The C API from Rust, as a C caller uses it: handles, statuses and messages,
//! borrowed arrays that agree with each other, two threads on one job, bad input,
//! cancellation. (Crashes of TetGen and CGAL are tested from a real C program in
//! `c_cpp.rs`, where changing the environment cannot reach other tests.)
#![allow(unsafe_code)]

use std::ffi::{c_char, c_void, CStr, CString};
use std::sync::atomic::{AtomicUsize, Ordering};

use tomomesh::capi::*;

fn text(p: *const c_char) -> String {
    assert!(!p.is_null(), "expected a message");
    unsafe { CStr::from_ptr(p) }.to_str().unwrap().to_string()
}

fn c(s: &str) -> CString {
    CString::new(s).unwrap()
}

struct Phantom(*mut TomomeshPhantom);

impl Phantom {
    fn new(size: usize, seed: u64) -> Phantom {
        let mut p = std::ptr::null_mut();
        assert_eq!(
            unsafe { tomomesh_phantom_generate(size, seed, false, &mut p) },
            TomomeshStatus::Ok
        );
        Phantom(p)
    }
    fn volume(&self) -> TomomeshVolume {
        unsafe { tomomesh_phantom_volume(self.0) }
    }
}

impl Drop for Phantom {
    fn drop(&mut self) {
        unsafe { tomomesh_phantom_free(self.0) }
    }
}

struct Job(*mut TomomeshJob);

// SAFETY: job handles are thread-safe (the API's contract, tested here).
unsafe impl Send for Job {}
unsafe impl Sync for Job {}

impl Job {
    fn new() -> Job {
        Job(tomomesh_job_new())
    }
    fn set(&self, key: &str, value: &str) -> TomomeshStatus {
        unsafe { tomomesh_job_set(self.0, c(key).as_ptr(), c(value).as_ptr()) }
    }
    fn last_error_ptr(&self) -> *const c_char {
        unsafe { tomomesh_job_last_error(self.0) }
    }
    fn error(&self) -> String {
        text(self.last_error_ptr())
    }
    fn mesh(&self, volume: &TomomeshVolume) -> Result<Mesh, TomomeshStatus> {
        let mut m = std::ptr::null_mut();
        match unsafe { tomomesh_job_mesh_volume(self.0, volume, &mut m) } {
            TomomeshStatus::Ok => Ok(Mesh(m)),
            status => {
                assert!(m.is_null(), "no mesh on failure");
                Err(status)
            }
        }
    }
}

impl Drop for Job {
    fn drop(&mut self) {
        unsafe { tomomesh_job_free(self.0) }
    }
}

struct Mesh(*mut TomomeshMesh);

type Arrays = (Vec<f64>, Vec<i32>, Vec<i32>, Vec<i32>, Vec<i32>);

unsafe impl Send for Mesh {}

impl Mesh {
    fn view(&self) -> TomomeshMeshView {
        let mut v = std::mem::MaybeUninit::uninit();
        assert_eq!(
            unsafe { tomomesh_mesh_view(self.0, v.as_mut_ptr()) },
            TomomeshStatus::Ok
        );
        unsafe { v.assume_init() }
    }
    /// Copies of nodes, tets, tet regions, faces and face tags.
    fn arrays(&self) -> Arrays {
        let v = self.view();
        unsafe {
            (
                std::slice::from_raw_parts(v.nodes, 3 * v.n_nodes).to_vec(),
                std::slice::from_raw_parts(v.tets, 4 * v.n_tets).to_vec(),
                std::slice::from_raw_parts(v.tet_region, v.n_tets).to_vec(),
                std::slice::from_raw_parts(v.faces, 3 * v.n_faces).to_vec(),
                std::slice::from_raw_parts(v.face_tag, v.n_faces).to_vec(),
            )
        }
    }
    fn table(&self, regions: bool) -> Vec<(i32, String)> {
        let mut names = std::ptr::null();
        let n = unsafe {
            if regions {
                tomomesh_mesh_regions(self.0, &mut names)
            } else {
                tomomesh_mesh_tags(self.0, &mut names)
            }
        };
        unsafe { std::slice::from_raw_parts(names, n) }
            .iter()
            .map(|e| (e.id, text(e.name)))
            .collect()
    }
}

impl Drop for Mesh {
    fn drop(&mut self) {
        unsafe { tomomesh_mesh_free(self.0) }
    }
}

fn small_job() -> Job {
    let job = Job::new();
    assert_eq!(
        job.set("labelling.sieve_radius_mm", "1.5"),
        TomomeshStatus::Ok
    );
    job
}

#[test]
fn a_phantom_meshed_through_the_c_api_gives_consistent_borrowed_arrays() {
    let phantom = Phantom::new(40, 7);
    let job = small_job();
    let mesh = job.mesh(&phantom.volume()).expect("the phantom meshes");
    assert!(unsafe { tomomesh_job_last_error(job.0) }.is_null());
    let view = mesh.view();
    assert_eq!(view.nodes_per_tet, 4);
    let (nodes, tets, tet_region, faces, face_tag) = mesh.arrays();
    let n = view.n_nodes as i32;
    assert!(tets.iter().chain(&faces).all(|&i| (0..n).contains(&i)));
    let point = |i: i32| -> [f64; 3] {
        let i = 3 * i as usize;
        [nodes[i], nodes[i + 1], nodes[i + 2]]
    };
    for t in tets.chunks(4) {
        let [a, b, c, d] = [t[0], t[1], t[2], t[3]].map(point);
        let [u, v, w] = [b, c, d].map(|p| [p[0] - a[0], p[1] - a[1], p[2] - a[2]]);
        let volume = u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0])
            + u[2] * (v[0] * w[1] - v[1] * w[0]);
        assert!(volume > 0.0, "tets are positively oriented");
    }
    let regions = mesh.table(true);
    let tags = mesh.table(false);
    assert_eq!(regions[0], (1, "matrix".to_string()));
    assert_eq!(
        &tags[..3].iter().map(|t| t.1.as_str()).collect::<Vec<_>>(),
        &["top", "bottom", "lateral"]
    );
    assert!(tet_region.iter().all(|r| regions.iter().any(|e| e.0 == *r)));
    assert!(face_tag.iter().all(|t| tags.iter().any(|e| e.0 == *t)));
    // Every face on the sample surface is in top, bottom or lateral; its patch names
    // the particle there.
    let patch = unsafe { std::slice::from_raw_parts(view.face_patch, view.n_faces) };
    let name_of = |id: i32| &tags.iter().find(|e| e.0 == id).expect("in the table").1;
    let mut cut_faces = 0;
    for (&group, &own) in face_tag.iter().zip(patch) {
        let own_name = name_of(own);
        if let Some(part) = own_name.split("_cut_").nth(1) {
            assert!(own_name.starts_with("particle_"), "{own_name}");
            assert_eq!(name_of(group), part, "{own_name}");
            cut_faces += 1;
        } else {
            assert_eq!(group, own, "{own_name}");
        }
    }
    assert!(
        cut_faces > 0,
        "the phantom's particles are cut by its surface"
    );
    for (id, name) in regions.iter().chain(&tags).take(5) {
        let found = unsafe {
            if name.starts_with("particle_") && !name.contains("_cut_") || name == "matrix" {
                tomomesh_mesh_region_id(mesh.0, c(name).as_ptr())
            } else {
                tomomesh_mesh_tag_id(mesh.0, c(name).as_ptr())
            }
        };
        assert_eq!(found, *id, "{name}");
    }
    assert_eq!(
        unsafe { tomomesh_mesh_tag_id(mesh.0, c("no_such_tag").as_ptr()) },
        -1
    );
    let wide = unsafe { std::slice::from_raw_parts(tomomesh_mesh_tets_i64(mesh.0), tets.len()) };
    assert!(wide.iter().zip(&tets).all(|(w, t)| *w == i64::from(*t)));

    let report: serde_json::Value =
        serde_json::from_str(&text(unsafe { tomomesh_mesh_report_json(mesh.0) })).unwrap();
    assert_eq!(
        report["tets"].as_u64(),
        Some(view.n_tets as u64),
        "{report}"
    );
    assert_eq!(report["regions"].as_u64(), Some(regions.len() as u64));

    // Writers: by extension, by name, and a refused format that writes nothing.
    let dir = tempfile::tempdir().unwrap();
    let msh = dir.path().join("m.msh");
    let vtu = dir.path().join("m.data");
    let bad = dir.path().join("m.xyz");
    let quadratic = dir.path().join("q.msh");
    let msh3 = dir.path().join("q3.msh");
    let medit2 = dir.path().join("q.mesh");
    let path = |p: &std::path::Path| c(p.to_str().unwrap());
    unsafe {
        assert_eq!(
            tomomesh_mesh_write(mesh.0, path(&msh).as_ptr(), std::ptr::null()),
            TomomeshStatus::Ok
        );
        assert_eq!(
            tomomesh_mesh_write(mesh.0, path(&vtu).as_ptr(), c("vtu").as_ptr()),
            TomomeshStatus::Ok
        );
        assert_eq!(
            tomomesh_mesh_write(mesh.0, path(&bad).as_ptr(), std::ptr::null()),
            TomomeshStatus::Parameter
        );
        assert!(text(tomomesh_mesh_last_error(mesh.0)).contains("m.xyz"));
        // Second order: Gmsh 10-node tets; order 3 and second-order MEDIT refused.
        assert_eq!(
            tomomesh_mesh_write_order(mesh.0, path(&quadratic).as_ptr(), std::ptr::null(), 2),
            TomomeshStatus::Ok
        );
        for (file, order) in [(&msh3, 3), (&medit2, 2)] {
            assert_eq!(
                tomomesh_mesh_write_order(mesh.0, path(file).as_ptr(), std::ptr::null(), order),
                TomomeshStatus::Parameter
            );
            assert!(!file.exists());
        }
    }
    let quadratic_text = std::fs::read_to_string(&quadratic).unwrap();
    let elements = &quadratic_text[quadratic_text.find("$Elements").unwrap()..];
    // Type 11 with 10 nodes: `id 11 2 region region n1 .. n10`.
    let first_tet = elements
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some("11"))
        .unwrap();
    assert_eq!(first_tet.split_whitespace().count(), 15, "{first_tet}");
    assert!(std::fs::read_to_string(&msh)
        .unwrap()
        .starts_with("$MeshFormat"));
    assert!(std::fs::read_to_string(&vtu)
        .unwrap()
        .contains("UnstructuredGrid"));
    assert!(!bad.exists());
}

/// A volume the threads read (the phantom it points into outlives them).
struct SharedVolume(TomomeshVolume);

unsafe impl Sync for SharedVolume {}

/// The cohesive view: the mesh's tets on split nodes at the same points, wedges
/// whose two triangles are copies of one face, the same arrays on a second call,
/// and a bad choice of faces refused with a message.
#[test]
fn the_cohesive_view_splits_the_nodes_and_keeps_the_tets() {
    let phantom = Phantom::new(40, 7);
    let job = small_job();
    let mesh = job.mesh(&phantom.volume()).expect("the phantom meshes");
    let (nodes, tets, _, _, face_tag) = mesh.arrays();
    let cohesive = |faces: &str| {
        let mut v = std::mem::MaybeUninit::uninit();
        let status = unsafe { tomomesh_mesh_cohesive(mesh.0, c(faces).as_ptr(), v.as_mut_ptr()) };
        (status == TomomeshStatus::Ok).then(|| unsafe { v.assume_init() })
    };
    let v = cohesive("interfaces").expect("interfaces");
    let split_nodes = unsafe { std::slice::from_raw_parts(v.nodes, 3 * v.n_nodes) };
    let original = unsafe { std::slice::from_raw_parts(v.node_original, v.n_nodes) };
    let split_tets = unsafe { std::slice::from_raw_parts(v.tets, 4 * v.n_tets) };
    let wedges = unsafe { std::slice::from_raw_parts(v.wedges, 6 * v.n_wedges) };
    let wedge_tag = unsafe { std::slice::from_raw_parts(v.wedge_tag, v.n_wedges) };
    assert!(v.n_nodes > nodes.len() / 3, "nodes were duplicated");
    assert_eq!(split_tets.len(), tets.len());
    for (&s, &t) in split_tets.iter().zip(&tets) {
        assert_eq!(original[s as usize], t);
    }
    for (i, &o) in original.iter().enumerate() {
        assert_eq!(
            split_nodes[3 * i..3 * i + 3],
            nodes[3 * o as usize..3 * o as usize + 3]
        );
    }
    // One wedge per interface face.
    let interface_tags: Vec<i32> = mesh
        .table(false)
        .into_iter()
        .filter(|(_, name)| name.starts_with("interface_"))
        .map(|(id, _)| id)
        .collect();
    let faces_on_interfaces = face_tag
        .iter()
        .filter(|t| interface_tags.contains(t))
        .count();
    assert_eq!(v.n_wedges, faces_on_interfaces);
    for (w, tag) in wedges.chunks(6).zip(wedge_tag) {
        assert!(interface_tags.contains(tag));
        for k in 0..3 {
            assert_ne!(w[k], w[k + 3]);
            assert_eq!(original[w[k] as usize], original[w[k + 3] as usize]);
        }
    }
    let again = cohesive("interfaces").unwrap();
    assert_eq!(
        (again.nodes, again.wedges),
        (v.nodes, v.wedges),
        "borrowed, made once"
    );
    assert!(cohesive("everything").is_none());
    let message = text(unsafe { tomomesh_mesh_last_error(mesh.0) });
    assert!(
        message.contains("everything") && message.contains("interfaces"),
        "{message}"
    );
}

#[test]
fn one_job_handle_runs_on_two_threads_at_once_with_the_same_result() {
    let phantom = Phantom::new(36, 3);
    let volume = phantom.volume();
    let job = small_job();
    let alone = job.mesh(&volume).unwrap().arrays();
    let shared = SharedVolume(volume);
    let (job_ref, volume_ref) = (&job, &shared);
    let [a, b] = std::thread::scope(|s| {
        let runs = [0, 1].map(|_| s.spawn(move || job_ref.mesh(&volume_ref.0).map(|m| m.arrays())));
        runs.map(|r| r.join().unwrap().expect("both runs mesh"))
    });
    assert!(
        a == alone && b == alone,
        "concurrent runs give the mesh of a run alone"
    );
}

#[test]
fn bad_input_returns_a_status_and_a_message_and_the_job_stays_usable() {
    let job = Job::new();
    // Keys and values.
    assert_eq!(
        job.set("labelling.no_such_key", "1"),
        TomomeshStatus::Parameter
    );
    assert!(job.error().contains("no_such_key"), "{}", job.error());
    assert_eq!(
        job.set("labelling.sieve_radius_mm", "\"big\""),
        TomomeshStatus::Parameter
    );
    assert_eq!(
        job.set("labelling.sieve_radius_mm", "1.5 mm"),
        TomomeshStatus::Parameter
    );
    assert!(job.error().contains("not a TOML value"), "{}", job.error());
    assert_eq!(job.set("downscale", "0"), TomomeshStatus::Parameter);
    // Every stage's values are checked as they are set, with the key named.
    for (key, value) in [
        ("imaging.seed_confidence", "1.5"),
        ("imaging.sample_margin_mm", "-1.0"),
        ("labelling.opening_radius_mm", "nan"),
        ("mesh.optimization_level", "11"),
        ("mesh.improve.passes", "1000"),
        ("mesh.max_radius_edge_ratio", "0.5"),
    ] {
        assert_eq!(
            job.set(key, value),
            TomomeshStatus::Parameter,
            "{key} = {value}"
        );
        assert!(job.error().contains(key), "{key}: {}", job.error());
    }
    // The remeshing is one table: a mode with what it needs; an earlier version's
    // keys are refused with the key that replaced them.
    assert_eq!(
        job.set("surface.remesh.mode", "\"uniform\""),
        TomomeshStatus::Parameter
    );
    assert!(job.error().contains("edge_length_mm"), "{}", job.error());
    assert_eq!(
        job.set("surface.edge_length_mm", "0.75"),
        TomomeshStatus::Parameter
    );
    assert!(
        job.error()
            .contains("surface.remesh = { mode = \"uniform\""),
        "{}",
        job.error()
    );
    assert_eq!(
        job.set("surface.remesh", "false"),
        TomomeshStatus::Parameter
    );
    assert!(
        job.error().contains("surface.remesh.mode"),
        "{}",
        job.error()
    );
    assert_eq!(
        job.set(
            "surface.remesh",
            "{ mode = \"uniform\", edge_length_mm = 0.75 }"
        ),
        TomomeshStatus::Ok,
        "{}",
        job.error()
    );
    assert_eq!(
        job.set("surface.remesh.mode", "\"off\""),
        TomomeshStatus::Parameter,
        "off takes no edge length"
    );
    assert_eq!(
        job.set("surface.remesh", "{ mode = \"graded\" }"),
        TomomeshStatus::Ok
    );
    assert_eq!(
        job.set("surface.remesh.iterations", "0"),
        TomomeshStatus::Parameter
    );
    assert_eq!(
        job.set("labelling.sieve_radius_mm", "2.25"),
        TomomeshStatus::Ok
    );
    assert!(
        unsafe { tomomesh_job_last_error(job.0) }.is_null(),
        "cleared by a success"
    );
    let toml = unsafe { tomomesh_job_config_toml(job.0) };
    let config = text(toml);
    unsafe { tomomesh_string_free(toml) };
    assert!(config.contains("sieve_radius_mm = 2.25"), "{config}");
    assert!(
        config.contains("downscale = 1"),
        "refused values left no trace"
    );
    let status =
        unsafe { tomomesh_job_set_config_toml(job.0, c("[labelling]\nsieve = 3").as_ptr()) };
    assert_eq!(status, TomomeshStatus::Parameter);

    // Volumes.
    let data = vec![0u16; 8 * 8 * 8];
    let good = TomomeshVolume {
        dtype: TOMOMESH_DTYPE_U16,
        data: data.as_ptr().cast(),
        dims: [8, 8, 8],
        spacing: [1.0; 3],
        origin: [0.0; 3],
    };
    let cases = [
        (
            TomomeshVolume {
                dims: [0, 8, 8],
                ..good
            },
            "hold no voxels",
        ),
        (
            TomomeshVolume {
                data: std::ptr::null(),
                ..good
            },
            "data is NULL",
        ),
        (TomomeshVolume { dtype: 9, ..good }, "not a sample type"),
        (
            TomomeshVolume {
                spacing: [1.0, -1.0, 1.0],
                ..good
            },
            "not usable",
        ),
    ];
    for (volume, says) in cases {
        assert_eq!(job.mesh(&volume).err(), Some(TomomeshStatus::Parameter));
        assert!(job.error().contains(says), "{}", job.error());
    }
    let nan = vec![f32::NAN; 8 * 8 * 8];
    let floats = TomomeshVolume {
        dtype: TOMOMESH_DTYPE_F32,
        data: nan.as_ptr().cast(),
        ..good
    };
    assert_eq!(job.mesh(&floats).err(), Some(TomomeshStatus::Parameter));
    assert!(job.error().contains("non-finite"), "{}", job.error());
    // A uniform volume holds no sample to find: a stage error, not a crash.
    let status = job.mesh(&good).err().expect("an empty scan does not mesh");
    assert!(
        matches!(status, TomomeshStatus::Stage | TomomeshStatus::Input),
        "{status:?}"
    );

    // Files, NULLs and the per-thread message.
    let mut mesh = std::ptr::null_mut();
    let missing = c("/nonexistent/scan.tif");
    let status = unsafe { tomomesh_job_mesh_file(job.0, missing.as_ptr(), 0.0, &mut mesh) };
    assert_eq!(status, TomomeshStatus::Input);
    assert!(
        job.error().contains("/nonexistent/scan.tif"),
        "{}",
        job.error()
    );
    assert!(text(tomomesh_last_error()).contains("/nonexistent/scan.tif"));
    std::thread::scope(|s| {
        let job = &job;
        s.spawn(move || assert!(job.last_error_ptr().is_null()));
    });
    let status = unsafe { tomomesh_job_mesh_volume(std::ptr::null_mut(), &good, &mut mesh) };
    assert_eq!(status, TomomeshStatus::Parameter);
    assert!(text(tomomesh_last_error()).contains("NULL"));
    let status = unsafe { tomomesh_job_mesh_volume(job.0, &good, std::ptr::null_mut()) };
    assert_eq!(status, TomomeshStatus::Parameter);
    assert!(
        unsafe { tomomesh_mesh_view(std::ptr::null(), std::ptr::null_mut()) }
            == TomomeshStatus::Parameter
    );
    assert_eq!(
        text(tomomesh_status_name(TomomeshStatus::Backend)),
        "backend"
    );
}

extern "C" fn stop_after_first(user: *mut c_void, stage: *const c_char, fraction: f64) -> bool {
    let calls = unsafe { &*(user as *const AtomicUsize) };
    calls.fetch_add(1, Ordering::SeqCst);
    assert!(fraction > 0.0 && fraction <= 1.0);
    assert!(!unsafe { CStr::from_ptr(stage) }.to_bytes().is_empty());
    false
}

#[test]
fn the_progress_callback_cancels_a_run_between_stages() {
    let phantom = Phantom::new(32, 2);
    let job = small_job();
    let calls = AtomicUsize::new(0);
    let user = &calls as *const AtomicUsize as *mut c_void;
    assert_eq!(
        unsafe { tomomesh_job_set_progress(job.0, Some(stop_after_first), user) },
        TomomeshStatus::Ok
    );
    assert_eq!(
        job.mesh(&phantom.volume()).err(),
        Some(TomomeshStatus::Cancelled)
    );
    assert_eq!(
        calls.load(Ordering::SeqCst),
        1,
        "no stage runs after the cancel"
    );
    assert!(
        job.error()
            .contains("cancelled by the caller after imaging and labelling"),
        "{}",
        job.error()
    );
}

extern "C" fn stop_tetgen(user: *mut c_void, stage: *const c_char, _fraction: f64) -> bool {
    let calls = unsafe { &*(user as *const AtomicUsize) };
    let stage = unsafe { CStr::from_ptr(stage) }.to_string_lossy();
    if stage.contains("TetGen") {
        calls.fetch_add(1, Ordering::SeqCst);
        return false;
    }
    true
}

/// A callback that says stop while TetGen works stops it at once: TetGen's process
/// is killed (here with a volume bound that would keep it busy for minutes).
#[test]
fn the_progress_callback_stops_tetgen_while_it_works() {
    let phantom = Phantom::new(48, 2);
    let job = small_job();
    assert_eq!(job.set("mesh.max_tet_volume", "0.002"), TomomeshStatus::Ok);
    let calls = AtomicUsize::new(0);
    let user = &calls as *const AtomicUsize as *mut c_void;
    assert_eq!(
        unsafe { tomomesh_job_set_progress(job.0, Some(stop_tetgen), user) },
        TomomeshStatus::Ok
    );
    let start = std::time::Instant::now();
    assert_eq!(
        job.mesh(&phantom.volume()).err(),
        Some(TomomeshStatus::Cancelled)
    );
    assert_eq!(calls.load(Ordering::SeqCst), 1, "asked once, then stopped");
    assert!(
        job.error().contains("TetGen's process was stopped"),
        "{}",
        job.error()
    );
    assert!(start.elapsed().as_secs() < 120, "{:?}", start.elapsed());
}
