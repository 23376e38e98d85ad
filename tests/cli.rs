//! The command line: documented exit codes, messages that say what to fix, and no
//! output files when a run fails.

use std::path::Path;
use std::process::{Command, Output};

fn tomomesh(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn missing_input_exits_3_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let o = tomomesh(&["mesh", "/nonexistent/scan.tif", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("/nonexistent/scan.tif") && stderr(&o).contains("fix:"));
    assert!(files_in(dir.path()).is_empty());
}

#[test]
fn unknown_voxel_size_exits_3_with_the_fix() {
    use ndarray_npy::WriteNpyExt;
    let dir = tempfile::tempdir().unwrap();
    let npy = dir.path().join("scan.npy");
    ndarray::Array3::<u16>::zeros((8, 8, 8))
        .write_npy(std::fs::File::create(&npy).unwrap())
        .unwrap();
    let out = dir.path().join("m.msh");
    let o = tomomesh(&["mesh", npy.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("--voxel-size"), "{}", stderr(&o));
    assert_eq!(files_in(dir.path()), vec!["scan.npy"]);
}

/// `dir/flat.npy`: 16^3 voxels of one grey value, a scan without a sample in it.
fn flat_scan(dir: &Path) -> std::path::PathBuf {
    use ndarray_npy::WriteNpyExt;
    let npy = dir.join("flat.npy");
    ndarray::Array3::<u16>::from_elem((16, 16, 16), 7)
        .write_npy(std::fs::File::create(&npy).unwrap())
        .unwrap();
    npy
}

#[test]
fn a_scan_without_a_sample_exits_4_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let npy = flat_scan(dir.path());
    let out = dir.path().join("m.msh");
    let o = tomomesh(&[
        "mesh",
        npy.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--voxel-size",
        "0.1",
    ]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert_eq!(files_in(dir.path()), vec!["flat.npy"]);
}

/// An output in a folder that does not exist is refused before any work (this scan
/// would fail its imaging with 4 after reading): exit 6, the folder and the fix
/// named, nothing written.
#[test]
fn an_output_in_a_missing_folder_exits_6_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let npy = flat_scan(dir.path());
    let missing = dir.path().join("no-such-folder");
    for (command, name) in [("mesh", "m.msh"), ("label", "l.tif")] {
        let out = missing.join(name);
        let o = tomomesh(&[
            command,
            npy.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--voxel-size",
            "0.1",
        ]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(6), "{command}: {e}");
        assert!(
            e.contains("no-such-folder") && e.contains("does not exist"),
            "{e}"
        );
        assert!(e.contains("mkdir"), "{e}");
        assert_eq!(files_in(dir.path()), vec!["flat.npy"]);
    }
}

#[test]
fn bad_parameters_exit_2() {
    for args in [
        vec!["mesh", "x.tif", "-o", "y.msh", "--threshold", "high"],
        vec!["mesh", "x.tif"],
        vec!["frobnicate"],
        vec!["info", "x.raw", "--dims", "1,2"],
        vec!["mesh", "x.tif", "-o", "y.msh", "--pores", "holes"],
        vec!["phantom", "--out", "p", "--pore-diameter", "5"],
        vec!["phantom", "--out", "p", "--pore-diameter", "9,5"],
        vec!["mesh", "x.tif", "-o", "y.msh", "--size=-1"],
        vec!["mesh", "x.tif", "-o", "y.msh", "--grading=0"],
        vec![
            "mesh",
            "x.tif",
            "-o",
            "y.msh",
            "--min-size",
            "2",
            "--max-size",
            "1",
        ],
        vec![
            "mesh",
            "x.tif",
            "-o",
            "y.msh",
            "--size",
            "1",
            "--edge-length",
            "1",
        ],
        vec![
            "surface",
            "x.tif",
            "-o",
            "y.ply",
            "--size",
            "1",
            "--no-remesh",
        ],
        vec!["mesh", "x.tif", "-o", "y.msh", "--itz", "0"],
    ] {
        let o = tomomesh(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn info_reports_shape_type_and_voxel_size() {
    let dir = tempfile::tempdir().unwrap();
    let o = tomomesh(&[
        "phantom",
        "--size",
        "32",
        "--seed",
        "2",
        "--out",
        dir.path().to_str().unwrap(),
        "--voxel-size",
        "0.25",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        files_in(dir.path()),
        vec!["scan.tif", "truth.json", "truth_labels.tif"]
    );
    let o = tomomesh(&["info", dir.path().join("scan.tif").to_str().unwrap()]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("32 x 32 x 32") && text.contains("u16"),
        "{text}"
    );
    assert!(text.contains("0.250000 x 0.250000 x 0.250000 mm"), "{text}");
    assert!(text.contains("percentiles: p1 "), "{text}");
}

#[test]
fn label_writes_labels_on_the_scan_grid_with_tables_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = tomomesh(&[
        "phantom",
        "--size",
        "48",
        "--seed",
        "3",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = d.join("labels.tif");
    let o = tomomesh(&[
        "label",
        d.join("scan.tif").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--sieve-radius",
        "1.5",
        "--polarity",
        "dark",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for name in [
        "labels.tif",
        "labels.csv",
        "labels.json",
        "labels_sieve.csv",
        "labels_sieve.svg",
        "labels_histogram.csv",
        "labels_histogram.svg",
    ] {
        assert!(d.join(name).exists(), "{name} missing");
    }
    let scan = tomomesh::io::read_volume(&d.join("scan.tif"), &Default::default()).unwrap();
    let labels = tomomesh::io::read_volume(&out, &Default::default()).unwrap();
    assert_eq!(labels.data.shape(), scan.data.shape());
    assert_eq!(labels.voxel_size, scan.voxel_size);
    let tomomesh::model::AnyVolume::U16(l) = labels.data else {
        panic!("u16 labels")
    };
    let particles: std::collections::BTreeSet<u16> =
        l.iter().copied().filter(|&v| v >= 2).collect();
    let csv = std::fs::read_to_string(d.join("labels.csv")).unwrap();
    assert_eq!(csv.lines().count() - 1, particles.len());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("labels.json")).unwrap()).unwrap();
    assert_eq!(
        report["particles"].as_u64().unwrap() as usize,
        particles.len()
    );
    assert_eq!(report["labelling"]["polarity_inferred"], false);
    for svg in ["labels_sieve.svg", "labels_histogram.svg"] {
        let text = std::fs::read_to_string(d.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg")
                && text.trim_end().ends_with("</svg>")
                && text.contains("<polyline"),
            "{svg}"
        );
    }
}

/// `label --pores region`: pores after the particles in the label volume, their
/// measures and size curve beside it, their count in the JSON.
#[test]
fn label_with_pores_apart_writes_the_pores_after_the_particles() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = tomomesh(&[
        "phantom",
        "--size",
        "64",
        "--seed",
        "2",
        "--xray",
        "--pores",
        "30",
        "--pore-diameter",
        "5,8",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = d.join("labels.tif");
    let o = tomomesh(&[
        "label",
        d.join("scan.tif").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--pores",
        "region",
        "--pore-min-radius",
        "1.2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("pores: "));
    for name in [
        "labels_pores.csv",
        "labels_pores_size.csv",
        "labels_pores_size.svg",
    ] {
        assert!(d.join(name).exists(), "{name} missing");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("labels.json")).unwrap()).unwrap();
    let particles = report["particles"].as_u64().unwrap() as u16;
    let pores = report["pores"].as_u64().unwrap() as u16;
    assert!(pores >= 5, "{pores} pores");
    assert_eq!(
        report["first_pore_label"].as_u64(),
        Some(u64::from(particles) + 2)
    );
    let labels = tomomesh::io::read_volume(&out, &Default::default()).unwrap();
    let tomomesh::model::AnyVolume::U16(l) = labels.data else {
        panic!("u16 labels")
    };
    let present: std::collections::BTreeSet<u16> = l.iter().copied().filter(|&v| v >= 2).collect();
    assert_eq!(
        present,
        (2..particles + 2 + pores).collect(),
        "particles 2..{}, then pores",
        particles + 1
    );
    let csv = std::fs::read_to_string(d.join("labels_pores.csv")).unwrap();
    assert_eq!(csv.lines().count() - 1, usize::from(pores));
}

#[test]
fn printed_config_reads_back_and_bad_keys_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = tomomesh(&["config"]);
    assert!(o.status.success());
    let config = d.join("job.toml");
    std::fs::write(&config, &o.stdout).unwrap();
    let parsed: tomomesh::pipeline::JobConfig =
        toml::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    assert_eq!(parsed.downscale, 1);
    assert_eq!(
        parsed.labelling.separation,
        tomomesh::labelling::Separation::Watershed {
            h_mm: None,
            neck_ratio: 0.0
        }
    );

    let o = tomomesh(&[
        "phantom",
        "--size",
        "40",
        "--seed",
        "4",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scan = d.join("scan.tif");
    let out = d.join("l.tif");
    let o = tomomesh(&[
        "label",
        scan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    let bad = d.join("bad.toml");
    std::fs::write(&bad, "sieve_radius = 2.0\n").unwrap();
    let o = tomomesh(&[
        "label",
        scan.to_str().unwrap(),
        "-o",
        d.join("m.tif").to_str().unwrap(),
        "--config",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3));
    assert!(
        stderr(&o).contains("bad.toml") && stderr(&o).contains("sieve_radius"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("m.tif").exists());
}

#[test]
fn given_cylinder_and_margin_set_the_sample() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = tomomesh(&[
        "phantom",
        "--size",
        "40",
        "--seed",
        "6",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("truth.json")).unwrap()).unwrap();
    let c = &truth["cylinder"];
    let arg = format!(
        "{},{},{},{},{}",
        c["centre"][0], c["centre"][1], c["radius"], c["z_min"], c["z_max"]
    );
    let scan = d.join("scan.tif");
    let run = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let mut args = vec![
            "label",
            scan.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--cylinder",
            &arg,
        ];
        args.extend_from_slice(extra);
        let o = tomomesh(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
                .unwrap();
        report["labelling"]["sample"]["cylinder"]["radius"]
            .as_f64()
            .unwrap()
    };
    let r = c["radius"].as_f64().unwrap();
    assert!((run("a.tif", &[]) - r).abs() < 1e-9);
    assert!((run("b.tif", &["--sample-margin", "1.0"]) - (r - 1.0)).abs() < 1e-9);
    let o = tomomesh(&[
        "label",
        scan.to_str().unwrap(),
        "-o",
        d.join("c.tif").to_str().unwrap(),
        "--cylinder",
        "1,2,3",
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_zero_downscaling_factor_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let o = tomomesh(&[
        "phantom",
        "--size",
        "32",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.path().join("m.msh");
    let scan = dir.path().join("scan.tif");
    let o = tomomesh(&[
        "mesh",
        scan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--grey-downscale",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--grey-downscale"), "{}", stderr(&o));
    assert!(!out.exists());
}

/// A box sample given on the command line is the labels' sample; a malformed box,
/// or a container wall that does not fit the phantom, exits 2 and writes nothing.
#[test]
fn given_box_sets_the_sample_and_bad_boxes_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = tomomesh(&["phantom", "--size", "32", "--out", d.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scan = d.join("scan.tif");
    let out = d.join("boxed.tif");
    let o = tomomesh(&[
        "label",
        scan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--box",
        "10,38,11,37,6,42",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.with_extension("json")).unwrap())
            .unwrap();
    let b = &report["labelling"]["sample"]["box"];
    assert_eq!(b["min"][0].as_f64(), Some(10.0), "{report}");
    assert_eq!(b["max"][2].as_f64(), Some(42.0), "{report}");
    let before = files_in(d);
    for bad in ["1,2,3", "10,5,11,37,6,42"] {
        let o = tomomesh(&[
            "label",
            scan.to_str().unwrap(),
            "-o",
            d.join("bad.tif").to_str().unwrap(),
            "--box",
            bad,
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("--box") && stderr(&o).contains("fix:"));
    }
    let o = tomomesh(&[
        "phantom",
        "--size",
        "32",
        "--container-wall",
        "9",
        "--out",
        d.join("walled").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(files_in(d), before);
}

#[test]
fn format_lists_every_mesh_format_and_a_bad_name_exits_2_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = tomomesh(&[
        "phantom",
        "--size",
        "40",
        "--seed",
        "3",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scan = d.join("scan.tif");
    let out = d.join("mesh").join("m.msh");
    std::fs::create_dir(d.join("mesh")).unwrap();
    let args = |formats: &str| {
        vec![
            "mesh".to_string(),
            scan.to_str().unwrap().to_string(),
            "-o".into(),
            out.to_str().unwrap().to_string(),
            "--format".into(),
            formats.to_string(),
        ]
    };
    let run = |formats: &str| {
        let a = args(formats);
        tomomesh(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let o = run("msh,xdmff");
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("'xdmff' is not a mesh format"),
        "{}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains("msh41"),
        "names the formats: {}",
        stderr(&o)
    );
    assert!(files_in(&d.join("mesh")).is_empty());

    let o = run("msh41,msh,msh41b,vtu,inp,mesh");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        files_in(&d.join("mesh")),
        [
            "m.html",
            "m.inp",
            "m.json",
            "m.mesh",
            "m.msh",
            "m.vtu",
            "m_faces.vtu",
            "m_v22.msh",
            "m_v41b.msh"
        ]
    );
    let first = std::fs::read_to_string(d.join("mesh/m.msh")).unwrap();
    assert!(
        first.starts_with("$MeshFormat\n4.1 0 8"),
        "the first Gmsh format is at -o"
    );
    let binary = std::fs::read(d.join("mesh/m_v41b.msh")).unwrap();
    assert!(binary.starts_with(b"$MeshFormat\n4.1 1 8\n\x01\0\0\0"));
}

#[test]
fn presets_remake_the_published_workflows_and_refuse_unknown_names() {
    for name in ["seed-workflow1", "seed-workflow2"] {
        let o = tomomesh(&["config", "--preset", name]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let printed = tomomesh::pipeline::JobConfig::from_toml(&String::from_utf8_lossy(&o.stdout))
            .expect("the printed preset is a job file");
        let preset = tomomesh::pipeline::JobConfig::preset(name).unwrap();
        assert_eq!(printed.to_toml(), preset.to_toml());
        assert_ne!(
            preset.to_toml(),
            tomomesh::pipeline::JobConfig::default().to_toml()
        );
    }
    let o = tomomesh(&["config", "--preset", "gibbon"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("seed-workflow1"), "{}", stderr(&o));

    let d = tempfile::tempdir().unwrap();
    let ph = d.path().join("ph");
    let o = tomomesh(&[
        "phantom",
        "--size",
        "40",
        "--seed",
        "7",
        "--out",
        ph.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let scan = ph.join("scan.tif");
    let out = d.path().join("wf2.msh");
    let o = tomomesh(&[
        "mesh",
        scan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--preset",
        "seed-workflow2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // The preset's formats: Gmsh 4.1 and XDMF.
    assert!(std::fs::read_to_string(&out)
        .unwrap()
        .starts_with("$MeshFormat\n4.1 0 8"));
    assert!(d.path().join("wf2.xdmf").exists() && d.path().join("wf2.h5").exists());
    let o = tomomesh(&[
        "mesh",
        scan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--preset",
        "seed-workflow2",
        "--config",
        "x.toml",
    ]);
    assert_eq!(o.status.code(), Some(2), "--preset and --config conflict");
}

/// A 40^3 phantom's folder (scan.tif, truth_labels.tif) in `dir`.
fn small_phantom(dir: &Path) -> std::path::PathBuf {
    let work = dir.join("p");
    let o = tomomesh(&[
        "phantom",
        "--size",
        "40",
        "--seed",
        "1",
        "--out",
        work.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    work
}

/// A job that does not fit in the memory left is refused before the stage that
/// would run out, with the estimate and the fix, and writes nothing.
#[test]
fn a_job_too_large_for_the_memory_is_refused_before_the_stage() {
    let dir = tempfile::tempdir().unwrap();
    let work = small_phantom(dir.path());
    let scan = work.join("scan.tif");
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    // 64 000 voxels need 1.3 MB for the imaging, 11 248 voxel faces 5.6 MB for the
    // surface stage, 3 877 surface triangles 5.8 MB for TetGen (MB of 2^20 bytes
    // in the variable).
    for (mb, stage) in [
        ("1", "imaging and labelling"),
        ("5", "surface (extraction"),
        ("5.45", "tetrahedralization"),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
            .args(["mesh", scan.to_str().unwrap(), "-o"])
            .arg(out.join("m.msh"))
            .env("TOMOMESH_MEMORY_MB", mb)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(4), "{mb} MB: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains(stage) && e.contains("more memory, but") && e.contains("fix:"),
            "{mb} MB: {e}"
        );
        assert!(files_in(&out).is_empty(), "{mb} MB: nothing written");
    }
}

/// `tomomesh surface` holds its lengths against the labels' extent before any work.
#[test]
fn surface_refuses_a_length_beyond_the_labels_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let work = small_phantom(dir.path());
    let labels = work.join("truth_labels.tif");
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let ply = out.join("s.ply");
    let o = tomomesh(&[
        "surface",
        labels.to_str().unwrap(),
        "-o",
        ply.to_str().unwrap(),
        "--edge-length",
        "5000",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--edge-length") && stderr(&o).contains("fix:"));
    assert!(files_in(&out).is_empty());
}
