//! The repository's Snakemake workflow (`examples/snakemake/Snakefile`) on three
//! phantoms with `--cores 2`: a `tomomesh run --scan` job per scan and the batch
//! summary gathered; run again, Snakemake finds nothing to do; a scan that changed
//! is meshed again alone. Snakemake (PyPI) is installed by `.ci/install-deps`; in CI
//! its absence fails the test.

use std::path::Path;
use std::process::{Command, Output};

const SNAKEFILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/snakemake/Snakefile");

fn tomomesh(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap()
}

fn snakemake(cwd: &Path) -> Output {
    Command::new("python3")
        .args([
            "-m",
            "snakemake",
            "-s",
            SNAKEFILE,
            "--cores",
            "2",
            "--config",
        ])
        .args([
            "job=job.toml",
            "scans=scans",
            "out=out",
            concat!("tomomesh=", env!("CARGO_BIN_EXE_tomomesh")),
        ])
        .current_dir(cwd)
        .output()
        .expect("python3 runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn snakemake_installed() -> bool {
    let found = Command::new("python3")
        .args(["-m", "snakemake", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found && std::env::var_os("CI").is_some() {
        panic!("snakemake is missing: run `bash .ci/install-deps`");
    }
    if !found {
        eprintln!("skipped: snakemake is missing (bash .ci/install-deps installs it)");
    }
    found
}

/// Rows of the batch summary (no quoted cells when every scan meshed).
fn rows(dir: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(dir.join("out/batch.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn the_snakemake_workflow_meshes_each_scan_once_and_gathers_the_batch() {
    if !snakemake_installed() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::create_dir(d.join("scans")).unwrap();
    for seed in 1..=3 {
        let work = d.join(format!("p{seed}"));
        let o = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
            .args([
                "phantom",
                "--size",
                "40",
                "--seed",
                &seed.to_string(),
                "--out",
            ])
            .arg(&work)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
        std::fs::rename(work.join("scan.tif"), d.join(format!("scans/s{seed}.tif"))).unwrap();
    }
    // The job file without an [input]: each of the workflow's jobs gives its scan.
    let template = String::from_utf8(tomomesh(&["config", "--job"], d).stdout).unwrap();
    let job = template.replace("scan = \"scan.tif\"", "");
    std::fs::write(
        d.join("job.toml"),
        job.replace("\"vtu\",", "\"vtu\", \"inp\","),
    )
    .unwrap();

    let o = snakemake(d);
    assert!(o.status.success(), "{}", text(&o));
    let table = rows(d);
    let header = &table[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(table.len(), 4, "a row per scan: {table:?}");
    for (row, seed) in table[1..].iter().zip(1..) {
        assert!(
            row[col("scan")].ends_with(&format!("s{seed}.tif")),
            "{row:?}"
        );
        assert_eq!(row[col("outcome")], "meshed");
        assert_eq!(row[col("particles_in")], row[col("particles_meshed")]);
        assert_eq!(row[col("quality_bound_met")], "true");
        let folder = d.join(format!("out/s{seed}"));
        for name in [
            "mesh.msh",
            "mesh.vtu",
            "mesh.inp",
            "mesh.json",
            "REPORT.html",
        ] {
            assert!(folder.join(name).is_file(), "{name} of s{seed}");
        }
    }
    let html = std::fs::read_to_string(d.join("out/batch.html")).unwrap();
    assert_eq!(html.matches("<tr").count(), 4);

    // Nothing changed: nothing to do.
    let o = snakemake(d);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("Nothing to be done"), "{}", text(&o));
    // One scan changed: it alone is meshed again, then the summary.
    let stamp = std::fs::metadata(d.join("out/s1/mesh.json"))
        .unwrap()
        .modified()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1100));
    let scan = d.join("scans/s2.tif");
    std::fs::write(&scan, std::fs::read(&scan).unwrap()).unwrap();
    let o = snakemake(d);
    assert!(o.status.success(), "{}", text(&o));
    let modified = |s: &str| {
        std::fs::metadata(d.join(format!("out/{s}/mesh.json")))
            .unwrap()
            .modified()
            .unwrap()
    };
    assert_eq!(modified("s1"), stamp, "s1 is not meshed again");
    assert!(modified("s2") > stamp, "s2 is meshed again");
}
