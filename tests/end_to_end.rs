//! The scan-to-mesh path on small phantoms: a conformal mesh with one region per
//! particle, correct tags and volumes, files that an independent reader accepts.

mod common;

use std::process::Command;

#[test]
fn neutron_phantom_meshes_conformally() {
    let (p, out) = common::neutron_case();
    assert_eq!(
        out.summary.labelling.imaging.polarity,
        tomomesh::imageops::Polarity::Dark
    );
    common::check_mesh(out, common::truth_sample_volume(p));
}

#[test]
fn xray_phantom_meshes_conformally() {
    let (p, out) = common::xray_case();
    assert_eq!(
        out.summary.labelling.imaging.polarity,
        tomomesh::imageops::Polarity::Bright
    );
    common::check_mesh(out, common::truth_sample_volume(p));
}

#[test]
fn fitted_cylinder_matches_the_phantom() {
    let (p, out) = common::neutron_case();
    let (t, c, vs) = (
        &p.truth.cylinder,
        &out.summary
            .labelling
            .imaging
            .sample
            .as_cylinder()
            .expect("a cylinder"),
        p.truth.voxel_size_mm,
    );
    assert!(
        (t.radius - c.radius).abs() < vs,
        "radius {} vs {}",
        c.radius,
        t.radius
    );
    assert!((t.centre[0] - c.centre[0]).hypot(t.centre[1] - c.centre[1]) < vs);
    assert!((t.z_min - c.z_min).abs() < vs && (t.z_max - c.z_max).abs() < vs);
}

#[test]
fn summary_snapshot() {
    let (_, out) = common::neutron_case();
    let s = &out.summary;
    let summary = serde_json::json!({
        "polarity": s.labelling.imaging.polarity,
        "particles_labelled": s.labelling.labels.particles_labelled,
        "particles_removed_by_sieve": s.labelling.labels.sieve.particles_removed,
        "particles_meshed": s.particles_meshed,
        "regions": s.regions,
        "face_tags": s.face_tags.len(),
        "aggregate_volume_fraction": (s.aggregate_volume_fraction * 1000.0).round() / 1000.0,
        "smoothing": s.surface_stage.smoothing.smoothing,
        "surface_vertices_backed_off": s.surface_stage.smoothing.backed_off_vertices,
        "particle_volumes_within_1_percent": s.surface_stage.smoothing.max_particle_volume_error < 0.01,
    });
    insta::assert_json_snapshot!(summary);
}

#[test]
fn same_mesh_whatever_the_thread_count() {
    let p = common::phantom(48, 21, false);
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| common::run_mesh_job(&common::grey(&p), &common::job_for(&p)).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.labels.data, b.labels.data);
    assert_eq!(a.mesh.points, b.mesh.points);
    assert_eq!(a.mesh.tets, b.mesh.tets);
    assert_eq!(a.mesh.tet_region, b.mesh.tet_region);
    assert_eq!(a.mesh.face_tag, b.mesh.face_tag);
}

/// The CLI writes the mesh files; meshio (PyPI) reads them back with the same counts and names.
#[test]
fn cli_mesh_files_read_back_by_meshio() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_tomomesh");
    let status = Command::new(exe)
        .args(["phantom", "--size", "56", "--seed", "5", "--out"])
        .arg(dir.path())
        .status()
        .unwrap();
    assert!(status.success());
    let msh = dir.path().join("out.msh");
    let output = Command::new(exe)
        .arg("mesh")
        .arg(dir.path().join("scan.tif"))
        .arg("-o")
        .arg(&msh)
        .args(["--sieve-radius", "1.5"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.json")).unwrap()).unwrap();
    let script = r#"
import json, sys, meshio
m = meshio.read(sys.argv[1])
v = meshio.read(sys.argv[2])
names = {name: [int(x) for x in tag] for name, tag in m.field_data.items()}
print(json.dumps({
    "nodes": len(m.points),
    "tets": len(m.cells_dict["tetra"]),
    "triangles": len(m.cells_dict["triangle"]),
    "names": names,
    "tet_physical": sorted(set(int(x) for x in m.cell_data_dict["gmsh:physical"]["tetra"])),
    "top_elementary": sorted(set(int(e) for p, e in zip(m.cell_data_dict["gmsh:physical"]["triangle"],
                                                        m.cell_data_dict["gmsh:geometrical"]["triangle"]) if p == 1)),
    "vtu_tets": len(v.cells_dict["tetra"]),
    "vtu_regions": sorted(set(int(x) for x in v.cell_data["region"][0])),
}))
"#;
    let py = Command::new("python3")
        .args(["-c", script])
        .arg(&msh)
        .arg(dir.path().join("out.vtu"))
        .output()
        .expect("python3 is needed for this test (with meshio from PyPI)");
    assert!(
        py.status.success(),
        "meshio failed: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(read["nodes"], summary["nodes"]);
    assert_eq!(read["tets"], summary["tets"]);
    assert_eq!(read["triangles"], summary["boundary_faces"]);
    assert_eq!(read["vtu_tets"], summary["tets"]);
    let regions: Vec<u64> = summary["region_volumes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_u64().unwrap())
        .collect();
    assert_eq!(
        read["tet_physical"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect::<Vec<_>>(),
        regions
    );
    assert_eq!(read["vtu_regions"], read["tet_physical"]);
    let names = read["names"].as_object().unwrap();
    assert_eq!(names["matrix"], serde_json::json!([1, 3]));
    for r in summary["region_volumes"].as_array().unwrap() {
        let name = r["name"].as_str().unwrap();
        assert_eq!(names[name], serde_json::json!([r["id"], 3]), "{name}");
    }
    for name in ["top", "bottom", "lateral"] {
        assert_eq!(names[name][1], 2, "{name} is a surface group");
    }
    assert!(names.keys().any(|n| n.starts_with("interface_")));
    // 2.2 gives a triangle one physical tag, its group: the top's triangles are the
    // matrix's (elementary 1) and those of the particles the plane cuts (elementary
    // the id of their `particle_<l>_cut_top`).
    let tag_name = |id: &serde_json::Value| {
        (summary["face_tags"].as_array().unwrap().iter())
            .find(|t| t[0] == *id)
            .map(|t| t[1].as_str().unwrap().to_string())
            .unwrap()
    };
    let top: Vec<String> = read["top_elementary"]
        .as_array()
        .unwrap()
        .iter()
        .map(tag_name)
        .collect();
    assert_eq!(top[0], "top");
    assert!(top.len() > 1, "some particle is cut by the top: {top:?}");
    assert!(
        top[1..]
            .iter()
            .all(|n| n.starts_with("particle_") && n.ends_with("_cut_top")),
        "{top:?}"
    );
    assert!(
        !names.keys().any(|n| n.contains("_cut")),
        "no subset group in 2.2"
    );
}

/// `label` then `surface`: plyfile (PyPI) reads the complex with its label pairs and
/// tags, meshio reads every particle STL, and each STL is closed.
#[test]
fn cli_surface_files_read_back_by_plyfile_and_meshio() {
    let dir = tempfile::tempdir().unwrap();
    let exe = env!("CARGO_BIN_EXE_tomomesh");
    let run = |args: &[&std::ffi::OsStr]| {
        let o = Command::new(exe).args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let d = dir.path();
    run(&[
        "phantom".as_ref(),
        "--size".as_ref(),
        "56".as_ref(),
        "--seed".as_ref(),
        "9".as_ref(),
        "--out".as_ref(),
        d.as_os_str(),
    ]);
    let labels = d.join("labels.tif");
    run(&[
        "label".as_ref(),
        d.join("scan.tif").as_os_str(),
        "-o".as_ref(),
        labels.as_os_str(),
        "--sieve-radius".as_ref(),
        "1.5".as_ref(),
    ]);
    let ply = d.join("surface.ply");
    let stl = d.join("stl");
    run(&[
        "surface".as_ref(),
        labels.as_os_str(),
        "-o".as_ref(),
        ply.as_os_str(),
        "--stl-dir".as_ref(),
        stl.as_os_str(),
    ]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("surface.json")).unwrap()).unwrap();
    let script = r#"
import glob, json, sys
import numpy as np, meshio
from plyfile import PlyData
ply = PlyData.read(sys.argv[1])
faces = ply["face"]
pairs = sorted({(int(a), int(b)) for a, b in zip(faces["inside"], faces["outside"])})
stls = {}
for path in sorted(glob.glob(sys.argv[2] + "/particle_*.stl")):
    m = meshio.read(path)
    tris = m.cells_dict["triangle"]
    # meshio merges nothing in STL: match corners by coordinates.
    _, ids = np.unique(np.round(m.points, 9), axis=0, return_inverse=True)
    t = ids.reshape(-1)[tris]
    edges = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    p = m.points[tris]
    volume = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6
    stls[path.rsplit("/", 1)[1]] = {"triangles": len(tris), "odd_edges": int((counts % 2).sum()), "volume": float(volume)}
print(json.dumps({"vertices": len(ply["vertex"]), "faces": len(faces), "pairs": pairs, "stls": stls}))
"#;
    let py = Command::new("python3")
        .args(["-c", script])
        .arg(&ply)
        .arg(&stl)
        .output()
        .expect("python3 is needed for this test (with meshio and plyfile from PyPI)");
    assert!(
        py.status.success(),
        "reader failed: {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(read["vertices"], report["surface"]["vertices"]);
    assert_eq!(read["faces"], report["surface"]["triangles"]);
    // Label pairs: (matrix, outside), and particles against matrix, outside, each other.
    let pairs: Vec<(u64, u64)> = read["pairs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_u64().unwrap(), p[1].as_u64().unwrap()))
        .collect();
    assert!(pairs.contains(&(1, 0)));
    assert!(pairs.iter().all(|&(i, o)| i > o || o == 0), "{pairs:?}");
    let particles: std::collections::BTreeSet<u64> =
        pairs.iter().map(|p| p.0).filter(|&l| l >= 2).collect();
    let stls = read["stls"].as_object().unwrap();
    assert_eq!(stls.len(), particles.len(), "one STL per particle");
    for (name, s) in stls {
        assert_eq!(s["odd_edges"], 0, "{name} is not closed");
        assert!(
            s["volume"].as_f64().unwrap() > 0.0,
            "{name} is not oriented outward"
        );
    }
}

/// Downscaled labels keep every particle and flat caps on the analytic cylinder.
#[test]
fn downscaled_mesh_keeps_every_particle_and_the_sample() {
    let p = common::phantom(64, 7, false);
    let mut job = common::job_for(&p);
    job.downscale = 2;
    let out = common::run_mesh_job(&common::grey(&p), &job).expect("mesh job");
    assert_eq!(out.summary.particles_meshed, out.summary.particles_in);
    assert!(out.summary.particles_in >= 5);
    let sample = common::truth_sample_volume(&p);
    assert!((out.summary.mesh_volume_mm3 / sample - 1.0).abs() < 0.03);
    let c = out
        .summary
        .labelling
        .imaging
        .sample
        .as_cylinder()
        .expect("a cylinder");
    let top: Vec<f64> = out
        .mesh
        .faces
        .iter()
        .zip(&out.mesh.face_tag)
        .filter(|(_, &id)| out.mesh.tags.face_name(id) == Some("top"))
        .flat_map(|(f, _)| f.map(|v| out.mesh.points[v as usize][2]))
        .collect();
    assert!(
        !top.is_empty() && top.iter().all(|&z| z == c.z_max),
        "top cap not flat"
    );
}

/// Larger phantoms in a touching container tube, at both contrasts: the wall is left
/// out, and the default mesh keeps its guarantees (conformal, tagged, every particle,
/// volumes, quality share).
#[test]
fn container_phantoms_mesh_conformally_at_both_contrasts() {
    for (seed, xray) in [(5, false), (6, true)] {
        let p = tomomesh::phantom::generate(&tomomesh::phantom::PhantomOptions {
            size: 96,
            seed,
            xray,
            container_wall_vox: 3.0,
            ..tomomesh::phantom::PhantomOptions::default()
        })
        .expect("phantom");
        let out = common::run_mesh_job(&common::grey(&p), &common::job_for(&p)).expect("mesh job");
        let fit = out
            .summary
            .labelling
            .imaging
            .sample_fit
            .as_ref()
            .expect("fitted");
        assert!(fit.lateral_wall_mm > 0.0, "seed {seed}: wall found");
        common::check_mesh(&out, common::truth_sample_volume(&p));
    }
}

/// The default graded sizes against the uniform two-voxel remeshing on both
/// contrasts: the uniform mesh passes every check too (conformal, every particle a
/// region, tags, volumes, the quality bound), and has more tets.
#[test]
fn graded_default_has_fewer_tets_than_uniform_remeshing() {
    for (p, graded) in [common::neutron_case(), common::xray_case()] {
        let mut config = common::job_for(p);
        config.surface.remesh =
            tomomesh::surface::RemeshOptions::uniform(2.0 * p.truth.voxel_size_mm);
        let uniform = common::run_mesh_job(&common::grey(p), &config).unwrap();
        common::check_mesh(&uniform, common::truth_sample_volume(p));
        let sizing = graded.summary.surface_stage.remesh.as_ref().unwrap();
        assert!(sizing.sizing.is_some(), "the default is graded");
        assert!(
            graded.mesh.tets.len() < uniform.mesh.tets.len(),
            "graded {} tets, uniform {}",
            graded.mesh.tets.len(),
            uniform.mesh.tets.len()
        );
    }
}
