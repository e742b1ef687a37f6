//! Minimal SVG line and scatter plots for calibration and benchmark figures.
//!
//! Hand-written on purpose: a plotting crate's SVG backend still lays text
//! out with font metrics (a font dependency) and changes its output between
//! releases; these figures are committed, so they must be byte-stable.

use std::fmt::Write;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    /// A polyline.
    Line,
    /// A dashed polyline (references).
    Dashed,
    /// Circles at the points.
    Markers,
}

/// One data series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Data.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// CSS colour.
    pub color: String,
}

impl Series {
    /// A series.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>, style: Style, color: &str) -> Self {
        Self { name: name.into(), points, style, color: color.to_string() }
    }
}

/// A palette that reads on white and survives grey-scale printing.
pub const COLORS: [&str; 8] =
    ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// One set of axes.
#[derive(Debug, Clone, Default)]
pub struct Plot {
    /// Title above the axes.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Series, drawn in order.
    pub series: Vec<Series>,
    /// Same scale on both axes (trajectories).
    pub equal_aspect: bool,
    /// Show the legend.
    pub legend: bool,
}

const W: f64 = 480.0;
const H: f64 = 360.0;
const ML: f64 = 62.0;
const MR: f64 = 14.0;
const MT: f64 = 30.0;
const MB: f64 = 46.0;
/// An x-axis tick label sits this far below the plot area, px.
const TICK_LABEL_DY: f64 = 15.0;

impl Plot {
    /// A plot with a title and axis labels.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            legend: true,
            ..Default::default()
        }
    }

    /// Adds a series.
    pub fn with(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// A standalone SVG document.
    pub fn to_svg(&self) -> String {
        grid(std::slice::from_ref(self), 1)
    }

    fn bounds(&self) -> (f64, f64, f64, f64) {
        let pts =
            self.series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            return (0.0, 1.0, 0.0, 1.0);
        }
        let pad = |a: f64, b: f64| if (b - a).abs() < 1e-9 { (a - 1.0, b + 1.0) } else { (a, b) };
        let (x0, x1) = pad(x0, x1);
        let (y0, y1) = pad(y0, y1);
        let (mx, my) = (0.04 * (x1 - x0), 0.06 * (y1 - y0));
        let (mut x0, mut x1, mut y0, mut y1) = (x0 - mx, x1 + mx, y0 - my, y1 + my);
        if self.equal_aspect {
            let (pw, ph) = (W - ML - MR, H - MT - MB);
            let k = ((x1 - x0) / pw).max((y1 - y0) / ph);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            x0 = cx - k * pw / 2.0;
            x1 = cx + k * pw / 2.0;
            y0 = cy - k * ph / 2.0;
            y1 = cy + k * ph / 2.0;
        }
        (x0, x1, y0, y1)
    }

    fn draw(&self, out: &mut String, ox: f64, oy: f64) {
        let (x0, x1, y0, y1) = self.bounds();
        let f = Frame { ox, oy, x0, x1, y0, y1, pw: W - ML - MR, ph: H - MT - MB };
        self.draw_axes(out, &f);
        self.draw_series(out, &f);
        if self.legend {
            self.draw_legend(out, &f);
        }
    }

    /// The frame, the grid with its tick labels, the title and the axis labels.
    fn draw_axes(&self, out: &mut String, f: &Frame) {
        let (ox, oy, pw, ph) = (f.ox, f.oy, f.pw, f.ph);
        let _ = writeln!(
            out,
            r##"<rect x="{:.1}" y="{:.1}" width="{pw:.1}" height="{ph:.1}" fill="#fff" stroke="#444"/>"##,
            ox + ML,
            oy + MT
        );
        for t in ticks(f.x0, f.x1) {
            let x = f.sx(t);
            let _ = writeln!(
                out,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#e4e4e4"/>"##,
                oy + MT,
                oy + MT + ph
            );
            let _ = writeln!(
                out,
                r#"<text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
                oy + MT + ph + TICK_LABEL_DY,
                fmt_tick(t)
            );
        }
        for t in ticks(f.y0, f.y1) {
            let y = f.sy(t);
            let _ = writeln!(
                out,
                r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e4e4e4"/>"##,
                ox + ML,
                ox + ML + pw
            );
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"#,
                ox + ML - 5.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle" font-weight="bold">{}</text>"#,
            ox + W / 2.0,
            oy + 18.0,
            esc(&self.title)
        );
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ox + ML + pw / 2.0,
            oy + H - 10.0,
            esc(&self.x_label)
        );
        let (lx, ly) = (ox + 14.0, oy + MT + ph / 2.0);
        let _ = writeln!(
            out,
            r#"<text x="{lx:.1}" y="{ly:.1}" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"#,
            esc(&self.y_label)
        );
    }

    /// Every series, clipped to the frame.
    fn draw_series(&self, out: &mut String, f: &Frame) {
        let (ox, oy) = (f.ox, f.oy);
        let _ = writeln!(
            out,
            r#"<clipPath id="c{ox:.0}_{oy:.0}"><rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}"/></clipPath>"#,
            ox + ML,
            oy + MT,
            f.pw,
            f.ph
        );
        let _ = writeln!(out, r#"<g clip-path="url(#c{ox:.0}_{oy:.0})">"#);
        for s in &self.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&(x, y)| (f.sx(x), f.sy(y)))
                .collect();
            match s.style {
                Style::Line | Style::Dashed => {
                    let mut d = String::new();
                    for (i, (x, y)) in pts.iter().enumerate() {
                        let _ = write!(d, "{}{x:.1},{y:.1}", if i == 0 { "M" } else { " L" });
                    }
                    let dash = if s.style == Style::Dashed { r#" stroke-dasharray="5,4""# } else { "" };
                    let _ = writeln!(
                        out,
                        r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.4"{dash}/>"#,
                        s.color
                    );
                }
                Style::Markers => {
                    for (x, y) in pts {
                        let _ = writeln!(
                            out,
                            r#"<circle cx="{x:.1}" cy="{y:.1}" r="2.6" fill="none" stroke="{}"/>"#,
                            s.color
                        );
                    }
                }
            }
        }
        let _ = writeln!(out, "</g>");
    }

    /// A key per named series, top left inside the frame.
    fn draw_legend(&self, out: &mut String, f: &Frame) {
        for (i, s) in self.series.iter().enumerate().filter(|(_, s)| !s.name.is_empty()) {
            let y = f.oy + MT + 12.0 + i as f64 * 14.0;
            let x = f.ox + ML + 8.0;
            let (c, ly) = (&s.color, y - 4.0);
            let key = match s.style {
                Style::Markers => {
                    format!(r#"<circle cx="{:.1}" cy="{ly:.1}" r="2.6" fill="none" stroke="{c}"/>"#, x + 8.0)
                }
                Style::Line => format!(
                    r#"<line x1="{x:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{c}" stroke-width="2"/>"#,
                    x + 16.0
                ),
                Style::Dashed => format!(
                    r#"<line x1="{x:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{c}" stroke-width="2" stroke-dasharray="5,4"/>"#,
                    x + 16.0
                ),
            };
            let _ = writeln!(out, "{key}");
            let _ = writeln!(out, r#"<text x="{:.1}" y="{y:.1}">{}</text>"#, x + 20.0, esc(&s.name));
        }
    }
}

/// Where a plot sits on the page and the data range it shows.
struct Frame {
    ox: f64,
    oy: f64,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    pw: f64,
    ph: f64,
}

impl Frame {
    fn sx(&self, x: f64) -> f64 {
        self.ox + ML + (x - self.x0) / (self.x1 - self.x0) * self.pw
    }

    fn sy(&self, y: f64) -> f64 {
        self.oy + MT + self.ph - (y - self.y0) / (self.y1 - self.y0) * self.ph
    }
}

/// Several plots in one SVG, `cols` per row (the paper's (a)–(d) panels).
pub fn grid(plots: &[Plot], cols: usize) -> String {
    let cols = cols.max(1);
    let rows = plots.len().div_ceil(cols);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="sans-serif" font-size="11">"#,
        W * cols as f64,
        H * rows as f64,
        W * cols as f64,
        H * rows as f64
    );
    let _ = writeln!(out, r##"<rect width="100%" height="100%" fill="#fff"/>"##);
    for (i, p) in plots.iter().enumerate() {
        p.draw(&mut out, (i % cols) as f64 * W, (i / cols) as f64 * H);
    }
    out.push_str("</svg>\n");
    out
}

/// Round tick positions: steps of 1, 2 or 5 × 10ⁿ, about six of them.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

fn fmt_tick(t: f64) -> String {
    let s = format!("{t:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".to_string() } else { s.to_string() }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_series_and_escapes_text() {
        let p = Plot::new("a < b", "t [s]", "x [mm]")
            .with(Series::new("data", vec![(0.0, 0.0), (1.0, 2.0)], Style::Line, COLORS[0]))
            .with(Series::new("pts", vec![(0.5, 1.0), (f64::NAN, 1.0)], Style::Markers, COLORS[1]));
        let mut p = p;
        p.legend = false;
        let svg = p.to_svg();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert!(svg.contains("a &lt; b"));
        assert_eq!(svg.matches("<circle").count(), 1, "non-finite points are skipped");
        assert!(svg.contains("<path d=\"M"));
    }

    #[test]
    fn ticks_are_round() {
        assert_eq!(ticks(0.0, 10.0), vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(fmt_tick(0.30000000000000004), "0.3");
    }
}
