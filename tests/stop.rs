//! Stopping cleanly: SIGTERM or SIGINT at any point of a run (imaging, the CGAL and
//! TetGen children, the sliver removal, the writing) leaves no output file, no
//! temporary file and no child process.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use std::os::unix::process::ExitStatusExt;

/// Processes whose command line mentions `needle` (the isolated children are forks
/// of tomomesh, with its command line).
fn processes_mentioning(needle: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(needle))
        })
        .collect()
}

fn files_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn a_run_stopped_at_any_time_leaves_nothing_behind() {
    let base = tempfile::tempdir().unwrap();
    let phantom = base.path().join("phantom");
    let made = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(["phantom", "--size", "64", "--seed", "3", "--out"])
        .arg(&phantom)
        .output()
        .unwrap();
    assert!(made.status.success());
    let scan = phantom.join("scan.tif");
    // How long a whole run takes here, so that the stops spread over all of it.
    let start = Instant::now();
    let whole = base.path().join("whole");
    std::fs::create_dir(&whole).unwrap();
    let done = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .arg("mesh")
        .arg(&scan)
        .arg("-o")
        .arg(whole.join("m.msh"))
        .args(["--format", "msh,vtu,inp,stl"])
        .output()
        .unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let run_time = start.elapsed().as_secs_f64();
    let mut stopped = 0;
    for (i, share) in [0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.97]
        .iter()
        .enumerate()
    {
        let signal = if i % 2 == 0 {
            libc::SIGTERM
        } else {
            libc::SIGINT
        };
        let out = base.path().join(format!("stop{i}"));
        std::fs::create_dir(&out).unwrap();
        let mut child = Command::new(env!("CARGO_BIN_EXE_tomomesh"))
            .arg("mesh")
            .arg(&scan)
            .arg("-o")
            .arg(out.join("m.msh"))
            .args(["--format", "msh,vtu,inp,stl"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_secs_f64(share * run_time));
        // SAFETY: signals the child started above, which has not been waited for.
        unsafe { libc::kill(child.id() as i32, signal) };
        let status = child.wait().unwrap();
        if status.success() {
            continue; // It finished first: its outputs are whole.
        }
        stopped += 1;
        assert_eq!(status.signal(), Some(signal), "stop {i}: {status:?}");
        assert!(
            files_in(&out).is_empty(),
            "stop {i} at {share}: {:?}",
            files_in(&out)
        );
        // The killed children need a moment to be reaped by init.
        let needle = out.to_string_lossy().into_owned();
        let deadline = Instant::now() + Duration::from_secs(5);
        while !processes_mentioning(&needle).is_empty() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
        }
        assert!(
            processes_mentioning(&needle).is_empty(),
            "stop {i}: a child is still running"
        );
    }
    assert!(
        stopped >= 6,
        "only {stopped} of 8 runs were stopped before they ended"
    );
}
