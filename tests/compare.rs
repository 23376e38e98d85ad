//! `compare` and the mesh readers behind it: every format tomomesh writes reads back
//! to the same mesh, files written by other tools (meshio, Gmsh) read with the same
//! regions and volumes, a mesh against itself gives zeros, two meshes made with
//! different options give measured differences, and bad input is refused.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

use tomomesh::export::{read_mesh, write_format, MeshFormat};
use tomomesh::model::TetMesh;
use tomomesh::report::{compare, CompareOptions, Comparison};

mod common;

/// One phantom meshed with the defaults, and with the labels downscaled by 2.
fn meshes() -> &'static (TetMesh, TetMesh) {
    static MESHES: OnceLock<(TetMesh, TetMesh)> = OnceLock::new();
    MESHES.get_or_init(|| {
        let p = common::phantom(48, 7, false);
        let grey = common::grey(&p);
        let config = common::job_for(&p);
        let fine = common::run_mesh_job(&grey, &config).expect("mesh").mesh;
        let mut coarse_config = config.clone();
        coarse_config.downscale = 2;
        let coarse = common::run_mesh_job(&grey, &coarse_config)
            .expect("mesh")
            .mesh;
        (fine, coarse)
    })
}

fn region_volumes(mesh: &TetMesh) -> BTreeMap<u32, f64> {
    let mut v = BTreeMap::new();
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        *v.entry(r).or_insert(0.0) += mesh.tet_volume(t);
    }
    v
}

fn assert_same_regions(read: &TetMesh, original: &TetMesh, what: &str) {
    assert_eq!(read.tets.len(), original.tets.len(), "{what}: tet count");
    let (a, b) = (region_volumes(read), region_volumes(original));
    assert_eq!(
        a.keys().collect::<Vec<_>>(),
        b.keys().collect::<Vec<_>>(),
        "{what}: region ids"
    );
    for (id, v) in &b {
        assert!(
            (a[id] - v).abs() <= 1e-9 * v.max(1.0),
            "{what}: region {id} volume {} vs {v}",
            a[id]
        );
    }
}

fn assert_identical(c: &Comparison, what: &str) {
    assert_eq!(c.matched_fraction, 1.0, "{what}");
    assert_eq!(c.matches_a.matched, c.a.particles, "{what}");
    let hausdorff = c.interface_hausdorff_mm.expect("measured");
    assert!(hausdorff < 1e-9, "{what}: {hausdorff}");
    assert!(c.interface_mean_mm.expect("measured") < 1e-9, "{what}");
    assert!(c.max_abs_volume_difference < 1e-9, "{what}");
    assert!(c.max_centroid_distance_mm < 1e-9, "{what}");
    assert_eq!(c.min_iou, 1.0, "{what}");
    assert!(
        (c.aggregate_fraction_a - c.aggregate_fraction_b).abs() < 1e-12,
        "{what}"
    );
    assert_eq!(
        c.a.min_dihedral_histogram, c.b.min_dihedral_histogram,
        "{what}"
    );
}

#[test]
fn every_written_format_reads_back_and_compares_as_identical() {
    let (mesh, _) = meshes();
    let dir = tempfile::tempdir().unwrap();
    let c = compare(mesh, mesh, &CompareOptions::default()).unwrap();
    assert_identical(&c, "mesh against itself");
    assert!(
        c.a.particles >= 20,
        "the phantom has particles: {}",
        c.a.particles
    );
    for format in MeshFormat::ALL {
        let name = match format {
            MeshFormat::Dem | MeshFormat::Stl | MeshFormat::Ply => continue,
            MeshFormat::Msh22 => "m.msh",
            MeshFormat::Msh41 => "m41.msh",
            MeshFormat::Msh41Binary => "m41b.msh",
            MeshFormat::Vtu => "m.vtu",
            MeshFormat::Abaqus => "m.inp",
            MeshFormat::Medit => "m.mesh",
            MeshFormat::Xdmf => "m.xdmf",
        };
        let path = dir.path().join(name);
        write_format(mesh, format, &path).unwrap();
        let read = read_mesh(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_same_regions(&read, mesh, name);
        // MEDIT and VTU carry ids only.
        if !matches!(format, MeshFormat::Medit | MeshFormat::Vtu) {
            assert_eq!(
                read.tags.region_name(1),
                Some("matrix"),
                "{name}: the matrix keeps its name"
            );
        }
        assert_identical(
            &compare(mesh, &read, &CompareOptions::default()).unwrap(),
            name,
        );
        // 10-node tets read back as their corners.
        if format != MeshFormat::Medit {
            let quadratic = dir.path().join(format!("q_{name}"));
            tomomesh::export::write_format_order(mesh, format, 2, &quadratic).unwrap();
            let read = read_mesh(&quadratic).unwrap_or_else(|e| panic!("order 2 {name}: {e}"));
            assert_same_regions(&read, mesh, &format!("order 2 {name}"));
        }
    }
}

/// meshio writes VTU, XDMF, MEDIT and Abaqus from our Gmsh 2.2 file; Gmsh itself
/// re-saves it as 4.1 ASCII and binary. tomomesh must read each with the same regions.
#[test]
fn files_from_meshio_and_gmsh_read_with_the_same_regions() {
    let (mesh, _) = meshes();
    let dir = tempfile::tempdir().unwrap();
    let source = dir.path().join("ours.msh");
    write_format(mesh, MeshFormat::Msh22, &source).unwrap();
    let script = r#"
import sys, os, meshio, gmsh
src, out = sys.argv[1], sys.argv[2]
m = meshio.read(src)
tet = m.cells_dict["tetra"]
reg = m.cell_data_dict["gmsh:physical"]["tetra"]
meshio.write(os.path.join(out, "meshio.vtu"), meshio.Mesh(m.points, [("tetra", tet)], cell_data={"gmsh:physical": [reg]}))
meshio.write(os.path.join(out, "meshio.xdmf"), meshio.Mesh(m.points, [("tetra", tet)], cell_data={"domains": [reg]}))
meshio.write(os.path.join(out, "meshio.mesh"), meshio.Mesh(m.points, [("tetra", tet)], cell_data={"medit:ref": [reg]}))
names = {int(v[0]): k for k, v in m.field_data.items() if int(v[1]) == 3}
sets = {names[r]: [(reg == r).nonzero()[0]] for r in sorted(set(reg.tolist()))}
meshio.write(os.path.join(out, "meshio.inp"), meshio.Mesh(m.points, [("tetra", tet)], cell_sets=sets))
gmsh.initialize()
gmsh.option.setNumber("General.Terminal", 0)
gmsh.open(src)
gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
gmsh.option.setNumber("Mesh.SaveAll", 1)
gmsh.write(os.path.join(out, "gmsh41.msh"))
gmsh.option.setNumber("Mesh.Binary", 1)
gmsh.write(os.path.join(out, "gmsh41b.msh"))
gmsh.finalize()
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&source)
        .arg(dir.path())
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for name in [
        "meshio.vtu",
        "meshio.xdmf",
        "meshio.mesh",
        "meshio.inp",
        "gmsh41.msh",
        "gmsh41b.msh",
    ] {
        let read = read_mesh(&dir.path().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_same_regions(&read, mesh, name);
    }
}

fn tomomesh(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn compare_of_two_option_sets_measures_their_differences() {
    let (fine, coarse) = meshes();
    let dir = tempfile::tempdir().unwrap();
    let (a, b, json) = (
        dir.path().join("fine.msh"),
        dir.path().join("coarse.vtu"),
        dir.path().join("cmp.json"),
    );
    write_format(fine, MeshFormat::Msh22, &a).unwrap();
    write_format(coarse, MeshFormat::Vtu, &b).unwrap();
    let o = tomomesh(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "-o",
        json.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("matched 1:1") && table.contains("Hausdorff"),
        "{table}"
    );
    let c: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let number = |key: &str| c[key].as_f64().unwrap_or_else(|| panic!("{key} in {c}"));
    // At 48^3 many particles are two or three voxels across: downscaling by 2 loses
    // or merges about a third of them (0.69 matched with the default imaging).
    let matched = number("matched_fraction");
    assert!((0.5..1.0).contains(&matched), "matched {matched}");
    let (fa, fb) = (
        number("aggregate_fraction_a"),
        number("aggregate_fraction_b"),
    );
    assert!(
        (fa - fb).abs() > 1e-4 && (fa - fb).abs() < 0.05,
        "fractions {fa} {fb}"
    );
    let hausdorff = number("interface_hausdorff_mm");
    // Downscaling by 2 moves interfaces by about a coarse voxel (2 x 1 mm), not more
    // than a few.
    assert!(hausdorff > 0.1 && hausdorff < 6.0, "Hausdorff {hausdorff}");
    assert!(number("interface_mean_mm") < hausdorff);
    let m = &c["matches_a"];
    let sum: u64 = ["matched", "merged", "split", "unmatched"]
        .iter()
        .map(|k| m[k].as_u64().unwrap())
        .sum();
    assert_eq!(sum, c["a"]["particles"].as_u64().unwrap());
    assert_eq!(
        c["pairs"].as_array().unwrap().len() as u64,
        m["matched"].as_u64().unwrap()
    );
}

/// The seed's MATLAB workflow puts every aggregate in one region: particles are
/// then its connected pieces, and all but the touching ones match.
#[test]
fn one_aggregate_region_is_split_into_its_pieces() {
    let (mesh, _) = meshes();
    let mut single = mesh.clone();
    for r in &mut single.tet_region {
        *r = if *r == 1 { 1 } else { 2 };
    }
    let c = compare(mesh, &single, &CompareOptions::default()).unwrap();
    assert!(c.b.particles_from_components && !c.a.particles_from_components);
    assert_eq!(c.aggregate_iou, 1.0);
    // Touching particles join into one piece; a particle whose region is not
    // face-connected gives more than one.
    assert!(
        c.b.particles * 10 >= c.a.particles * 8 && c.b.particles * 10 <= c.a.particles * 12,
        "{} particles, {} pieces",
        c.a.particles,
        c.b.particles
    );
    // Touching particles become one piece: merged, not lost.
    assert_eq!(c.matches_a.matched + c.matches_a.merged, c.a.particles);
}

#[test]
fn same_comparison_for_one_and_two_threads() {
    let (fine, coarse) = meshes();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let c = pool.install(|| compare(fine, coarse, &CompareOptions::default()).unwrap());
        serde_json::to_string(&c).unwrap()
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn unreadable_mesh_exits_3_naming_the_file_and_writes_no_json() {
    let (mesh, _) = meshes();
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.msh");
    write_format(mesh, MeshFormat::Msh22, &good).unwrap();
    let text = std::fs::read_to_string(&good).unwrap();
    let cut = dir.path().join("cut.msh");
    std::fs::write(&cut, &text[..text.len() / 2]).unwrap();
    let surface = dir.path().join("surface.stl");
    std::fs::write(&surface, "solid x\nendsolid x\n").unwrap();
    let json = dir.path().join("cmp.json");
    for bad in [&cut, &surface, &dir.path().join("missing.msh")] {
        let o = tomomesh(&[
            "compare",
            good.to_str().unwrap(),
            bad.to_str().unwrap(),
            "-o",
            json.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(3), "{err}");
        assert!(
            err.contains(&*bad.to_string_lossy()) && err.contains("fix:"),
            "{err}"
        );
        assert!(!json.exists());
    }
    assert!(!Path::new(&json).exists());
}

/// A mesh in metres (as the seed's Gmsh workflow writes it) is flagged as in another
/// frame, and matches itself once B is scaled back to mm.
#[test]
fn a_mesh_in_metres_is_flagged_and_matches_once_scaled() {
    let (mesh, _) = meshes();
    let mut metres = mesh.clone();
    for p in &mut metres.points {
        *p = p.map(|c| c * 1e-3);
    }
    let c = compare(mesh, &metres, &CompareOptions::default()).unwrap();
    assert!(c.frames_differ);
    assert_eq!(c.matched_fraction, 0.0);
    assert!(c.interface.is_none() && c.interface_hausdorff_mm.is_none());
    let scaled = CompareOptions {
        scale_b: 1000.0,
        ..CompareOptions::default()
    };
    let c = compare(mesh, &metres, &scaled).unwrap();
    assert!(!c.frames_differ);
    assert_eq!(c.matched_fraction, 1.0);
    let hausdorff = c.interface_hausdorff_mm.expect("measured");
    assert!(hausdorff < 1e-9, "{hausdorff}");
    assert!(c.min_iou > 0.999 && c.max_abs_volume_difference < 1e-9);
    let bad = CompareOptions {
        scale_b: 0.0,
        ..CompareOptions::default()
    };
    assert!(compare(mesh, &metres, &bad).is_err());
}
