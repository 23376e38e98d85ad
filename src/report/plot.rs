//! Small, dependency-free SVG plots: lines (histograms, sieve curves), points
//! (one per particle) and bars (binned counts).

use std::fmt::Write;

/// One named series of points, drawn in its style.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Style {
    /// A polyline through the points.
    #[default]
    Line,
    /// A dot at each point.
    Points,
    /// A bar from 0 at each point, as wide as the spacing of the points.
    Bars,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            style: Style::Line,
        }
    }
}

/// A plot with axes, ticks, a legend and optional vertical marker lines.
pub struct Plot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub series: Vec<Series>,
    /// Vertical lines at x with a label (e.g. thresholds, the sieve size).
    pub markers: Vec<(f64, String)>,
}

const COLOURS: [&str; 4] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];

fn ticks(lo: f64, hi: f64, log: bool) -> Vec<f64> {
    if log {
        let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        return (a..=b)
            .flat_map(|e| [1.0, 2.0, 5.0].map(|m| m * 10f64.powi(e)))
            .filter(|&t| t >= lo * 0.999 && t <= hi * 1.001)
            .collect();
    }
    let span = (hi - lo).max(f64::MIN_POSITIVE);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw)
        .unwrap_or(raw);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * span {
        out.push(t);
        t += step;
    }
    out
}

/// The plot's page: its size, margins and data ranges, and where a value lands.
struct Frame {
    w: f64,
    h: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    log_x: bool,
}

impl Frame {
    fn fx(&self, x: f64) -> f64 {
        let t = if self.log_x {
            (x.log10() - self.x0.log10()) / (self.x1.log10() - self.x0.log10())
        } else {
            (x - self.x0) / (self.x1 - self.x0)
        };
        self.left + t * (self.w - self.left - self.right)
    }

    fn fy(&self, y: f64) -> f64 {
        self.h
            - self.bottom
            - (y - self.y0) / (self.y1 - self.y0) * (self.h - self.top - self.bottom)
    }
}

impl Plot<'_> {
    pub fn to_svg(&self) -> String {
        let f = self.frame();
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#,
            w = f.w,
            h = f.h
        );
        let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
        let _ = writeln!(
            s,
            r#"<text x="{}" y="22" text-anchor="middle" font-size="15">{}</text>"#,
            f.w / 2.0,
            escape(self.title)
        );
        self.write_axes(&f, &mut s);
        self.write_series(&f, &mut s);
        s.push_str("</svg>\n");
        s
    }

    /// The page, with the ranges of the series and markers (x) and of the series
    /// with 0 (y).
    fn frame(&self) -> Frame {
        let (w, h, left, right, top, bottom) = (720.0, 450.0, 70.0, 20.0, 58.0, 55.0);
        let all: Vec<(f64, f64)> = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|p| !self.log_x || p.0 > 0.0)
            .collect();
        let xs = all.iter().map(|p| p.0).chain(
            self.markers
                .iter()
                .map(|m| m.0)
                .filter(|&x| !self.log_x || x > 0.0),
        );
        let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        let y1 = all
            .iter()
            .map(|p| p.1)
            .fold(0.0f64, f64::max)
            .max(f64::MIN_POSITIVE)
            * 1.05;
        let y0 = all.iter().map(|p| p.1).fold(0.0f64, f64::min) * 1.05;
        if x0.is_nan() || x1.is_nan() || x0 >= x1 {
            x0 = if x0.is_finite() { x0 - 1.0 } else { 0.0 };
            x1 = x0 + 2.0;
        }
        if self.log_x {
            x0 = x0.max(1e-9);
        }
        Frame {
            w,
            h,
            left,
            right,
            top,
            bottom,
            x0,
            x1,
            y0,
            y1,
            log_x: self.log_x,
        }
    }

    /// Both axes with their ticks and labels.
    fn write_axes(&self, f: &Frame, s: &mut String) {
        let (w, h, left, right, top, bottom) = (f.w, f.h, f.left, f.right, f.top, f.bottom);
        let _ = writeln!(
            s,
            r#"<line x1="{left}" y1="{}" x2="{}" y2="{}" stroke="black"/>"#,
            h - bottom,
            w - right,
            h - bottom
        );
        let _ = writeln!(
            s,
            r#"<line x1="{left}" y1="{top}" x2="{left}" y2="{}" stroke="black"/>"#,
            h - bottom
        );
        for t in ticks(f.x0, f.x1, self.log_x) {
            let x = f.fx(t);
            let _ = writeln!(
                s,
                r#"<line x1="{x:.1}" y1="{}" x2="{x:.1}" y2="{}" stroke="black"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"#,
                h - bottom,
                h - bottom + 5.0,
                h - bottom + 19.0,
                fmt_tick(t)
            );
        }
        for t in ticks(f.y0, f.y1, false) {
            let y = f.fy(t);
            let _ = writeln!(
                s,
                r#"<line x1="{}" y1="{y:.1}" x2="{left}" y2="{y:.1}" stroke="black"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
                left - 5.0,
                left - 8.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            (left + w - right) / 2.0,
            h - 12.0,
            escape(self.x_label)
        );
        let _ = writeln!(
            s,
            r#"<text transform="translate(18 {}) rotate(-90)" text-anchor="middle">{}</text>"#,
            (top + h - bottom) / 2.0,
            escape(self.y_label)
        );
    }

    /// The series as polylines with their legend, then the markers.
    fn write_series(&self, f: &Frame, s: &mut String) {
        for (i, series) in self.series.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            write_points(f, series, colour, self.log_x, s);
            // Legend in a row between the title and the plot.
            let lx = f.left + 170.0 * i as f64;
            let mark = match series.style {
                Style::Line => format!(
                    r#"<line x1="{lx}" y1="40" x2="{}" y2="40" stroke="{colour}" stroke-width="2"/>"#,
                    lx + 20.0
                ),
                Style::Points => {
                    format!(
                        r#"<circle cx="{}" cy="40" r="3" fill="{colour}"/>"#,
                        lx + 10.0
                    )
                }
                Style::Bars => format!(
                    r#"<rect x="{}" y="35" width="10" height="10" fill="{colour}"/>"#,
                    lx + 5.0
                ),
            };
            let _ = writeln!(
                s,
                r#"{mark}<text x="{}" y="44">{}</text>"#,
                lx + 25.0,
                escape(&series.name)
            );
        }
        for (x, name) in &self.markers {
            if self.log_x && *x <= 0.0 {
                continue;
            }
            let px = f.fx(*x);
            let _ = writeln!(
                s,
                r#"<line x1="{px:.1}" y1="{}" x2="{px:.1}" y2="{}" stroke="grey" stroke-dasharray="4 3"/><text x="{:.1}" y="{}" fill="grey">{}</text>"#,
                f.top,
                f.h - f.bottom,
                px + 3.0,
                f.top + 12.0,
                escape(name)
            );
        }
    }
}

fn fmt_tick(t: f64) -> String {
    if t != 0.0 && (t.abs() >= 1e5 || t.abs() < 1e-2) {
        format!("{t:.1e}")
    } else {
        let s = format!("{t:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// One series' marks in the plot's frame.
fn write_points(f: &Frame, series: &Series, colour: &str, log_x: bool, s: &mut String) {
    let shown: Vec<(f64, f64)> = series
        .points
        .iter()
        .copied()
        .filter(|p| !log_x || p.0 > 0.0)
        .collect();
    match series.style {
        Style::Line => {
            let pts: Vec<String> = shown
                .iter()
                .map(|&(x, y)| format!("{:.2},{:.2}", f.fx(x), f.fy(y)))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline fill="none" stroke="{colour}" stroke-width="1.5" points="{}"/>"#,
                pts.join(" ")
            );
        }
        Style::Points => {
            for &(x, y) in &shown {
                let _ = writeln!(
                    s,
                    r#"<circle cx="{:.2}" cy="{:.2}" r="2.5" fill="{colour}" fill-opacity="0.6"/>"#,
                    f.fx(x),
                    f.fy(y)
                );
            }
        }
        Style::Bars => {
            let gap = shown
                .windows(2)
                .map(|w| (f.fx(w[1].0) - f.fx(w[0].0)).abs())
                .fold(f64::INFINITY, f64::min);
            let width = if gap.is_finite() { gap * 0.9 } else { 10.0 };
            let base = f.fy(0.0);
            for &(x, y) in &shown {
                let top = f.fy(y);
                let _ = writeln!(
                    s,
                    r#"<rect x="{:.2}" y="{:.2}" width="{width:.2}" height="{:.2}" fill="{colour}"/>"#,
                    f.fx(x) - width / 2.0,
                    top.min(base),
                    (base - top).abs()
                );
            }
        }
    }
}
