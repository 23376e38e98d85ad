//! `tomomesh run JOB.toml`: the job file `config --job` prints runs as it is,
//! paths are the job file's, a batch meshes each scan into its folder and sums
//! them up (a failed scan is a row, not the end), and a bad job file is refused
//! with its key named before anything is written.

use std::path::Path;
use std::process::{Command, Output};

use tomomesh::pipeline::MESH_STAGES;

fn tomomesh(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `dir/NAME.tif`, a small phantom's scan.
fn phantom_scan(dir: &Path, name: &str, seed: u64) {
    let work = dir.join(format!("phantom-{name}"));
    let o = tomomesh(
        &[
            "phantom",
            "--size",
            "40",
            "--seed",
            &seed.to_string(),
            "--out",
            work.to_str().unwrap(),
        ],
        dir,
    );
    assert!(o.status.success(), "{}", text(&o));
    std::fs::rename(work.join("scan.tif"), dir.join(format!("{name}.tif"))).unwrap();
    std::fs::remove_dir_all(work).unwrap();
}

/// The template with its `[input]` lines replaced.
fn job_file(dir: &Path, input: &str) -> std::path::PathBuf {
    let o = tomomesh(&["config", "--job"], dir);
    assert!(o.status.success());
    let template = String::from_utf8(o.stdout).unwrap();
    assert!(template.contains("scan = \"scan.tif\""), "{template}");
    let path = dir.join("job.toml");
    std::fs::write(&path, template.replace("scan = \"scan.tif\"", input)).unwrap();
    path
}

#[test]
fn the_printed_job_file_runs_from_anywhere_with_its_own_paths() {
    let dir = tempfile::tempdir().unwrap();
    let jobs = dir.path().join("jobs");
    std::fs::create_dir(&jobs).unwrap();
    phantom_scan(&jobs, "a", 1);
    let job = job_file(&jobs, "scan = \"a.tif\"");
    // Run from elsewhere: the scan and the output folder are the job file's.
    let o = tomomesh(&["run", job.to_str().unwrap()], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = jobs.join("out");
    for name in [
        "mesh.msh",
        "mesh.vtu",
        "mesh_faces.vtu",
        "mesh.json",
        "REPORT.html",
    ] {
        assert!(out.join(name).is_file(), "{name}: {}", text(&o));
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("mesh.json")).unwrap()).unwrap();
    assert_eq!(summary["particles_in"], summary["particles_meshed"]);
    assert!(summary["quality"]["bound_met"].as_bool().unwrap());
    assert!(!out.join("batch.csv").exists(), "one scan is not a batch");
    // Not on a terminal, the progress is a line per stage on stderr, in order.
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), MESH_STAGES.len(), "{stderr}");
    for (line, stage) in lines.iter().zip(MESH_STAGES) {
        assert!(
            line.starts_with(&format!("{stage}: ")) && line.ends_with(" s"),
            "{stderr}"
        );
    }
    let o = tomomesh(&["run", "--quiet", job.to_str().unwrap()], dir.path());
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(o.stderr.is_empty(), "--quiet: {}", text(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("quality bound met"));
}

#[test]
fn a_batch_meshes_each_scan_into_its_folder_and_goes_on_past_a_failed_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("scans")).unwrap();
    for (name, seed) in [("s1", 1), ("s2", 2), ("s3", 3)] {
        phantom_scan(&d.join("scans"), name, seed);
    }
    // A constant volume: nothing to mesh (exit 4), and the batch goes on.
    let blank = ndarray::Array3::<u16>::zeros((20, 20, 20));
    ndarray_npy::write_npy(d.join("blank.npy"), &blank).unwrap();
    let job = job_file(
        d,
        "scans = [\"blank.npy\", \"scans/s*.tif\"]\nvoxel_size = 0.75",
    );
    let o = tomomesh(&["run", job.to_str().unwrap()], d);
    assert_eq!(
        o.status.code(),
        Some(4),
        "the failed scan's code: {}",
        text(&o)
    );
    let out = d.join("out");
    assert!(!out.join("blank").exists(), "no folder for the failed scan");
    let csv = std::fs::read_to_string(out.join("batch.csv")).unwrap();
    let mut rows = csv::rows(&csv);
    let header = rows.remove(0);
    assert_eq!(rows.len(), 4, "{csv}");
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert!(rows[0][col("scan")].ends_with("blank.npy"));
    assert_eq!(rows[0][col("exit_code")], "4");
    for (row, name) in rows[1..].iter().zip(["s1", "s2", "s3"]) {
        assert_eq!(row[col("outcome")], "meshed", "{csv}");
        let json: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join(name).join("mesh.json")).expect("the scan's summary"),
        )
        .unwrap();
        assert_eq!(row[col("tets")], json["tets"].to_string(), "{name}");
        assert!(
            out.join(name).join("REPORT.html").is_file(),
            "{name}'s report"
        );
        assert_eq!(
            row[col("particles_meshed")],
            json["particles_in"].to_string()
        );
        assert_eq!(row[col("quality_bound_met")], "true");
    }
    let html = std::fs::read_to_string(out.join("batch.html")).unwrap();
    assert_eq!(
        html.matches("<tr").count(),
        5,
        "a header and a row per scan"
    );
    assert!(
        html.contains("class=\"failed\"") && html.contains("href=\"s2/REPORT.html\""),
        "each scan links its report: {html}"
    );
    assert!(!html.contains("http"), "nothing fetched");
}

#[test]
fn bad_job_files_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    phantom_scan(d, "a", 1);
    let cases = [
        ("scan = \"a.tif\"\nvoxel = 1", "unknown field `voxel`"),
        ("scan = \"missing.tif\"", "missing.tif does not exist"),
        ("scans = [\"none/*.tif\"]", "matches no file"),
        (
            "scan = \"a.tif\"\nscans = [\"a.tif\"]",
            "both `input.scan` and `input.scans`",
        ),
        ("scans = [\"a.tif\", \"./a.tif\"]", "would both write"),
        ("scan = \"a.tif\"\nvoxel_size = -1", "`input.voxel_size`"),
        ("# no scan", "no scan"),
    ];
    for (input, expected) in cases {
        let job = job_file(d, input);
        let o = tomomesh(&["run", job.to_str().unwrap()], d);
        assert_eq!(o.status.code(), Some(3), "{input}: {}", text(&o));
        assert!(
            text(&o).contains(expected)
                && text(&o).contains("job.toml")
                && text(&o).contains("fix:"),
            "{input}: {}",
            text(&o)
        );
        assert!(!d.join("out").exists(), "{input}: nothing written");
    }
    // The stage tables' values are checked too, and the formats have one key.
    let job = job_file(d, "scan = \"a.tif\"");
    let template = std::fs::read_to_string(&job).unwrap();
    for (from, to, expected) in [
        ("order = 1", "order = 3", "order"),
        (
            "cohesive = \"none\"",
            "cohesive = \"none\"\nformats = [\"vtu\"]",
            "output.formats",
        ),
    ] {
        std::fs::write(&job, template.replacen(from, to, 1)).unwrap();
        let o = tomomesh(&["run", job.to_str().unwrap()], d);
        assert_eq!(o.status.code(), Some(3), "{to}: {}", text(&o));
        assert!(text(&o).contains(expected), "{to}: {}", text(&o));
        assert!(!d.join("out").exists(), "{to}: nothing written");
    }
}

/// Enough CSV for the batch summary: quoted cells may hold commas and newlines.
mod csv {
    pub fn rows(text: &str) -> Vec<Vec<String>> {
        let (mut rows, mut row, mut cell) = (Vec::new(), Vec::new(), String::new());
        let mut quoted = false;
        let mut chars = text.chars().peekable();
        while let Some(c) = chars.next() {
            match (c, quoted) {
                ('"', true) if chars.peek() == Some(&'"') => {
                    cell.push('"');
                    chars.next();
                }
                ('"', _) => quoted = !quoted,
                (',', false) => row.push(std::mem::take(&mut cell)),
                ('\n', false) => {
                    row.push(std::mem::take(&mut cell));
                    rows.push(std::mem::take(&mut row));
                }
                (c, _) => cell.push(c),
            }
        }
        rows
    }
}

#[test]
fn run_overrides_and_gather_refuse_what_they_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    phantom_scan(d, "a", 1);
    let job = job_file(d, "scan = \"a.tif\"");
    let o = tomomesh(&["run", job.to_str().unwrap(), "--out", "elsewhere"], d);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--scan"), "{}", text(&o));
    let o = tomomesh(
        &[
            "run",
            job.to_str().unwrap(),
            "--scan",
            "b.tif",
            "--out",
            "o",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("b.tif does not exist"), "{}", text(&o));
    assert!(!d.join("o").exists() && !d.join("out").exists());
    // A scan that fails leaves no folder behind.
    ndarray_npy::write_npy(
        d.join("blank.npy"),
        &ndarray::Array3::<u16>::zeros((20, 20, 20)),
    )
    .unwrap();
    let o = tomomesh(
        &[
            "run",
            job.to_str().unwrap(),
            "--scan",
            "blank.npy",
            "--out",
            "o",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(
        text(&o).contains("give `voxel_size`"),
        "the key: {}",
        text(&o)
    );
    assert!(!d.join("o").exists(), "no empty folder left");
    // A JSON file that is not a run's summary.
    std::fs::write(d.join("other.json"), "{\"tets\": []}").unwrap();
    let o = tomomesh(&["gather", "--out", "sum", "other.json"], d);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("other.json") && text(&o).contains("not a mesh summary"));
    assert!(!d.join("sum").exists(), "nothing written");
    // The scan given is meshed into the folder given, relative to where run is called.
    let o = tomomesh(
        &[
            "run",
            job.to_str().unwrap(),
            "--scan",
            "a.tif",
            "--out",
            "o",
            "-q",
        ],
        d,
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = tomomesh(&["gather", "--out", "sum", "o/mesh.json"], d);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let csv = std::fs::read_to_string(d.join("sum/batch.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert!(
        csv.lines().nth(1).unwrap().contains("a.tif,meshed,0,"),
        "{csv}"
    );
}
