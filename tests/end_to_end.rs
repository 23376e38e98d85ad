//! The scan-to-mesh path on small phantoms: a conformal mesh with one region per
//! particle, correct tags and volumes, files that an independent reader accepts.

mod common;

use std::collections::{BTreeSet, HashMap};
use std::process::Command;

use tomomesh::model::{FaceTag, TetMesh};
use tomomesh::pipeline::MeshOutput;

/// Faces of all tets, keyed by sorted vertices, with the regions of the tets using them.
fn tet_faces(mesh: &TetMesh) -> HashMap<[u32; 3], Vec<u32>> {
    let mut faces: HashMap<[u32; 3], Vec<u32>> = HashMap::new();
    for (t, &region) in mesh.tets.iter().zip(&mesh.tet_region) {
        for skip in 0..4 {
            let mut f = [0u32; 3];
            let mut k = 0;
            for (i, &v) in t.iter().enumerate() {
                if i != skip {
                    f[k] = v;
                    k += 1;
                }
            }
            f.sort_unstable();
            faces.entry(f).or_default().push(region);
        }
    }
    faces
}

fn check_mesh(out: &MeshOutput, sample_volume: f64) {
    let mesh = &out.mesh;
    // No tet with non-positive volume.
    for t in 0..mesh.tets.len() {
        assert!(
            mesh.tet_volume(t) > 0.0,
            "tet {t} has volume {}",
            mesh.tet_volume(t)
        );
    }
    // Conformal: every face is shared by exactly two tets, except the faces on the
    // sample boundary, which are exactly the boundary-tagged triangles.
    let faces = tet_faces(mesh);
    let mut tagged: HashMap<[u32; 3], FaceTag> = HashMap::new();
    for (f, &id) in mesh.faces.iter().zip(&mesh.face_tag) {
        let mut key = *f;
        key.sort_unstable();
        let tag = mesh
            .tags
            .face_tag(id)
            .unwrap_or_else(|| panic!("face tag id {id} has no name"));
        assert!(
            tagged.insert(key, tag).is_none(),
            "triangle {key:?} is tagged twice"
        );
    }
    for (key, regions) in &faces {
        assert!(
            regions.len() <= 2,
            "face {key:?} is shared by {} tets",
            regions.len()
        );
        let tag = tagged.get(key);
        if regions.len() == 1 {
            let tag = tag.unwrap_or_else(|| panic!("boundary face {key:?} has no tag"));
            match *tag {
                FaceTag::Top | FaceTag::Bottom | FaceTag::Lateral => assert_eq!(regions[0], 1),
                FaceTag::Cut(l) => assert_eq!(regions[0], l),
                other => panic!("boundary face {key:?} tagged {other:?}"),
            }
        } else if regions[0] != regions[1] {
            // A face between two regions is an interface with the matching tag.
            let mut pair = [regions[0], regions[1]];
            pair.sort_unstable();
            let expected = if pair[0] == 1 {
                FaceTag::Interface(pair[1])
            } else {
                FaceTag::Contact(pair[0], pair[1])
            };
            assert_eq!(
                tag,
                Some(&expected),
                "interface face {key:?} between regions {pair:?}"
            );
        } else {
            assert!(
                tag.is_none(),
                "face {key:?} inside region {} carries tag {tag:?}",
                regions[0]
            );
        }
    }
    // Every tagged triangle is a face of the mesh.
    assert!(tagged.keys().all(|k| faces.contains_key(k)));

    // Every particle that survived sieving is a region of its own.
    let particles: BTreeSet<u32> = out
        .labels
        .data
        .iter()
        .copied()
        .filter(|&l| l >= 2)
        .collect();
    let regions: BTreeSet<u32> = mesh
        .tet_region
        .iter()
        .copied()
        .filter(|&r| r >= 2)
        .collect();
    assert_eq!(particles, regions);
    assert_eq!(out.summary.particles_in, particles.len());
    assert_eq!(out.summary.particles_meshed, particles.len());
    assert!(particles.len() >= 5, "only {} particles", particles.len());

    // Volumes: each region equals its voxel volume (the surface is the voxel
    // boundary), and the total is within 3 % of the sample.
    for r in &out.summary.region_volumes {
        let rel = (r.mesh_volume_mm3 - r.voxel_volume_mm3).abs() / r.voxel_volume_mm3;
        assert!(
            rel < 1e-9,
            "{}: mesh {} vs voxels {}",
            r.name,
            r.mesh_volume_mm3,
            r.voxel_volume_mm3
        );
    }
    let total = out.summary.mesh_volume_mm3;
    assert!(
        (total / sample_volume - 1.0).abs() < 0.03,
        "mesh volume {total} vs sample {sample_volume}"
    );
    assert_eq!(out.summary.surface.self_intersections, 0);
    assert!(out.summary.surface.open_regions.is_empty());
}

fn truth_sample_volume(p: &tomomesh::phantom::Phantom) -> f64 {
    let c = &p.truth.cylinder;
    std::f64::consts::PI * c.radius_mm.powi(2) * (c.z_max_mm - c.z_min_mm)
}

#[test]
fn neutron_phantom_meshes_conformally() {
    let (p, out) = common::neutron_case();
    assert_eq!(
        out.summary.labelling.polarity,
        tomomesh::pipeline::Polarity::Dark
    );
    check_mesh(out, truth_sample_volume(p));
}

#[test]
fn xray_phantom_meshes_conformally() {
    let (p, out) = common::xray_case();
    assert_eq!(
        out.summary.labelling.polarity,
        tomomesh::pipeline::Polarity::Bright
    );
    check_mesh(out, truth_sample_volume(p));
}

#[test]
fn fitted_cylinder_matches_the_phantom() {
    let (p, out) = common::neutron_case();
    let (t, c, vs) = (
        &p.truth.cylinder,
        &out.summary.labelling.cylinder,
        p.truth.voxel_size_mm,
    );
    assert!(
        (t.radius_mm - c.radius).abs() < vs,
        "radius {} vs {}",
        c.radius,
        t.radius_mm
    );
    assert!((t.centre_mm[0] - c.centre[0]).hypot(t.centre_mm[1] - c.centre[1]) < vs);
    assert!((t.z_min_mm - c.z_min).abs() < vs && (t.z_max_mm - c.z_max).abs() < vs);
}

#[test]
fn summary_snapshot() {
    let (_, out) = common::neutron_case();
    let s = &out.summary;
    let summary = serde_json::json!({
        "polarity": s.labelling.polarity,
        "particles_labelled": s.labelling.particles_labelled,
        "particles_removed_by_sieve": s.labelling.sieve.particles_removed,
        "particles_meshed": s.particles_meshed,
        "regions": s.regions,
        "face_tags": s.face_tags.len(),
        "aggregate_volume_fraction": (s.aggregate_volume_fraction * 1000.0).round() / 1000.0,
        "min_dihedral_at_least_10": s.quality.min_dihedral_deg >= 10.0 - 1e-6,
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
            .install(|| {
                tomomesh::pipeline::run_mesh_job(&common::grey(&p), &common::job_for(&p)).unwrap()
            })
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
    assert!(
        names.keys().any(|n| n.ends_with("_cut")),
        "some particle is cut by the sample surface"
    );
}
