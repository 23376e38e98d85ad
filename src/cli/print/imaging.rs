//! The sample, the phases and the particles a labelling found.

use std::path::Path;

use tomomesh::imageops::PolarityReading;
use tomomesh::pipeline::{LabelRun, LabellingReport};

use super::print_out;

/// What the fit and the flat-field correction found, for the one-line summary.
pub(super) fn fit_note(r: &LabellingReport) -> String {
    let mut note = String::new();
    if let Some(f) = &r.imaging.sample_fit {
        let walls = [
            ("side", f.lateral_wall_mm),
            ("bottom", f.bottom_wall_mm),
            ("top", f.top_wall_mm),
        ];
        for (place, mm) in walls.iter().filter(|w| w.1 > 0.0) {
            note += &format!(", container wall {mm:.2} mm at the {place} left out");
        }
    }
    if r.imaging.air_threshold.is_none() {
        note += ", no air in view (the sample fills it): no flattening, no air class";
    }
    if r.imaging.flattening.cupping_percent != 0.0 {
        note += &format!(
            ", cupping {:+.1} % corrected",
            r.imaging.flattening.cupping_percent
        );
    }
    note
}

/// The phases, the noise and the contrast-to-noise ratio the imaging measured, and
/// its warning, as lines (empty without a mixture fit).
pub(super) fn imaging_lines(r: &LabellingReport) -> String {
    let i = &r.imaging;
    let mut out = String::new();
    if let Some(c) = &i.classes {
        out += &format!(
            "imaging: mortar {:.1}, aggregate {:.1}, pores {:.1} % of the phases' voxels",
            c.mortar.mean,
            c.aggregate.mean,
            100.0 * c.pores.weight
        );
        if let Some(n) = &i.noise {
            out += &format!(
                "; noise in the mortar {:.1} -> {:.1}, contrast-to-noise {:.1} -> {:.1}",
                n.mortar_sigma_raw, n.mortar_sigma_denoised, n.cnr_raw, n.cnr_denoised
            );
        }
        if let Some(blur) = i.boundary_blur_vox {
            out += &format!("; boundary blur {blur:.2} vox");
        }
        if let Some(level) = i.boundary_level {
            out += &format!(" at level {level:.1}");
        }
        if i.boundaries_on_denoised {
            out += "; boundaries on the denoised image";
        }
        out.push('\n');
    }
    if let Some(w) = i.noise.as_ref().and_then(|n| n.warning.as_deref()) {
        out += &format!("warning: {w}\n");
    }
    if let Some(w) = i
        .polarity_evidence
        .as_ref()
        .and_then(|e| e.warning.as_deref())
    {
        out += &format!("warning: {w}\n");
    }
    out
}

pub(super) fn inferred(r: &LabellingReport) -> String {
    let bodies = |reading: Option<PolarityReading>| {
        reading.map_or("none fitted".to_string(), |b| {
            format!("{} bodies", b.bodies)
        })
    };
    match (r.imaging.polarity_inferred, &r.imaging.polarity_evidence) {
        (true, Some(e)) => format!(
            " (inferred: aggregates read darker {}, read brighter {})",
            bodies(e.dark),
            bodies(e.bright)
        ),
        (true, None) => " (inferred: the minority phase)".to_string(),
        (false, _) => String::new(),
    }
}

pub fn label(run: &LabelRun, output: &Path) {
    let mut out = String::new();
    let r = &run.report;
    outln!(
        out,
        "sample: {}{}; polarity {:?}{}; aggregate threshold {:.1}",
        r.imaging.sample.describe(),
        fit_note(r),
        r.imaging.polarity,
        inferred(r),
        r.imaging.aggregate_threshold
    );
    out += &imaging_lines(r);
    outln!(
        out,
        "particles: {} labelled, {} fragments reassigned, {} removed by the {:.3} mm sieve, {} kept; aggregate fraction {:.4} ({:.1} s)",
        r.labels.particles_labelled,
        r.labels.islands.fragments,
        r.labels.sieve.particles_removed,
        r.labels.sieve.cutoff_radius_mm,
        run.particles,
        run.aggregate_volume_fraction,
        run.seconds
    );
    if let Some(p) = &r.labels.pores {
        outln!(
            out,
            "pores: {} found, {} below the {:.3} mm pore cutoff left as matrix, {} kept as labels {}.. ({:.3} mm^3)",
            p.found,
            p.removed,
            p.cutoff_radius_mm,
            p.kept,
            p.first_label,
            p.volume_mm3
        );
    }
    outln!(
        out,
        "wrote {} and its .csv, .json, _sieve.csv/.svg, _histogram.csv/.svg",
        output.display()
    );
    print_out(&out);
}
