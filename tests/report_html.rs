//! The HTML report a mesh run writes beside its mesh: one page with every figure
//! the run's user checks by eye, its pictures PNG that decode at their stated
//! size, nothing fetched (a headless Chromium, Debian's `chromium`, loads it; in
//! CI a missing Chromium fails the test), drawn again from the JSON summary by
//! `tomomesh report`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use base64::Engine;

fn tomomesh(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tomomesh"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A 48^3 phantom meshed once for every test here: the folder with mesh.msh,
/// mesh.json and mesh.html.
fn meshed() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report_html");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("out")).unwrap();
        let phantom = dir.join("phantom");
        let o = tomomesh(&[
            "phantom",
            "--size",
            "48",
            "--seed",
            "3",
            "--out",
            phantom.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o));
        let scan = phantom.join("scan.tif");
        let out = dir.join("out/mesh.msh");
        let o = tomomesh(&[
            "mesh",
            scan.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(
            text(&o).contains("mesh.html"),
            "the report is listed: {}",
            text(&o)
        );
        dir.join("out")
    })
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("mesh.json")).unwrap()).unwrap()
}

/// The values of every `attribute="..."` in `html`.
fn attributes<'a>(html: &'a str, attribute: &str) -> Vec<&'a str> {
    let key = format!(" {attribute}=\"");
    html.match_indices(&key)
        .map(|(i, _)| {
            let rest = &html[i + key.len()..];
            &rest[..rest.find('"').unwrap()]
        })
        .collect()
}

/// An `<img>` of the page: the size it states and its PNG's, decoded.
struct Image {
    stated: (usize, usize),
    decoded: (usize, usize),
    rgb: Vec<u8>,
}

fn images(html: &str) -> Vec<Image> {
    html.split("<img ")
        .skip(1)
        .map(|tag| {
            let tag = format!(" {}", &tag[..tag.find('>').unwrap()]);
            let number = |a: &str| attributes(&tag, a)[0].parse::<usize>().unwrap();
            let src = attributes(&tag, "src")[0];
            let data = src
                .strip_prefix("data:image/png;base64,")
                .expect("every picture is inline PNG");
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(data)
                .unwrap();
            let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
                .read_info()
                .unwrap();
            let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
            let info = reader.next_frame(&mut pixels).unwrap();
            pixels.truncate(info.buffer_size());
            Image {
                stated: (number("width"), number("height")),
                decoded: (info.width as usize, info.height as usize),
                rgb: pixels,
            }
        })
        .collect()
}

/// Share of RGB pixels with a clear hue (a label colour, not grey).
fn coloured_share(rgb: &[u8]) -> f64 {
    let pixels = rgb.chunks(3);
    let n = pixels.len();
    pixels
        .filter(|p| p.iter().max().unwrap() - p.iter().min().unwrap() > 40)
        .count() as f64
        / n as f64
}

#[test]
fn the_report_shows_every_figure_of_the_run_on_one_page() {
    let dir = meshed();
    let html = std::fs::read_to_string(dir.join("mesh.html")).unwrap();
    let s = summary(dir);
    for heading in [
        "Slices",
        "Grey values and phases",
        "Sieve curve",
        "Where the particles went",
        "Particle volumes: mesh against image",
        "Element quality",
        "The mesh cut open",
        "Times",
        "Parameters",
    ] {
        assert!(html.contains(&format!("<h2>{heading}</h2>")), "{heading}");
    }
    // Self-contained: no script, no link, no address but the SVG namespace.
    assert!(html.contains("Content-Security-Policy"));
    assert!(!html.contains("<script") && !html.contains("<link"));
    assert_eq!(
        html.matches("http://").count() + html.matches("https://").count(),
        html.matches("xmlns=\"http://www.w3.org/2000/svg\"").count()
    );
    // Three slices (scan and labels) and the mesh view, each decoding at its size.
    let pictures = images(&html);
    assert_eq!(pictures.len(), 7);
    for picture in &pictures {
        assert_eq!(picture.stated, picture.decoded);
    }
    // The label pictures carry the particles' colours, the scan pictures do not.
    // The three scan slices in a row, the three label slices under them.
    for (scan, labels) in pictures[..3].iter().zip(&pictures[3..6]) {
        assert!(coloured_share(&scan.rgb) < 0.05, "the scan is grey");
        assert!(coloured_share(&labels.rgb) > 0.1, "the labels are coloured");
    }
    assert!(
        coloured_share(&pictures[6].rgb) > 0.05,
        "the cut shows the particles"
    );
    // Histogram, sieve curves, volume errors, dihedral angles.
    assert_eq!(html.matches("<svg").count(), 4);
    let particles = s["particles_meshed"].as_u64().unwrap() as usize;
    assert!(particles > 10);
    // One dot per particle, and the legend's.
    assert_eq!(html.matches("<circle").count(), particles + 1);
    assert!(html.contains(&format!("{particles} of {particles}")));
    assert!(
        html.contains("regions in the mesh"),
        "the meshed sieve curve"
    );
    // The parameters as a job file, every stage's table.
    for table in [
        "[imaging]",
        "[labelling]",
        "[surface]",
        "[mesh]",
        "[export]",
    ] {
        assert!(html.contains(table), "{table}");
    }
    // The figures are in the summary, the report stage in its times.
    assert!(s["figures"]["slices"].as_array().unwrap().len() == 3);
    assert!(s["timings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|t| t["stage"] == "report figures"));
}

#[test]
fn tomomesh_report_draws_the_same_page_from_the_summary() {
    let dir = meshed();
    let again = dir.join("again.html");
    let o = tomomesh(&[
        "report",
        dir.join("mesh.json").to_str().unwrap(),
        "-o",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(
        std::fs::read(&again).unwrap(),
        std::fs::read(dir.join("mesh.html")).unwrap()
    );
    // A summary without figures is refused with the file named, and nothing written.
    let mut bare = summary(dir);
    bare.as_object_mut().unwrap().remove("figures");
    let json = dir.join("bare.json");
    std::fs::write(&json, serde_json::to_vec(&bare).unwrap()).unwrap();
    let html = dir.join("bare.html");
    let o = tomomesh(&["report", json.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(text(&o).contains("bare.json") && text(&o).contains("export.report"));
    assert!(!html.exists());
}

#[test]
fn with_the_report_off_no_page_and_no_figures_are_written() {
    let dir = meshed().parent().unwrap().join("no-report");
    std::fs::create_dir_all(&dir).unwrap();
    let scan = meshed().parent().unwrap().join("phantom/scan.tif");
    let out = dir.join("m.msh");
    let config = dir.join("job.toml");
    std::fs::write(&config, "[export]\nreport = false\n").unwrap();
    let o = tomomesh(&[
        "mesh",
        scan.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(!dir.join("m.html").exists());
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("m.json")).unwrap()).unwrap();
    assert!(s.get("figures").is_none());
    assert!(s["parameters"].as_str().unwrap().contains("report = false"));
}

/// The Chromium of Debian, or None outside CI when it is not installed.
fn chromium() -> Option<&'static str> {
    let found = ["chromium", "chromium-browser"].into_iter().find(|name| {
        Command::new(name)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if found.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "chromium is missing: .ci/install-deps installs Debian's chromium"
        );
        eprintln!("chromium not installed: the browser check is skipped outside CI");
    }
    found
}

#[test]
fn a_headless_browser_decodes_every_picture_and_fetches_nothing() {
    let Some(browser) = chromium() else {
        return;
    };
    let dir = meshed();
    let html = std::fs::read_to_string(dir.join("mesh.html")).unwrap();
    // The same page with a probe: the policy left as it is but for the probe's
    // own script, so that any fetch the page tried would be blocked and seen.
    let probe = r#"<script>
const blocked = [];
document.addEventListener('securitypolicyviolation', e => blocked.push(e.blockedURI));
window.addEventListener('load', () => {
  const images = [...document.images];
  const report = {
    images: images.length,
    decoded: images.filter(i => i.complete && i.naturalWidth > 0).length,
    svgs: document.querySelectorAll('svg').length,
    fetched: performance.getEntriesByType('resource').map(r => r.name),
    blocked,
  };
  const out = document.createElement('pre');
  out.textContent = 'PROBE' + JSON.stringify(report) + 'END';
  document.body.appendChild(out);
});
</script>"#;
    let probed = html
        .replacen(
            "default-src 'none';",
            "default-src 'none'; script-src 'unsafe-inline';",
            1,
        )
        .replacen("<head>", &format!("<head>{probe}"), 1);
    let page = dir.join("probed.html");
    std::fs::write(&page, probed).unwrap();
    let o = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=20000",
            "--dump-dom",
        ])
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    let start = dom
        .find("PROBE{")
        .unwrap_or_else(|| panic!("no probe result: {}", text(&o)));
    let end = dom[start..].find("END").unwrap() + start;
    let report: serde_json::Value = serde_json::from_str(&dom[start + 5..end]).unwrap();
    assert_eq!(report["images"], 7, "{report}");
    assert_eq!(report["decoded"], 7, "every picture decodes: {report}");
    assert_eq!(report["svgs"], 4, "{report}");
    assert_eq!(report["fetched"].as_array().unwrap().len(), 0, "{report}");
    assert_eq!(report["blocked"].as_array().unwrap().len(), 0, "{report}");
}

/// A run in memory (the library's `run`, the C API) writes no page, so its
/// summary carries no figures: they would be megabytes of pictures nobody draws.
#[test]
fn a_run_in_memory_keeps_no_figures() {
    let p = tomomesh::phantom::generate(&tomomesh::phantom::PhantomOptions {
        size: 40,
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    let scan = tomomesh::model::Volume::new(p.scan.grid, p.scan.data.mapv(f32::from));
    let job = tomomesh::pipeline::Job::new(tomomesh::pipeline::JobConfig::default()).unwrap();
    let out = job.run(&scan).unwrap();
    assert!(out.summary.figures.is_none());
    assert!(out.summary.parameters.contains("[export]"));
    assert!(out
        .summary
        .timings
        .iter()
        .all(|t| t.stage != "report figures"));
}
