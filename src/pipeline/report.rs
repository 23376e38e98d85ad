//! The HTML report of a mesh run: its figures, made while the data is at hand,
//! and the page written from the JSON summary that holds them.

use std::path::Path;
use std::time::Instant;

use super::summary::MeshSummary;
use super::{Labelled, StageTime};
use crate::error::{Error, Result};
use crate::imageops::ImagingReport;
use crate::model::TetMesh;
use crate::report::{FigureInputs, Figures, FittedPhase, HistogramFigure};
use crate::shared::write_atomic;

/// The stage name of the figures in the timings.
const STAGE_FIGURES: &str = "report figures";

/// The thresholds and the fitted phases drawn over the grey histogram.
pub(super) fn histogram_marks(imaging: &ImagingReport) -> (Vec<(f64, String)>, Vec<FittedPhase>) {
    let mut thresholds = vec![(
        imaging.aggregate_threshold,
        format!(
            "aggregate {:.1} ({:?})",
            imaging.aggregate_threshold, imaging.polarity
        ),
    )];
    if let Some(air) = imaging.air_threshold.filter(|t| t.is_finite()) {
        thresholds.push((air, format!("air {air:.1}")));
    }
    let phases = imaging.classes.map_or_else(Vec::new, |c| {
        [
            ("pores", c.pores),
            ("mortar", c.mortar),
            ("aggregate", c.aggregate),
        ]
        .map(|(name, g)| FittedPhase {
            name: name.into(),
            mean: g.mean,
            sigma: g.sigma,
            share: g.weight,
        })
        .into_iter()
        .filter(|p| p.share > 0.0)
        .collect()
    });
    (thresholds, phases)
}

/// Adds the report's figures (and their time) to `summary`.
pub(super) fn add_figures(
    summary: &mut MeshSummary,
    labelled: &Labelled,
    mesh: &TetMesh,
) -> Result<()> {
    let start = Instant::now();
    let imaging = &labelled.report.imaging;
    let (thresholds, phases) = histogram_marks(imaging);
    let histogram = labelled.grey_slices.as_ref().map(|_| HistogramFigure {
        lo: labelled.sample_histogram.lo,
        hi: labelled.sample_histogram.hi,
        counts: labelled.sample_histogram.counts.clone(),
        thresholds,
        phases,
    });
    summary.figures = Some(Figures::of(FigureInputs {
        grey: labelled.grey_slices.as_ref(),
        labels: &labelled.labels,
        sample: Some(imaging.sample),
        histogram,
        before_sieve: &labelled.measures.before_sieve,
        after_sieve: &labelled.measures.particles,
        cutoff_radius_mm: labelled.report.labels.sieve.cutoff_radius_mm,
        mesh,
        worst_tets: summary
            .quality
            .worst
            .iter()
            .map(|w| w.centroid_mm)
            .collect(),
    })?);
    summary.timings.push(StageTime::ended(
        STAGE_FIGURES,
        start.elapsed().as_secs_f64(),
    ));
    Ok(())
}

/// Writes the HTML report of the run whose JSON summary is `summary`.
pub(super) fn write_report(path: &Path, summary: &serde_json::Value) -> Result<()> {
    let page = crate::report::render_html(summary)?;
    write_atomic(path, |w| std::io::Write::write_all(w, page.as_bytes()))
}

/// `tomomesh report`: the HTML report of a finished run, from its JSON summary.
pub fn report_file(json: &Path, html: &Path) -> Result<()> {
    let refuse = |problem: String, fix: &str| Error::input(json, problem, fix.to_string());
    let text = std::fs::read(json).map_err(|e| {
        refuse(
            format!("cannot read it: {e}"),
            "give the JSON summary a mesh run wrote (OUT.json beside OUT.msh)",
        )
    })?;
    let summary: serde_json::Value = serde_json::from_slice(&text).map_err(|e| {
        refuse(
            format!("not JSON: {e}"),
            "give the JSON summary a mesh run wrote (OUT.json beside OUT.msh)",
        )
    })?;
    if summary.get("figures").is_none_or(|f| f.is_null()) {
        return Err(refuse(
            "the summary holds no report figures".into(),
            "give the summary of a mesh run made with `export.report = true` (the default); \
             a run with the report off, or of a label or surface stage, has none",
        ));
    }
    crate::shared::atomic::check_writable(html)?;
    write_report(html, &summary)
}
