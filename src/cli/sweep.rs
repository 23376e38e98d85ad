//! `tomomesh sweep`: random phantoms (sizes, both contrasts, containers, granular
//! boxes, touching and cut particles, pores, several mesh options) through the whole
//! pipeline, each in a child process with a time limit, so that a crash, a hang or a
//! lost particle is found and reported rather than taking the sweep down.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tomomesh::error::{code, Error, Result};

use super::args::SweepArgs;

/// SplitMix64: the sweep's cases follow from its seed alone.
struct Draw(u64);

impl Draw {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }

    fn chance(&mut self, one_in: u64) -> bool {
        self.below(one_in) == 0
    }

    fn within(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One random case: the phantom's and the mesh's flags.
struct Case {
    size: usize,
    phantom: Vec<String>,
    mesh: Vec<String>,
}

fn draw_case(draw: &mut Draw, min_size: usize, max_size: usize) -> Case {
    let size =
        min_size + 8 * draw.below((max_size.saturating_sub(min_size) / 8 + 1) as u64) as usize;
    let mut phantom = vec![format!("--seed={}", draw.below(1_000_000))];
    let mut mesh = Vec::new();
    if draw.chance(2) {
        phantom.push("--xray".into());
    }
    if draw.chance(6) {
        phantom.push("--granular".into());
    } else {
        if draw.chance(4) {
            // A small phantom has little room around its sample.
            let (wall, gap) = if size < 64 { (2.5, 0.5) } else { (4.0, 2.0) };
            phantom.push(format!("--container-wall={:.1}", draw.within(1.5, wall)));
            phantom.push(format!("--container-gap={:.1}", draw.within(0.0, gap)));
            if draw.chance(2) {
                phantom.push("--container-grey=1.25".into());
            }
        }
        if draw.chance(4) {
            phantom.push("--no-air-caps".into());
        }
        if draw.chance(3) {
            phantom.push(format!("--pores={}", draw.below(40)));
            let pores = ["matrix", "void", "region"][draw.below(3) as usize];
            mesh.push(format!("--pores={pores}"));
        }
    }
    phantom.push(format!("--blur={:.2}", draw.within(0.5, 1.3)));
    phantom.push(format!("--noise={:.3}", draw.within(0.015, 0.05)));
    if draw.chance(3) {
        phantom.push(format!("--texture={:.3}", draw.within(0.0, 0.05)));
    }
    if draw.chance(3) {
        phantom.push(format!("--noise-correlation={:.1}", draw.within(0.5, 1.5)));
    }
    if draw.chance(4) {
        phantom.push(format!("--supersample={}", 2 + draw.below(3)));
    }
    if draw.chance(8) {
        mesh.push("--itz=0.05".into());
    }
    if draw.chance(6) {
        mesh.push("--cohesive=interfaces".into());
    }
    if size > 128 && draw.chance(2) {
        mesh.push("--downscale=2".into());
    }
    Case {
        size,
        phantom,
        mesh,
    }
}

/// How a case ended.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Outcome {
    Meshed,
    /// A documented exit code with its message: the input or options were refused.
    Refused(i32),
    /// A panic, an internal error, a signal or an undocumented exit code.
    Crashed,
    Hung,
    /// The summary has fewer regions than particles went in.
    LostParticles,
}

struct Ran {
    code: Option<i32>,
    stderr: String,
    seconds: f64,
    hung: bool,
}

/// Runs this binary with `args`, killed after `limit`.
fn run_self(args: &[String], limit: Duration) -> Result<Ran> {
    // This very binary, even if a newer build replaced its file during the sweep.
    let exe = match Path::new("/proc/self/exe") {
        p if p.exists() => p.to_path_buf(),
        _ => std::env::current_exe()
            .map_err(|e| Error::internal(format!("cannot find the tomomesh binary: {e}")))?,
    };
    let start = Instant::now();
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| Error::internal(format!("cannot start a case: {e}")))?;
    // A stopped sweep stops its case too.
    let _watched = tomomesh::shared::watch_child(child.id() as i32);
    // The child's stderr is small (one message); read it once it ends.
    let mut hung = false;
    while child
        .try_wait()
        .map_err(|e| Error::internal(format!("cannot wait for a case: {e}")))?
        .is_none()
    {
        if start.elapsed() > limit {
            let _ = child.kill();
            hung = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let output = child
        .wait_with_output()
        .map_err(|e| Error::internal(format!("cannot wait for a case: {e}")))?;
    Ok(Ran {
        code: output.status.code(),
        stderr: String::from_utf8_lossy(&output.stderr).trim().to_string(),
        seconds: start.elapsed().as_secs_f64(),
        hung,
    })
}

fn classify(ran: &Ran, summary: Option<&serde_json::Value>) -> Outcome {
    if ran.hung {
        return Outcome::Hung;
    }
    let documented = [
        code::PARAMETER,
        code::INPUT,
        code::STAGE,
        code::BACKEND,
        code::OUTPUT,
    ];
    match ran.code {
        _ if ran.stderr.contains("panicked") => Outcome::Crashed,
        Some(0) => match summary {
            Some(s) if s["particles_meshed"] == s["particles_in"] => Outcome::Meshed,
            _ => Outcome::LostParticles,
        },
        Some(c) if documented.contains(&c) => Outcome::Refused(c),
        _ => Outcome::Crashed,
    }
}

/// One row of the table, from a meshed case's summary.
fn quality_cells(summary: &serde_json::Value) -> String {
    let q = &summary["quality"];
    format!(
        "{} / {} | {} | {:.1}..{:.1} | {:.2} %{}",
        summary["particles_in"],
        summary["particles_meshed"],
        summary["tets"],
        q["min_dihedral_deg"].as_f64().unwrap_or(f64::NAN),
        q["max_dihedral_deg"].as_f64().unwrap_or(f64::NAN),
        100.0
            * q["share_min_dihedral_at_least_20"]
                .as_f64()
                .unwrap_or(f64::NAN),
        if q["bound_met"] == true {
            ""
        } else {
            " (bound missed)"
        },
    )
}

fn run_case(case: &Case, dir: &Path, limit: Duration) -> Result<(Outcome, String)> {
    let mut phantom = vec![
        "phantom".to_string(),
        format!("--size={}", case.size),
        format!("--out={}", dir.display()),
    ];
    phantom.extend(case.phantom.iter().cloned());
    let made = run_self(&phantom, limit)?;
    if made.code != Some(0) {
        let outcome = classify(&made, None);
        return Ok((outcome, format!("phantom: {}", first_line(&made.stderr))));
    }
    let truth: serde_json::Value = std::fs::read(dir.join("truth.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| Error::internal("the phantom wrote no readable truth.json"))?;
    let sieve = truth["sieve_radius_mm"].as_f64().unwrap_or(1.5);
    let mut mesh = vec![
        "mesh".to_string(),
        dir.join("scan.tif").display().to_string(),
        format!("--output={}", dir.join("mesh.msh").display()),
        format!("--sieve-radius={sieve}"),
    ];
    mesh.extend(case.mesh.iter().cloned());
    let ran = run_self(&mesh, limit)?;
    let summary: Option<serde_json::Value> = std::fs::read(dir.join("mesh.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok());
    let outcome = classify(&ran, summary.as_ref());
    let cells = match (&outcome, &summary) {
        (Outcome::Meshed | Outcome::LostParticles, Some(s)) => quality_cells(s),
        _ => format!(
            "{} | | |",
            if ran.hung {
                format!("killed after {:.0} s", ran.seconds)
            } else {
                first_line(&ran.stderr).replace('|', "/")
            }
        ),
    };
    Ok((outcome, format!("{cells} | {:.1}", ran.seconds)))
}

fn first_line(text: &str) -> String {
    text.lines()
        .next()
        .unwrap_or("")
        .chars()
        .take(160)
        .collect()
}

/// `tomomesh sweep`: prints a Markdown table, a case per row, and a summary line;
/// fails (exit 70) when any case crashed, hung or lost a particle.
pub(super) fn sweep(args: SweepArgs) -> Result<()> {
    if args.cases == 0 || args.min_size < 32 || args.min_size > args.max_size {
        return Err(Error::parameter(
            format!(
                "{} cases of {}..{} voxels is not a sweep",
                args.cases, args.min_size, args.max_size
            ),
            "give --cases 1 or more and --min-size from 32 up to --max-size",
        ));
    }
    if args.timeout == 0 {
        return Err(Error::parameter(
            "a time limit of 0 s ends every case at once",
            "give --timeout in seconds per command, e.g. 900",
        ));
    }
    let scratch = tempfile_dir(args.out.as_deref())?;
    let limit = Duration::from_secs(args.timeout);
    let mut draw = Draw(args.seed);
    println!("| case | size | phantom | mesh | outcome | particles in / meshed | tets | dihedral | >= 20 deg | seconds |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let mut outcomes = Vec::new();
    for i in 0..args.cases {
        let case = draw_case(&mut draw, args.min_size, args.max_size);
        let dir = scratch.join(format!("case{i:03}"));
        std::fs::create_dir_all(&dir).map_err(|e| Error::output(&dir, e))?;
        let (outcome, cells) = run_case(&case, &dir, limit)?;
        println!(
            "| {i} | {} | {} | {} | {:?} | {cells} |",
            case.size,
            case.phantom.join(" "),
            case.mesh.join(" "),
            outcome
        );
        if !args.keep && outcome == Outcome::Meshed {
            let _ = std::fs::remove_dir_all(&dir);
        }
        outcomes.push(outcome);
    }
    let count = |f: &dyn Fn(&Outcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
    let bad = count(&|o| matches!(o, Outcome::Crashed | Outcome::Hung | Outcome::LostParticles));
    println!(
        "\n{} cases: {} meshed, {} refused with a documented error, {} crashed, {} hung, {} lost particles{}",
        outcomes.len(),
        count(&|o| *o == Outcome::Meshed),
        count(&|o| matches!(o, Outcome::Refused(_))),
        count(&|o| *o == Outcome::Crashed),
        count(&|o| *o == Outcome::Hung),
        count(&|o| *o == Outcome::LostParticles),
        if bad > 0 {
            format!("; the failed cases' files are in {}", scratch.display())
        } else {
            String::new()
        }
    );
    if bad > 0 {
        return Err(Error::internal(format!(
            "{bad} of {} sweep cases crashed, hung or lost particles",
            outcomes.len()
        )));
    }
    if args.out.is_none() && !args.keep {
        let _ = std::fs::remove_dir_all(&scratch);
    }
    Ok(())
}

/// The sweep's folder: the one given, or a new one under the system's temporary
/// folder.
fn tempfile_dir(given: Option<&Path>) -> Result<PathBuf> {
    let dir = match given {
        Some(d) => d.to_path_buf(),
        None => std::env::temp_dir().join(format!("tomomesh-sweep-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).map_err(|e| Error::output(&dir, e))?;
    Ok(dir)
}
