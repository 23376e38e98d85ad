//! Running a job file: each scan meshed into its folder, one after the other; a
//! batch goes on past a scan that fails (its row says why) and ends with a summary
//! of one row per scan, `batch.csv` and a self-contained `batch.html`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::files::MeshRun;
use super::jobfile::{JobFile, JobScan};
use super::{Job, ScanSource};
use crate::error::{Error, Result};
use crate::shared::atomic::{check_writable, create_output_dir, write_atomic};

/// One scan's row of a run.
#[derive(Debug, Clone, Serialize)]
pub struct ScanOutcome {
    pub scan: PathBuf,
    /// The Gmsh file written (the other files beside it).
    pub output: PathBuf,
    /// The HTML report, when one was written.
    pub report: Option<PathBuf>,
    /// None when it meshed; else the error, and its exit code.
    pub error: Option<String>,
    pub exit_code: i32,
    pub particles_in: usize,
    pub particles_meshed: usize,
    pub tets: usize,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    pub share_at_least_20_deg: f64,
    pub quality_bound_met: bool,
    pub aggregate_volume_fraction: f64,
    pub seconds: f64,
}

impl ScanOutcome {
    fn of(scan: &JobScan, run: &Result<MeshRun>) -> ScanOutcome {
        let mut row = ScanOutcome {
            scan: scan.scan.clone(),
            output: scan.output.clone(),
            report: None,
            error: None,
            exit_code: 0,
            particles_in: 0,
            particles_meshed: 0,
            tets: 0,
            min_dihedral_deg: f64::NAN,
            max_dihedral_deg: f64::NAN,
            share_at_least_20_deg: f64::NAN,
            quality_bound_met: false,
            aggregate_volume_fraction: f64::NAN,
            seconds: 0.0,
        };
        match run {
            Ok(r) => {
                let s = &r.summary;
                row.particles_in = s.particles_in;
                row.particles_meshed = s.particles_meshed;
                row.tets = s.tets;
                row.min_dihedral_deg = s.quality.min_dihedral_deg;
                row.max_dihedral_deg = s.quality.max_dihedral_deg;
                row.share_at_least_20_deg = s.quality.share_min_dihedral_at_least_20;
                row.quality_bound_met = s.quality.bound_met;
                row.aggregate_volume_fraction = s.aggregate_volume_fraction;
                row.seconds = r.seconds;
                row.report = r
                    .written
                    .iter()
                    .find(|p| p.extension().is_some_and(|e| e == "html"))
                    .cloned();
            }
            Err(e) => {
                row.error = Some(e.to_string());
                row.exit_code = e.code();
            }
        }
        row
    }
}

/// The HTML report's name in a job's output folder (or each scan's of a batch).
pub const REPORT_NAME: &str = "REPORT.html";

/// What [`JobFile::run`] tells its caller as it goes.
pub enum RunEvent<'a> {
    /// Scan `index` (of the job's scans, from 0) is about to be meshed.
    Starting { index: usize, scan: &'a JobScan },
    Finished {
        index: usize,
        scan: &'a JobScan,
        run: &'a Result<MeshRun>,
    },
}

/// What a run did: a row per scan, and the batch summary's files.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub scans: Vec<ScanOutcome>,
    pub written: Vec<PathBuf>,
}

impl RunSummary {
    /// The first failed scan's exit code, 0 when every scan meshed.
    pub fn exit_code(&self) -> i32 {
        self.scans
            .iter()
            .map(|s| s.exit_code)
            .find(|&c| c != 0)
            .unwrap_or(0)
    }
}

impl JobFile {
    /// The job's stages, checked against the configuration.
    pub fn job(&self) -> Result<Job> {
        Job::new(self.config.clone())
    }

    /// Meshes every scan with `job` (see [`JobFile::job`]), telling `tell` as it
    /// goes. One scan: its error is the run's. A batch goes on past a
    /// failed scan (a stop ends it) and writes `batch.csv` and `batch.html` in the
    /// output folder. The output folder is made and checked writable first.
    pub fn run(&self, job: &Job, mut tell: impl FnMut(RunEvent)) -> Result<RunSummary> {
        let made_dir = !self.dir.exists();
        create_output_dir(&self.dir)?;
        // A run that ends in an error leaves no folder it made (empty by then).
        let failed = |e: Error| {
            if made_dir {
                let _ = std::fs::remove_dir(&self.dir);
            }
            e
        };
        check_writable(&self.dir.join("batch.csv")).map_err(failed)?;
        let mut rows = Vec::new();
        for (index, scan) in self.scans.iter().enumerate() {
            tell(RunEvent::Starting { index, scan });
            let run = self.run_scan(job, scan);
            tell(RunEvent::Finished {
                index,
                scan,
                run: &run,
            });
            match run {
                Err(e) if !self.batch || matches!(e, Error::Cancelled { .. }) => {
                    return Err(failed(e))
                }
                run => rows.push(ScanOutcome::of(scan, &run)),
            }
        }
        let written = if self.batch {
            let title = format!("job file {}", self.path.display());
            write_summary(&rows, &title, &self.dir)?
        } else {
            Vec::new()
        };
        Ok(RunSummary {
            scans: rows,
            written,
        })
    }

    fn run_scan(&self, job: &Job, scan: &JobScan) -> Result<MeshRun> {
        let folder = scan.output.parent().unwrap_or(Path::new("."));
        let new_folder = !folder.exists();
        create_output_dir(folder)?;
        let source = ScanSource {
            path: scan.scan.clone(),
            read: self.read.clone(),
            voxel_size: self.voxel_size,
        };
        // Each scan's folder is its own: the report has the name a reader looks for.
        let report = scan.output.with_file_name(REPORT_NAME);
        let run = job.mesh_file_reported(&source, &scan.output, &report);
        if run.is_err() && new_folder {
            // Nothing half-written: the files are written whole or not at all,
            // and the folder made for them goes too.
            let _ = std::fs::remove_dir(folder);
        }
        run
    }
}

/// The batch summary of meshes made apart (a workflow engine's jobs, each a
/// `tomomesh run` or `mesh`): a row per JSON summary, `batch.csv` and `batch.html`
/// written in `dir`.
pub fn gather(summaries: &[PathBuf], dir: &Path) -> Result<RunSummary> {
    if summaries.is_empty() {
        return Err(Error::parameter(
            "no summary to gather",
            "give the mesh.json files of the scans' runs",
        ));
    }
    let rows = summaries
        .iter()
        .map(|path| outcome_of_json(path))
        .collect::<Result<Vec<_>>>()?;
    create_output_dir(dir)?;
    let written = write_summary(&rows, &format!("{} summaries", rows.len()), dir)?;
    Ok(RunSummary {
        scans: rows,
        written,
    })
}

/// A row from a run's JSON summary (`mesh.json`).
fn outcome_of_json(path: &Path) -> Result<ScanOutcome> {
    let refuse = |problem: String| {
        Error::input(
            path,
            problem,
            "give the JSON summaries `tomomesh run` or `tomomesh mesh` wrote (mesh.json)",
        )
    };
    let text = std::fs::read(path).map_err(|e| refuse(format!("cannot read it: {e}")))?;
    let v: serde_json::Value =
        serde_json::from_slice(&text).map_err(|e| refuse(format!("not JSON: {e}")))?;
    let count = |key: &str| v[key].as_u64().map(|n| n as usize);
    let number = |value: &serde_json::Value| value.as_f64().unwrap_or(f64::NAN);
    let (Some(particles_in), Some(particles_meshed), Some(tets)) = (
        count("particles_in"),
        count("particles_meshed"),
        count("tets"),
    ) else {
        return Err(refuse(
            "not a mesh summary: no particle and tet counts".into(),
        ));
    };
    let q = &v["quality"];
    Ok(ScanOutcome {
        scan: v["scan"]
            .as_str()
            .map_or_else(|| path.to_path_buf(), PathBuf::from),
        output: path.with_extension("msh"),
        report: [
            path.with_extension("html"),
            path.with_file_name(REPORT_NAME),
        ]
        .into_iter()
        .find(|p| p.is_file()),
        error: None,
        exit_code: 0,
        particles_in,
        particles_meshed,
        tets,
        min_dihedral_deg: number(&q["min_dihedral_deg"]),
        max_dihedral_deg: number(&q["max_dihedral_deg"]),
        share_at_least_20_deg: number(&q["share_min_dihedral_at_least_20"]),
        quality_bound_met: q["bound_met"].as_bool().unwrap_or(false),
        aggregate_volume_fraction: number(&v["aggregate_volume_fraction"]),
        seconds: v["timings"]
            .as_array()
            .map_or(0.0, |t| t.iter().map(|s| number(&s["seconds"])).sum()),
    })
}

/// `batch.csv` and `batch.html` in `dir`.
fn write_summary(rows: &[ScanOutcome], title: &str, dir: &Path) -> Result<Vec<PathBuf>> {
    let csv = dir.join("batch.csv");
    write_atomic(&csv, |w| {
        std::io::Write::write_all(w, batch_csv(rows).as_bytes())
    })?;
    let html = dir.join("batch.html");
    let page = batch_html(rows, title, dir);
    write_atomic(&html, |w| std::io::Write::write_all(w, page.as_bytes()))?;
    Ok(vec![csv, html])
}

const COLUMNS: [&str; 12] = [
    "scan",
    "outcome",
    "exit_code",
    "particles_in",
    "particles_meshed",
    "tets",
    "min_dihedral_deg",
    "max_dihedral_deg",
    "share_at_least_20_deg",
    "quality_bound_met",
    "aggregate_volume_fraction",
    "seconds",
];

/// A row's cells, in [`COLUMNS`]' order.
fn cells(r: &ScanOutcome) -> [String; 12] {
    let number = |v: f64, digits: usize| {
        if v.is_finite() {
            format!("{v:.digits$}")
        } else {
            String::new()
        }
    };
    [
        r.scan.display().to_string(),
        r.error.clone().unwrap_or_else(|| "meshed".into()),
        r.exit_code.to_string(),
        r.particles_in.to_string(),
        r.particles_meshed.to_string(),
        r.tets.to_string(),
        number(r.min_dihedral_deg, 2),
        number(r.max_dihedral_deg, 2),
        number(r.share_at_least_20_deg, 4),
        if r.error.is_some() {
            String::new()
        } else {
            r.quality_bound_met.to_string()
        },
        number(r.aggregate_volume_fraction, 4),
        number(r.seconds, 1),
    ]
}

/// CSV (RFC 4180 quoting): a header, then a row per scan.
fn batch_csv(rows: &[ScanOutcome]) -> String {
    let quote = |cell: &str| {
        if cell.contains([',', '"', '\n']) {
            format!("\"{}\"", cell.replace('"', "\"\""))
        } else {
            cell.to_string()
        }
    };
    let mut out = COLUMNS.join(",") + "\n";
    for r in rows {
        let line: Vec<String> = cells(r).iter().map(|c| quote(c)).collect();
        out += &line.join(",");
        out.push('\n');
    }
    out
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// One page, no script, nothing fetched: the batch's table, failed scans marked,
/// each scan's report (or without one its JSON summary) linked relative to the page.
fn batch_html(rows: &[ScanOutcome], title: &str, dir: &Path) -> String {
    let failed = rows.iter().filter(|r| r.error.is_some()).count();
    let missed = rows
        .iter()
        .filter(|r| r.error.is_none() && !r.quality_bound_met)
        .count();
    let mut page = format!(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>tomomesh batch: {title}</title>\n<style>\
         body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}\
         td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}\
         td:first-child,td:nth-child(2){{text-align:left}}.failed{{background:#fdd}}\
         .missed{{background:#ffd}}</style></head><body>\n\
         <h1>tomomesh batch</h1>\n<p>{title}: {} scans, {} meshed, {failed} failed, \
         {missed} meshed outside the quality bound.</p>\n<table>\n<tr>",
        rows.len(),
        rows.len() - failed,
        title = escape(title),
    );
    for c in COLUMNS {
        let _ = write!(page, "<th>{}</th>", escape(c));
    }
    page += "</tr>\n";
    for r in rows {
        let class = match (&r.error, r.quality_bound_met) {
            (Some(_), _) => " class=\"failed\"",
            (None, false) => " class=\"missed\"",
            (None, true) => "",
        };
        let _ = write!(page, "<tr{class}>");
        for (k, cell) in cells(r).iter().enumerate() {
            let target = r
                .report
                .clone()
                .unwrap_or_else(|| r.output.with_extension("json"));
            let link = target
                .strip_prefix(dir)
                .ok()
                .filter(|_| k == 0 && r.error.is_none());
            match link {
                Some(rel) => {
                    let _ = write!(
                        page,
                        "<td><a href=\"{}\">{}</a></td>",
                        escape(&rel.display().to_string()),
                        escape(cell)
                    );
                }
                None => {
                    let _ = write!(page, "<td>{}</td>", escape(cell));
                }
            }
        }
        page += "</tr>\n";
    }
    page += "</table>\n</body></html>\n";
    page
}
