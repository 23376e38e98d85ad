//! The bad-input corpus (`generate.rs`): every damaged file, degenerate scan, bad job
//! file and absurd parameter gets its documented exit code and a message that names
//! the problem and the fix, within a time bound, with no partial output and never
//! Rust's panic message.

mod generate;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The corpus, written once per test binary.
fn corpus() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        generate::write_corpus(dir.path());
        dir
    })
    .path()
}

/// One run of the binary on a corpus file. A job file is an input file (exit 3
/// when unreadable); a value in it that no stage takes is a parameter (exit 2).
struct Case {
    /// The arguments; `{in}` is replaced by the corpus folder, `{out}` by a fresh
    /// output folder.
    args: &'static str,
    /// The documented exit code.
    code: i32,
    /// Words the message must hold (lower case), e.g. the file and the fix.
    says: &'static [&'static str],
    /// Seconds the run may take (a debug build, on two cores).
    seconds: u64,
}

/// What went wrong with one case, or nothing.
fn run(case: &Case) -> Option<String> {
    run_in(case, tempfile::tempdir().unwrap().path())
}

/// [`run`] with its outputs in `out`.
fn run_in(case: &Case, out: &Path) -> Option<String> {
    let args: Vec<String> = case
        .args
        .split_whitespace()
        .map(|a| {
            a.replace("{in}", corpus().to_str().unwrap())
                .replace("{out}", out.to_str().unwrap())
        })
        .collect();
    let mut child = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let limit = Duration::from_secs(case.seconds);
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return Some(format!("{}: still running after {limit:?}", case.args));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).to_lowercase();
    let mut problems = Vec::new();
    if output.status.code() != Some(case.code) {
        problems.push(format!(
            "exit {:?}, not {}",
            output.status.code(),
            case.code
        ));
    }
    if stderr.contains("panicked") || stderr.contains("internal error") {
        problems.push("a panic or internal error".into());
    }
    for word in case.says {
        if !stderr.contains(word) {
            problems.push(format!("no '{word}' in the message"));
        }
    }
    if case.code != 0 {
        // Usage errors (clap's) say what is wrong without a fix line.
        if case.code != 2 && !stderr.contains("fix:") {
            problems.push("no fix in the message".into());
        }
        let left: Vec<PathBuf> = std::fs::read_dir(out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        if !left.is_empty() {
            problems.push(format!("partial output {left:?}"));
        }
    }
    (!problems.is_empty()).then(|| {
        format!(
            "{} ({:.1} s): {}\n  stderr: {}",
            case.args,
            start.elapsed().as_secs_f64(),
            problems.join("; "),
            stderr.trim()
        )
    })
}

fn check(cases: &[Case]) {
    let failures: Vec<String> = cases.iter().filter_map(run).collect();
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The valid scan carries its voxel size (1 mm).
const MESH: &str = "mesh {in}/scan.tif -o {out}/m.msh";

#[test]
fn damaged_files_exit_3_naming_the_file() {
    check(&[
        Case {
            args: "mesh {in}/truncated.tif -o {out}/m.msh --voxel-size 1",
            code: 3,
            says: &["truncated.tif"],
            seconds: 30,
        },
        Case {
            args: "mesh {in}/corrupt_header.tif -o {out}/m.msh --voxel-size 1",
            code: 3,
            says: &["corrupt_header.tif"],
            seconds: 30,
        },
        Case {
            args: "info {in}/not_a_tiff.tif",
            code: 3,
            says: &["not_a_tiff.tif", "tiff"],
            seconds: 30,
        },
        Case {
            args: "label {in}/empty.tif -o {out}/l.tif --voxel-size 1",
            code: 3,
            says: &["empty.tif"],
            seconds: 30,
        },
        Case {
            args: "mesh {in}/truncated.npy -o {out}/m.msh --voxel-size 1",
            code: 3,
            says: &["truncated.npy", "truncated"],
            seconds: 30,
        },
        Case {
            args: "mesh {in}/scan.raw -o {out}/m.msh --voxel-size 1 --dims 10,10,11 --dtype u8",
            code: 3,
            says: &["scan.raw", "1100 bytes", "--dims"],
            seconds: 30,
        },
        Case {
            args: "mesh {in}/scan.raw -o {out}/m.msh --voxel-size 1 --dims 10,10,10 --dtype i64",
            code: 2,
            says: &["i64"],
            seconds: 30,
        },
        Case {
            args: "mesh {in}/nan.npy -o {out}/m.msh --voxel-size 1",
            code: 3,
            says: &["nan.npy", "nan"],
            seconds: 30,
        },
        Case {
            args: "label {in}/inf.npy -o {out}/l.tif --voxel-size 1",
            code: 3,
            says: &["inf.npy", "inf"],
            seconds: 30,
        },
    ]);
}

/// Scans with nothing to mesh: no sample in the air, or no second solid phase.
#[test]
fn degenerate_scans_exit_4_saying_what_is_missing() {
    check(&[
        Case {
            args: "mesh {in}/constant.tif -o {out}/m.msh",
            code: 4,
            says: &["sample mask", "no voxel is brighter"],
            seconds: 60,
        },
        Case {
            args: "mesh {in}/empty_sample.tif -o {out}/m.msh",
            code: 4,
            says: &["no sample stands out of the air"],
            seconds: 60,
        },
        Case {
            args: "label {in}/no_aggregates.tif -o {out}/l.tif",
            code: 4,
            says: &["one solid phase", "--threshold"],
            seconds: 120,
        },
    ]);
}

/// Scans unlike the usual concrete, meshed with every particle: `(arguments,
/// particles meshed, aggregate fraction range)`.
#[test]
fn hard_but_valid_scans_mesh_every_particle() {
    let cases: [(&'static str, u64, [f64; 2]); 4] = [
        // One sphere of 11 voxels' radius: 21 % of the sample, at its axis.
        (
            "mesh {in}/one_giant_particle.tif -o {out}/m.msh --sieve-radius 2",
            1,
            [0.19, 0.23],
        ),
        // Overlapping spheres, three quarters of the sample: the polarity cannot be
        // inferred from which phase is the larger, so the modality is given.
        (
            "mesh {in}/all_aggregate.tif -o {out}/m.msh --sieve-radius 2 --modality neutron",
            90,
            [0.65, 0.80],
        ),
        // The sample's surface on the volume's sides; two spheres, 1.5 % of it.
        (
            "mesh {in}/touching_the_border.tif -o {out}/m.msh --sieve-radius 2",
            2,
            [0.012, 0.018],
        ),
        // Voxels 0.5 x 0.5 x 1 mm: the two spheres of voxels are ellipsoids.
        (
            "mesh {in}/anisotropic.tif -o {out}/m.msh --sieve-radius 1",
            2,
            [0.02, 0.035],
        ),
    ];
    let mut failures = Vec::new();
    for (args, particles, [lo, hi]) in cases {
        let out = tempfile::tempdir().unwrap();
        let case = Case {
            args,
            code: 0,
            says: &[],
            seconds: 300,
        };
        if let Some(problem) = run_in(&case, out.path()) {
            failures.push(problem);
            continue;
        }
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.path().join("m.json")).unwrap()).unwrap();
        let meshed = summary["particles_meshed"].as_u64().unwrap();
        let fraction = summary["aggregate_volume_fraction"].as_f64().unwrap();
        let enough = if particles >= 90 {
            meshed >= particles
        } else {
            meshed == particles
        };
        if !enough || !(lo..=hi).contains(&fraction) {
            failures.push(format!(
                "{args}: {meshed} particles (expected {particles}), aggregate fraction {fraction:.4} (expected {lo}..{hi})"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Labels beyond u16: written as u32, read back by `info` with every label.
#[test]
fn more_particles_than_u16_labels_hold() {
    check(&[Case {
        args:
            "label {in}/many_particles.tif -o {in}/many_labels.tif --voxel-size 1 --sieve-radius 1",
        code: 0,
        says: &[],
        seconds: 300,
    }]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(corpus().join("many_labels.json")).unwrap()).unwrap();
    let kept = report["particles"].as_u64().unwrap();
    assert!(kept > 70_000, "{kept} particles");
    let info = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(["info", corpus().join("many_labels.tif").to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains(", u32"), "{text}");
    // Labels 2.. are the particles: the largest is one above their count.
    assert!(
        text.contains(&format!("max {}", kept + 1)),
        "{kept}: {text}"
    );
}

#[test]
fn bad_job_files_exit_3_and_bad_values_2_naming_the_key() {
    check(&[
        Case {
            args: "mesh {in}/scan.tif -o {out}/m.msh --voxel-size 1 --config {in}/bad_syntax.toml",
            code: 3,
            says: &["bad_syntax.toml", "line"],
            seconds: 10,
        },
        Case {
            args: "mesh {in}/scan.tif -o {out}/m.msh --voxel-size 1 --config {in}/unknown_key.toml",
            code: 3,
            says: &["max_tet_volum"],
            seconds: 10,
        },
        Case {
            args: "mesh {in}/scan.tif -o {out}/m.msh --voxel-size 1 --config {in}/wrong_type.toml",
            code: 3,
            says: &["max_tet_volume"],
            seconds: 10,
        },
        Case {
            args:
                "mesh {in}/scan.tif -o {out}/m.msh --voxel-size 1 --config {in}/absurd_value.toml",
            code: 2,
            // The command line names the key by its flag.
            says: &["--sieve-radius", "-4"],
            seconds: 10,
        },
        Case {
            args: "mesh {in}/scan.tif -o {out}/m.msh --voxel-size 1 --config {in}/missing.toml",
            code: 3,
            says: &["missing.toml"],
            seconds: 10,
        },
    ]);
}

/// Negative, zero, not-a-number and huge values, refused before any work.
#[test]
fn absurd_parameters_exit_2_before_any_work() {
    let cases: Vec<(&str, &[&str])> = vec![
        ("--voxel-size -1", &["--voxel-size"]),
        ("--voxel-size 0", &["--voxel-size"]),
        ("--voxel-size nan", &["--voxel-size"]),
        ("--voxel-size 1e300", &["--voxel-size"]),
        ("--sieve-radius -2", &["--sieve-radius"]),
        ("--sieve-radius inf", &["--sieve-radius"]),
        ("--edge-length 0", &["--edge-length"]),
        ("--edge-length 1e9", &["--edge-length"]),
        ("--max-tet-volume -1", &["--max-tet-volume"]),
        ("--downscale 0", &["--downscale"]),
        ("--downscale 100000", &["--downscale"]),
        ("--iterations 1000000000", &["--iterations"]),
        ("--strength 7", &["--strength"]),
        ("--itz -0.1", &["--itz"]),
        ("--neck-ratio 2", &["--neck-ratio"]),
        ("--sample-margin -1", &["--sample-margin"]),
    ];
    let cases: Vec<Case> = cases
        .into_iter()
        .map(|(flags, says)| Case {
            args: Box::leak(format!("{MESH} {flags}").into_boxed_str()),
            code: 2,
            says,
            seconds: 10,
        })
        .collect();
    check(&cases);
}

/// Writes a copy of the corpus into `TOMOMESH_CORPUS_DIR` to try by hand.
#[test]
#[ignore]
fn write_the_corpus() {
    let dir = PathBuf::from(std::env::var("TOMOMESH_CORPUS_DIR").expect("TOMOMESH_CORPUS_DIR"));
    std::fs::create_dir_all(&dir).unwrap();
    generate::write_corpus(&dir);
}
