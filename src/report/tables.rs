//! CSV and SVG outputs of the labelling stage.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::plot::{Plot, Series};
use crate::error::Result;
use crate::shared::histogram::Histogram;
use crate::shared::measures::{size_distribution, LabelMeasure};
use crate::shared::write_atomic;

/// One row per particle with its measures.
pub fn write_measures_csv(path: &Path, measures: &[LabelMeasure]) -> Result<()> {
    let mut text = String::from(
        "label,voxels,volume_mm3,equivalent_radius_mm,centroid_x_mm,centroid_y_mm,centroid_z_mm,\
         semi_axis_1_mm,semi_axis_2_mm,semi_axis_3_mm,surface_area_mm2,z0,y0,x0,z1,y1,x1,touches_outside\n",
    );
    for m in measures {
        let [cx, cy, cz] = m.centroid_mm;
        let [a, b, c] = m.inertia_semi_axes_mm;
        let bb = m.bbox;
        text.push_str(&format!(
            "{},{},{:.6},{:.6},{cx:.6},{cy:.6},{cz:.6},{a:.6},{b:.6},{c:.6},{:.6},{},{},{},{},{},{},{}\n",
            m.label, m.voxels, m.volume_mm3, m.equivalent_radius_mm, m.surface_area_mm2, bb[0], bb[1], bb[2], bb[3], bb[4], bb[5], m.touches_outside
        ));
    }
    write_atomic(path, |w| std::io::Write::write_all(w, text.as_bytes()))
}

/// The sieve curve before and after sieving, as CSV and as an SVG plot titled
/// `title` (the particles', or the pores' with the pore cutoff).
pub fn write_sieve_curve(
    csv: &Path,
    svg: &Path,
    before: &[LabelMeasure],
    after: &[LabelMeasure],
    cutoff_radius_mm: f64,
    title: &'static str,
) -> Result<()> {
    let curves = [
        ("before sieving", size_distribution(before)),
        ("after sieving", size_distribution(after)),
    ];
    let mut text = String::from("stage,equivalent_diameter_mm,fraction_passing_by_volume\n");
    for (stage, curve) in &curves {
        for (d, f) in curve {
            text.push_str(&format!("{stage},{d:.6},{f:.6}\n"));
        }
    }
    write_atomic(csv, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    let plot = sieve_plot(title, curves.to_vec(), cutoff_radius_mm);
    write_atomic(svg, |w| {
        std::io::Write::write_all(w, plot.to_svg().as_bytes())
    })
}

/// Size distributions (name, (diameter, fraction passing)) with the sieve marked.
pub fn sieve_plot<'a>(
    title: &'a str,
    curves: Vec<(&str, Vec<(f64, f64)>)>,
    cutoff_radius_mm: f64,
) -> Plot<'a> {
    Plot {
        title,
        x_label: "equivalent-sphere diameter (mm)",
        y_label: "fraction passing by volume",
        log_x: true,
        series: curves
            .into_iter()
            .map(|(name, points)| Series::line(name, points))
            .collect(),
        markers: vec![(
            2.0 * cutoff_radius_mm,
            format!("sieve {:.2} mm", 2.0 * cutoff_radius_mm),
        )],
    }
}

/// A phase fitted to the grey values (a normal distribution), for the histogram plot.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FittedPhase {
    pub name: String,
    pub mean: f64,
    pub sigma: f64,
    /// Its share of the voxels it was fitted to.
    pub share: f64,
}

/// The grey-value histogram inside the sample with the chosen thresholds and, when
/// fitted, the phases of the mixture model drawn over it.
pub fn write_histogram(
    csv: &Path,
    svg: &Path,
    hist: &Histogram,
    thresholds: &[(f64, String)],
    phases: &[FittedPhase],
) -> Result<()> {
    let width = (hist.hi - hist.lo) / hist.counts.len() as f64;
    let mut text = String::from("bin_low,bin_high,count\n");
    for (i, &c) in hist.counts.iter().enumerate() {
        let lo = hist.lo + i as f64 * width;
        text.push_str(&format!("{lo},{},{c}\n", lo + width));
    }
    for (t, name) in thresholds {
        text.push_str(&format!("# threshold {name}: {t}\n"));
    }
    for g in phases {
        text.push_str(&format!(
            "# phase {}: mean {}, sigma {}, share of the voxels fitted {}\n",
            g.name, g.mean, g.sigma, g.share
        ));
    }
    write_atomic(csv, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    let plot = histogram_plot(hist, thresholds, phases);
    write_atomic(svg, |w| {
        std::io::Write::write_all(w, plot.to_svg().as_bytes())
    })
}

/// The histogram, the fitted phases over it and the thresholds as markers.
pub fn histogram_plot(
    hist: &Histogram,
    thresholds: &[(f64, String)],
    phases: &[FittedPhase],
) -> Plot<'static> {
    let width = (hist.hi - hist.lo) / hist.counts.len().max(1) as f64;
    let points = (0..hist.counts.len())
        .map(|i| (hist.lo + (i as f64 + 0.5) * width, hist.counts[i] as f64))
        .collect();
    let mut series = vec![Series::line("histogram", points)];
    // The phases were fitted to the flattest voxels; each is drawn with the peak
    // height of the histogram near its mean, so that its place and width show.
    for g in phases {
        let bin = ((g.mean - hist.lo) / width).floor();
        if !(0.0..hist.counts.len() as f64).contains(&bin) {
            continue;
        }
        let b = bin as usize;
        let near = &hist.counts[b.saturating_sub(1)..(b + 2).min(hist.counts.len())];
        let peak = near.iter().copied().max().unwrap_or(0) as f64;
        let curve = (0..hist.counts.len())
            .map(|i| {
                let x = hist.lo + (i as f64 + 0.5) * width;
                (x, peak * (-0.5 * ((x - g.mean) / g.sigma).powi(2)).exp())
            })
            .collect();
        series.push(Series::line(format!("{} (fitted)", g.name), curve));
    }
    Plot {
        title: "Grey values inside the sample",
        x_label: "grey value",
        y_label: "voxels",
        log_x: false,
        series,
        markers: thresholds.to_vec(),
    }
}
