//! The HTML report of one mesh run: one self-contained page (pictures as data URIs,
//! plots as inline SVG, no script, nothing fetched), drawn from the run's JSON
//! summary and its figures.

use std::fmt::Write;

use serde_json::Value;

use super::figures::Figures;
use super::plot::{Plot, Series, Style};
use super::tables::{histogram_plot, sieve_plot};
use crate::error::{Error, Result};

/// Only inline styles and data-URI images: the page can fetch nothing.
const CSP: &str = "default-src 'none'; img-src data:; style-src 'unsafe-inline'";

const STYLE: &str = "body{font-family:sans-serif;max-width:1180px;margin:1em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{margin-top:1.6em;border-bottom:1px solid #ccc}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}\
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}\
.cards{display:flex;flex-wrap:wrap;gap:.6em}.card{border:1px solid #ccc;border-radius:6px;padding:.4em .8em}\
.card b{display:block;font-size:1.3em}.bad{color:#b00}.good{color:#070}\
.slices{display:grid;grid-template-columns:repeat(3,1fr);gap:6px;align-items:start}\
.slices img{image-rendering:pixelated;width:100%;height:auto}\
svg{max-width:100%;height:auto}pre{background:#f6f6f6;padding:.6em;overflow:auto}\
figcaption{color:#555;margin:.2em 0 1em}";

/// The page for the run whose summary (the JSON `tomomesh mesh` writes) is
/// `summary`; its `figures` are read from it.
pub fn render(summary: &Value) -> Result<String> {
    let figures: Figures = serde_json::from_value(summary["figures"].clone()).map_err(|e| {
        Error::parameter(
            format!("the summary holds no report figures ({e})"),
            "mesh the scan again with `export.report = true` (the default) and this version",
        )
    })?;
    let mut page = String::new();
    let title = match summary["scan"].as_str() {
        Some(scan) => format!("tomomesh report: {}", file_name(scan)),
        None => "tomomesh report".to_string(),
    };
    let _ = write!(
        page,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <meta http-equiv=\"Content-Security-Policy\" content=\"{CSP}\">\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\
         <title>{}</title><style>{STYLE}</style></head><body>\n<h1>{}</h1>\n",
        esc(&title),
        esc(&title)
    );
    if let Some(scan) = summary["scan"].as_str() {
        let _ = writeln!(page, "<p>Scan <code>{}</code>.</p>", esc(scan));
    }
    cards(&mut page, summary);
    slices(&mut page, &figures);
    histogram(&mut page, summary, &figures);
    sieve(&mut page, summary, &figures);
    particle_flow(&mut page, summary);
    volume_errors(&mut page, summary);
    quality(&mut page, summary);
    let _ = writeln!(
        page,
        "<h2>The mesh cut open</h2>\n<figure><img alt=\"the mesh cut open\" width=\"{}\" height=\"{}\" \
         src=\"data:image/png;base64,{}\"><figcaption>The quarter of the sample towards the viewer \
         taken away by two planes through its centre; each region in its colour (the matrix grey, \
         pores dark blue, the ITZ orange), as in the label slices; red rings where the worst tets \
         are (seen through what hides them).</figcaption></figure>",
        figures.cut_view.width, figures.cut_view.height, figures.cut_view.png
    );
    times(&mut page, summary);
    if let Some(parameters) = summary["parameters"].as_str() {
        let _ = writeln!(
            page,
            "<h2>Parameters</h2>\n<p>The job's parameters, as a job file takes them:</p>\n<pre>{}</pre>",
            esc(parameters)
        );
    }
    let _ = writeln!(
        page,
        "<p><small>Written by tomomesh {}.</small></p>\n</body></html>",
        env!("CARGO_PKG_VERSION")
    );
    Ok(page)
}

fn file_name(path: &str) -> &str {
    path.rsplit(['/', '\\']).next().unwrap_or(path)
}

fn esc(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn number(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn count(v: &Value) -> String {
    v.as_u64().map_or_else(|| "-".into(), |n| n.to_string())
}

/// A table: a header row, then rows of cells (already HTML).
fn table(page: &mut String, header: &[&str], rows: &[Vec<String>]) {
    page.push_str("<table><tr>");
    for h in header {
        let _ = write!(page, "<th>{}</th>", esc(h));
    }
    page.push_str("</tr>\n");
    for row in rows {
        page.push_str("<tr>");
        for cell in row {
            let _ = write!(page, "<td>{cell}</td>");
        }
        page.push_str("</tr>\n");
    }
    page.push_str("</table>\n");
}

fn cards(page: &mut String, s: &Value) {
    let met = s["quality"]["bound_met"].as_bool().unwrap_or(false);
    let polarity = format!(
        "{} ({})",
        s["polarity"].as_str().unwrap_or("-"),
        if s["polarity_inferred"].as_bool().unwrap_or(false) {
            "inferred"
        } else {
            "given"
        }
    );
    let cards = [
        (
            "particles meshed",
            format!(
                "{} of {}",
                count(&s["particles_meshed"]),
                count(&s["particles_in"])
            ),
            "",
        ),
        ("tets", count(&s["tets"]), ""),
        (
            "quality bound",
            if met { "met" } else { "not met" }.to_string(),
            if met { "good" } else { "bad" },
        ),
        (
            "dihedral angles",
            format!(
                "{:.1}..{:.1} deg",
                number(&s["quality"]["min_dihedral_deg"]),
                number(&s["quality"]["max_dihedral_deg"])
            ),
            "",
        ),
        (
            "aggregate fraction",
            format!("{:.3}", number(&s["aggregate_volume_fraction"])),
            "",
        ),
        ("aggregates", polarity, ""),
    ];
    page.push_str("<div class=\"cards\">");
    for (name, value, class) in cards {
        let _ = write!(
            page,
            "<div class=\"card\">{}<b class=\"{class}\">{}</b></div>",
            esc(name),
            esc(&value)
        );
    }
    page.push_str("</div>\n");
}

fn slices(page: &mut String, figures: &Figures) {
    page.push_str("<h2>Slices</h2>\n");
    if figures.slices.is_empty() {
        page.push_str("<p>No grey scan: the mesh was made from labels.</p>\n");
        return;
    }
    page.push_str(
        "<p>The scan's mid-slices: above, the grey values with the fitted sample's outline \
         (yellow), below, the labels over them (each particle its colour, the matrix tinted, \
         outside the sample darkened).</p>\n",
    );
    // The scans in a row, the labels under them: one slice per column.
    page.push_str("<div class=\"slices\">");
    for (kind, picture) in [("scan", 0), ("labels", 1)] {
        for slice in &figures.slices {
            let png = if picture == 0 {
                &slice.scan_png
            } else {
                &slice.labels_png
            };
            let _ = write!(
                page,
                "<img alt=\"{kind}, {}\" width=\"{}\" height=\"{}\" src=\"data:image/png;base64,{png}\">",
                esc(&slice.title),
                slice.width,
                slice.height
            );
        }
    }
    for slice in &figures.slices {
        let _ = write!(page, "<figcaption>{}</figcaption>", esc(&slice.title));
    }
    page.push_str("</div>\n");
}

fn histogram(page: &mut String, s: &Value, figures: &Figures) {
    page.push_str("<h2>Grey values and phases</h2>\n");
    let Some(h) = &figures.histogram else {
        page.push_str("<p>No grey scan: the mesh was made from labels.</p>\n");
        return;
    };
    page.push_str(&histogram_plot(&h.histogram(), &h.thresholds, &h.phases).to_svg());
    let mut rows: Vec<Vec<String>> = h
        .phases
        .iter()
        .map(|p| {
            vec![
                esc(&p.name),
                format!("{:.1}", p.mean),
                format!("{:.1}", p.sigma),
                format!("{:.3}", p.share),
            ]
        })
        .collect();
    rows.extend(h.thresholds.iter().map(|(t, name)| {
        vec![
            format!("threshold: {}", esc(name)),
            format!("{t:.1}"),
            "".into(),
            "".into(),
        ]
    }));
    table(page, &["phase", "mean", "sigma", "share"], &rows);
    if let Some(evidence) = s["polarity_evidence"].as_object() {
        let text = serde_json::to_string(evidence).unwrap_or_default();
        let _ = writeln!(
            page,
            "<p>Polarity evidence: <code>{}</code></p>",
            esc(&text)
        );
    }
}

fn sieve(page: &mut String, s: &Value, figures: &Figures) {
    page.push_str("<h2>Sieve curve</h2>\n");
    let f = &figures.sieve;
    let curves = vec![
        ("labels before sieving", f.before.clone()),
        ("labels after sieving", f.after.clone()),
        ("regions in the mesh", f.meshed.clone()),
    ];
    page.push_str(&sieve_plot("Particle size distribution", curves, f.cutoff_radius_mm).to_svg());
    let sv = &s["sieve"];
    let _ = writeln!(
        page,
        "<p>Sieve at {:.3} mm radius: {} particles kept of {}, {} removed ({:.2} mm<sup>3</sup>).</p>",
        number(&sv["cutoff_radius_mm"]),
        count(&sv["particles_kept"]),
        count(&sv["particles_before"]),
        count(&sv["particles_removed"]),
        number(&sv["volume_removed_mm3"])
    );
}

fn particle_flow(page: &mut String, s: &Value) {
    page.push_str("<h2>Where the particles went</h2>\n");
    let rows = [
        (
            "labelled (watershed and cleaning)",
            &s["particles_labelled"],
        ),
        ("before the sieve", &s["sieve"]["particles_before"]),
        ("kept by the sieve", &s["sieve"]["particles_kept"]),
        ("into the surface stage", &s["particles_in"]),
        ("a region of their own in the mesh", &s["particles_meshed"]),
    ]
    .map(|(stage, n)| vec![esc(stage), count(n)]);
    table(page, &["stage", "particles"], &rows);
    let bodies = s["region_bodies"].as_array().map_or(0, |b| b.len());
    let not_one = s["region_bodies"].as_array().map_or(0, |b| {
        b.iter()
            .filter(|r| {
                r["bodies"].as_u64() != Some(1)
                    || r["non_manifold_edges"].as_u64() != Some(0)
                    || r["non_manifold_vertices"].as_u64() != Some(0)
            })
            .count()
    });
    let _ = writeln!(
        page,
        "<p>{bodies} particle and pore regions checked: {not_one} not one closed manifold body.</p>"
    );
}

fn volume_errors(page: &mut String, s: &Value) {
    page.push_str("<h2>Particle volumes: mesh against image</h2>\n");
    let points: Vec<(f64, f64)> = s["region_volumes"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|r| {
            r["name"]
                .as_str()
                .is_some_and(|n| n.starts_with("particle"))
        })
        .filter_map(|r| {
            let (voxels, mesh) = (
                number(&r["voxel_volume_mm3"]),
                number(&r["mesh_volume_mm3"]),
            );
            (voxels > 0.0).then(|| {
                let diameter = (6.0 * voxels / std::f64::consts::PI).cbrt();
                (diameter, 100.0 * (mesh / voxels - 1.0))
            })
        })
        .collect();
    let plot = Plot {
        title: "Per-particle volume error",
        x_label: "equivalent-sphere diameter in the image (mm)",
        y_label: "mesh volume against voxel volume (%)",
        log_x: true,
        series: vec![Series {
            name: "one particle".into(),
            points,
            style: Style::Points,
        }],
        markers: Vec::new(),
    };
    page.push_str(&plot.to_svg());
    let e = &s["particle_volume_errors"];
    let _ = writeln!(
        page,
        "<p>|error|: median {:.2} %, 90th percentile {:.2} %, worst {:.2} % (region {}).</p>",
        100.0 * number(&e["median"]),
        100.0 * number(&e["p90"]),
        100.0 * number(&e["worst"]),
        count(&e["worst_region"])
    );
}

fn quality(page: &mut String, s: &Value) {
    page.push_str("<h2>Element quality</h2>\n");
    let q = &s["quality"];
    let bins: Vec<(f64, f64)> = q["min_dihedral_histogram"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
        .map(|(i, c)| (5.0 * i as f64 + 2.5, number(c)))
        .collect();
    let bound_low = number(&q["bound"]["min_dihedral_deg"]);
    let mut markers = vec![(20.0, "20 deg".to_string())];
    if bound_low.is_finite() {
        markers.insert(0, (bound_low, format!("bound {bound_low} deg")));
    }
    let plot = Plot {
        title: "Smallest dihedral angle per tet",
        x_label: "smallest dihedral angle (deg)",
        y_label: "tets",
        log_x: false,
        series: vec![Series {
            name: "tets".into(),
            points: bins,
            style: Style::Bars,
        }],
        markers,
    };
    page.push_str(&plot.to_svg());
    let met = q["bound_met"].as_bool().unwrap_or(false);
    let _ = writeln!(
        page,
        "<p class=\"{}\">Quality bound {}.</p>",
        if met { "good" } else { "bad" },
        if met { "met" } else { "not met" }
    );
    let failures: Vec<String> = q["bound_failures"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|f| f.as_str().map(esc))
        .collect();
    if !failures.is_empty() {
        let _ = writeln!(page, "<ul><li>{}</li></ul>", failures.join("</li><li>"));
    }
    let rows = [
        (
            "smallest dihedral (deg)",
            format!("{:.2}", number(&q["min_dihedral_deg"])),
        ),
        (
            "largest dihedral (deg)",
            format!("{:.2}", number(&q["max_dihedral_deg"])),
        ),
        (
            "share of tets at 20 deg or more",
            format!("{:.4}", number(&q["share_min_dihedral_at_least_20"])),
        ),
        ("tets below 10 deg", count(&q["tets_below_10_deg"])),
        ("tets above 165 deg", count(&q["tets_above_165_deg"])),
    ]
    .map(|(k, v)| vec![esc(k), v]);
    table(page, &["measure", "value"], &rows);
    let worst: Vec<Vec<String>> = q["worst"]
        .as_array()
        .into_iter()
        .flatten()
        .map(|w| {
            let c: Vec<String> = w["centroid_mm"]
                .as_array()
                .into_iter()
                .flatten()
                .map(|x| format!("{:.2}", number(x)))
                .collect();
            vec![
                count(&w["tet"]),
                count(&w["region"]),
                format!("{:.2}", number(&w["min_dihedral_deg"])),
                format!("{:.2}", number(&w["max_dihedral_deg"])),
                format!("({})", c.join(", ")),
                count(&w["surface_vertices"]),
            ]
        })
        .collect();
    if !worst.is_empty() {
        page.push_str("<p>The worst tets:</p>\n");
        table(
            page,
            &[
                "tet",
                "region",
                "min (deg)",
                "max (deg)",
                "centroid (mm)",
                "vertices on a surface",
            ],
            &worst,
        );
    }
}

fn times(page: &mut String, s: &Value) {
    page.push_str("<h2>Times</h2>\n");
    let mut rows: Vec<Vec<String>> = Vec::new();
    if s["read"].is_object() {
        let r = &s["read"];
        rows.push(vec![
            format!(
                "reading ({:.0} MB at {:.0} MB/s)",
                number(&r["megabytes"]),
                number(&r["megabytes_per_second"])
            ),
            format!("{:.2}", number(&r["seconds"])),
        ]);
    }
    let mut total = 0.0;
    for t in s["timings"].as_array().into_iter().flatten() {
        total += number(&t["seconds"]);
        rows.push(vec![
            esc(t["stage"].as_str().unwrap_or("-")),
            format!("{:.2}", number(&t["seconds"])),
        ]);
    }
    rows.push(vec![
        "<b>all stages</b>".into(),
        format!("<b>{total:.2}</b>"),
    ]);
    table(page, &["stage", "seconds"], &rows);
}
