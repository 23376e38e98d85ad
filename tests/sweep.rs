//! `tomomesh sweep`: random phantoms through the whole pipeline. Ten small cases
//! (the CI's share of the hundred of docs/benchmarks.md) mesh with no crash, hang or
//! lost particle; a case past its time limit is caught and fails the sweep.

use std::process::Command;

fn sweep(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .arg("sweep")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn ten_small_random_cases_mesh_without_crash_hang_or_loss() {
    let (code, stdout, stderr) = sweep(&["--cases", "10", "--max-size", "64", "--seed", "1"]);
    assert_eq!(code, Some(0), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("10 cases: ") && stdout.contains(" 0 crashed, 0 hung, 0 lost particles"),
        "{stdout}"
    );
    // A row per case, each with its outcome.
    let rows = stdout
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| case"))
        .count();
    assert_eq!(rows, 10, "{stdout}");
}

#[test]
fn a_case_past_its_time_limit_is_reported_as_hung_and_fails_the_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let (code, stdout, stderr) = sweep(&[
        "--cases",
        "1",
        "--min-size",
        "128",
        "--max-size",
        "128",
        "--timeout",
        "1",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(code, Some(70), "{stdout}\n{stderr}");
    assert!(stdout.contains("1 hung"), "{stdout}");
    assert!(
        stderr.contains("crashed, hung or lost particles"),
        "{stderr}"
    );
    // The failed case's files are kept for a look.
    assert!(dir.path().join("case000").is_dir());
}

#[test]
fn a_sweep_of_no_cases_exits_2() {
    let (code, _, stderr) = sweep(&["--cases", "0"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("--cases"), "{stderr}");
}
