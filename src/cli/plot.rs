//! SVG pictures of curves on `S^2`, in the style of Buss & Fillmore's
//! Figures 2 and 3: the sphere in orthographic view, each curve as a line,
//! its control points as small circles and its interpolated points as small
//! disks; whatever lies on the far side of the sphere is drawn dotted (and
//! seen through the sphere, which is drawn slightly opaque).
//!
//! A [`Figure`] holds one or more [`Panel`]s side by side; a panel holds
//! [`PlotCurve`]s and a [`View`]. Only `S^2` can be drawn: a [`PlotCurve`]
//! is made of 3-vectors, and [`PlotCurve::from_spline`] refuses curves of
//! any other dimension.
//!
//! Orientation paths (curves on `S^3`) are drawn by [`OrientationPlot`]: the
//! tips of the rotated body axes on one sphere, and beside it the angular
//! speed and velocity (and, when asked, acceleration) against time, from
//! [`sphspline::picture::orientation_trace`]. The projection and the cutting at the
//! limb are the library's ([`View`], [`sphspline::picture::limb_runs`]), shared with
//! the Python package and the HTML viewer.
//!
//! In the binary (`src/cli/`, so this is not run as a doctest):
//!
//! ```ignore
//! use crate::cli::plot::{Figure, Panel, PlotCurve};
//! use sphspline::SphereBSpline;
//! let curve = SphereBSpline::new(
//!     &[[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.0, 0.8, 0.6], [0.0, 0.0, 1.0]],
//!     3,
//!     None,
//! )
//! .unwrap();
//! let mut panel = Panel::new("a cubic on S^2");
//! panel.curves.push(PlotCurve::from_spline(&curve, 200).unwrap());
//! panel.auto_view();
//! let svg = Figure::single(panel).to_svg();
//! assert!(svg.starts_with("<svg"));
//! ```

use std::fmt::Write as _;

pub use sphspline::picture::View;
use sphspline::picture::{graticule, limb_runs, orientation_trace, OrientationTrace};
pub use sphspline::Frame as RateFrame;
use sphspline::{Error, Interpolant, Iteration, Result, SphereBSpline};

/// Default number of samples [`PlotCurve::from_spline`] callers should use:
/// enough for a smooth line at the default panel size.
pub const DEFAULT_PLOT_SAMPLES: usize = 400;

/// Default side of one square panel, in SVG user units (pixels).
pub const DEFAULT_PANEL_SIZE: f64 = 360.0;

/// Line colours given to curves that set none, in order.
pub const PALETTE: [&str; 8] = [
    "#1f5fa8", "#c0392b", "#2a8f4a", "#7d3c98", "#d35400", "#6b4f2a", "#c2185b", "#138d90",
];

/// One curve to draw: points along it, its control points, and the points it
/// interpolates (each may be empty). Points are normalised when drawn.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotCurve {
    /// Points along the curve, in order; drawn as a line.
    pub samples: Vec<[f64; 3]>,
    /// Control points, drawn as small circles.
    pub control_points: Vec<[f64; 3]>,
    /// Interpolated points, drawn as small disks.
    pub interpolated: Vec<[f64; 3]>,
    /// Line colour (any SVG colour); a colour of [`PALETTE`] if `None`.
    pub colour: Option<String>,
    /// Name shown in the panel's legend, if any.
    pub label: Option<String>,
}

impl PlotCurve {
    /// A curve on `S^2` sampled at `samples` evenly spaced parameters, with
    /// its control points.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] if the curve is not on `S^2` (only `S^2`
    /// can be drawn) or `samples < 2`; evaluation errors of the curve.
    pub fn from_spline(curve: &SphereBSpline, samples: usize) -> Result<PlotCurve> {
        if curve.dim() != 3 {
            return Err(Error::InvalidParameter(format!(
                "only curves on S^2 (3 coordinates) can be drawn; this one has {}",
                curve.dim()
            )));
        }
        if samples < 2 {
            return Err(Error::InvalidParameter(format!(
                "a plotted curve needs at least 2 samples, got {samples}"
            )));
        }
        let ts = curve.even_params(samples);
        let pts = curve.eval_many(&ts, &Iteration::default())?;
        Ok(PlotCurve {
            samples: pts.iter().map(|p| to3(p)).collect(),
            control_points: curve.control_points().map(to3).collect(),
            ..PlotCurve::default()
        })
    }

    /// An interpolating curve: [`PlotCurve::from_spline`] plus the points it
    /// passes through.
    pub fn from_interpolant(interpolant: &Interpolant, samples: usize) -> Result<PlotCurve> {
        let mut c = PlotCurve::from_spline(&interpolant.curve, samples)?;
        c.interpolated = interpolant.points.iter().map(|p| to3(p)).collect();
        Ok(c)
    }
}

/// One picture of the sphere with curves on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Caption drawn above the sphere (may be empty).
    pub title: String,
    /// The view.
    pub view: View,
    /// The curves, drawn in order.
    pub curves: Vec<PlotCurve>,
    /// Draw a light latitude/longitude grid (on by default).
    pub graticule: bool,
}

impl Panel {
    /// An empty panel with a caption, the default view and a graticule.
    pub fn new(title: impl Into<String>) -> Panel {
        Panel {
            title: title.into(),
            view: View::default(),
            curves: Vec::new(),
            graticule: true,
        }
    }

    /// Points the view at the mean of everything drawn (so that most of it
    /// is on the near side), tilted 20 degrees down from above so that the
    /// sphere reads as a sphere; keeps the current view when the points
    /// balance out around the centre.
    pub fn auto_view(&mut self) {
        let points = self.curves.iter().flat_map(|c| {
            c.samples
                .iter()
                .chain(&c.control_points)
                .chain(&c.interpolated)
        });
        if let Some(v) = View::looking_at(points) {
            self.view = v;
        }
    }
}

/// Panels laid out in a grid, written as one SVG document.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// The panels, row by row.
    pub panels: Vec<Panel>,
    /// Panels per row (at least 1).
    pub columns: usize,
    /// Side of one square panel, in SVG user units.
    pub panel_size: f64,
    /// Caption above all panels (may be empty).
    pub title: String,
    /// Draw a one-line legend of the symbols under the panels.
    pub legend: bool,
}

impl Figure {
    /// A figure of `panels`, `columns` per row.
    pub fn new(panels: Vec<Panel>, columns: usize) -> Figure {
        Figure {
            panels,
            columns: columns.max(1),
            panel_size: DEFAULT_PANEL_SIZE,
            title: String::new(),
            legend: true,
        }
    }

    /// A figure of one panel.
    pub fn single(panel: Panel) -> Figure {
        Figure::new(vec![panel], 1)
    }

    /// The SVG document (UTF-8 text, self-contained, no scripts).
    pub fn to_svg(&self) -> String {
        let cols = self.columns.max(1).min(self.panels.len().max(1));
        let rows = self.panels.len().div_ceil(cols).max(1);
        let s = self.panel_size;
        let top = if self.title.is_empty() { 0.0 } else { 30.0 };
        let bottom = if self.legend { 28.0 } else { 0.0 };
        let (w, h) = (s * cols as f64, top + s * rows as f64 + bottom);
        let mut o = svg_open(w, h, &self.title);
        for (i, panel) in self.panels.iter().enumerate() {
            let (r, c) = (i / cols, i % cols);
            draw_panel(&mut o, panel, c as f64 * s, top + r as f64 * s, s);
        }
        if self.legend {
            draw_legend(&mut o, 12.0, h - 10.0);
        }
        o.push_str("</svg>\n");
        o
    }
}

/// Colours of the body axes `x`, `y`, `z` (red, green, blue, as usual).
pub const AXIS_COLOURS: [&str; 3] = ["#d62728", "#2ca02c", "#1f6fd0"];

/// The colour of the angular speed in the charts.
const SPEED_COLOUR: &str = "#222222";

/// Width of the charts beside the sphere of an [`OrientationPlot`].
const CHART_WIDTH: f64 = 480.0;

/// An orientation path to draw: its trace (body axes and rates) and its
/// keyframes.
#[derive(Debug, Clone, PartialEq)]
pub struct OrientationCurve {
    /// The sampled path.
    pub trace: OrientationTrace,
    /// The keyframe times (empty when the path has none, e.g. `eval`).
    pub key_times: Vec<f64>,
    /// The keyframe attitudes, `[x, y, z, w]` (as many as `key_times`).
    pub keys: Vec<[f64; 4]>,
}

impl OrientationCurve {
    /// The path `curve` (on `S^3`) at `samples` evenly spaced times, its
    /// rates in `frame`, the acceleration when `acceleration`, and the
    /// keyframes `keys` at `key_times`.
    ///
    /// # Errors
    /// Those of [`sphspline::picture::orientation_trace`] (a curve not on `S^3`),
    /// and [`Error::InvalidParameter`] for `samples < 2`.
    pub fn new(
        curve: &SphereBSpline,
        samples: usize,
        frame: RateFrame,
        acceleration: bool,
        keys: &[Vec<f64>],
        key_times: &[f64],
    ) -> Result<OrientationCurve> {
        if samples < 2 {
            return Err(Error::InvalidParameter(format!(
                "a plotted curve needs at least 2 samples, got {samples}"
            )));
        }
        let trace = orientation_trace(curve, &curve.even_params(samples), frame, acceleration)?;
        Ok(OrientationCurve {
            trace,
            key_times: key_times.to_vec(),
            keys: keys.iter().map(|k| [k[0], k[1], k[2], k[3]]).collect(),
        })
    }
}

/// A picture of orientation paths: the sphere with the body axes' traces
/// (every path's; keyframe attitudes as disks), and beside it the rates of
/// the first path against time: angular speed and velocity, and the
/// angular acceleration when the trace has it, keyframe times marked.
#[derive(Debug, Clone, PartialEq)]
pub struct OrientationPlot {
    /// The paths; the charts show the first.
    pub curves: Vec<OrientationCurve>,
    /// Caption above the picture (may be empty).
    pub title: String,
}

impl OrientationPlot {
    /// The sphere's panel: one [`PlotCurve`] per body axis and path, keyed
    /// by the axis colours, keyframe attitudes as interpolated points.
    pub fn sphere_panel(&self) -> Panel {
        let mut panel = Panel::new("body axes (tips of x, y, z in the world)");
        for (i, c) in self.curves.iter().enumerate() {
            let key_axes: Vec<[[f64; 3]; 3]> = c
                .keys
                .iter()
                .filter_map(|q| sphspline::picture::body_axes(q).ok())
                .collect();
            for a in 0..3 {
                panel.curves.push(PlotCurve {
                    samples: c.trace.axes[a].clone(),
                    interpolated: key_axes.iter().map(|k| k[a]).collect(),
                    colour: Some(AXIS_COLOURS[a].to_string()),
                    label: (i == 0).then(|| format!("body {}", ["x", "y", "z"][a])),
                    ..PlotCurve::default()
                });
            }
        }
        panel.auto_view();
        panel
    }

    /// The SVG document (UTF-8 text, self-contained, no scripts).
    pub fn to_svg(&self) -> String {
        let s = DEFAULT_PANEL_SIZE;
        let Some(first) = self.curves.first() else {
            return Figure::new(Vec::new(), 1).to_svg();
        };
        let tr = &first.trace;
        let top = if self.title.is_empty() { 0.0 } else { 30.0 };
        let (w, h) = (s + CHART_WIDTH, top + s + 28.0);
        let mut o = svg_open(w, h, &self.title);
        draw_panel(&mut o, &self.sphere_panel(), 0.0, top, s);
        let frame = match tr.frame {
            RateFrame::Body => "body frame",
            RateFrame::Space => "world frame",
        };
        let which = if self.curves.len() > 1 {
            "curve 0: "
        } else {
            ""
        };
        let mut charts = vec![Chart {
            title: format!("{which}angular velocity ({frame}), rad per unit of t"),
            times: &tr.times,
            series: rate_series(&tr.angular_velocity, Some(&tr.angular_speed), "\u{3c9}"),
            key_times: &first.key_times,
        }];
        if !tr.angular_acceleration.is_empty() {
            let mag: Vec<f64> = tr
                .angular_acceleration
                .iter()
                .map(|a| glam::DVec3::from_array(*a).length())
                .collect();
            charts.push(Chart {
                title: format!("{which}angular acceleration ({frame}), rad per unit of t\u{b2}"),
                times: &tr.times,
                series: rate_series(&tr.angular_acceleration, Some(&mag), "\u{3b1}"),
                key_times: &first.key_times,
            });
        }
        let ch = s / charts.len() as f64;
        for (k, c) in charts.iter().enumerate() {
            c.draw(&mut o, s, top + k as f64 * ch, CHART_WIDTH, ch);
        }
        draw_orientation_legend(&mut o, 12.0, h - 10.0);
        o.push_str("</svg>\n");
        o
    }
}

/// The series of one chart: the magnitude (if any) and the three
/// components, named `|sym|`, `sym_x`, `sym_y`, `sym_z`.
fn rate_series(v: &[[f64; 3]], magnitude: Option<&[f64]>, sym: &str) -> Vec<Series> {
    let mut out = Vec::new();
    if let Some(m) = magnitude {
        out.push(Series {
            name: format!("|{sym}|"),
            sub: "",
            colour: SPEED_COLOUR,
            values: m.to_vec(),
        });
    }
    for a in 0..3 {
        out.push(Series {
            name: sym.to_string(),
            sub: ["x", "y", "z"][a],
            colour: AXIS_COLOURS[a],
            values: v.iter().map(|p| p[a]).collect(),
        });
    }
    out
}

/// One line of a chart.
struct Series {
    name: String,
    /// A subscript after the name (may be empty).
    sub: &'static str,
    colour: &'static str,
    values: Vec<f64>,
}

/// A chart of series against time, with dashed lines at the key times.
struct Chart<'a> {
    title: String,
    times: &'a [f64],
    series: Vec<Series>,
    key_times: &'a [f64],
}

impl Chart<'_> {
    /// Draws the chart in the box `(x0, y0, w, h)`: the title and the
    /// series' names in the top 22 units, tick labels left and below.
    fn draw(&self, o: &mut String, x0: f64, y0: f64, w: f64, h: f64) {
        let (l, r, t, b) = (x0 + 58.0, x0 + w - 14.0, y0 + 40.0, y0 + h - 30.0);
        let finite = |x: &&f64| x.is_finite();
        let (t0, t1) = (
            self.times.first().copied().unwrap_or(0.0),
            self.times.last().copied().unwrap_or(1.0),
        );
        let (mut lo, mut hi) = self
            .series
            .iter()
            .flat_map(|s| s.values.iter().filter(finite))
            .fold((0.0f64, 0.0f64), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        if hi - lo < 1e-12 * (1.0 + hi.abs()) {
            (lo, hi) = (lo - 1.0, hi + 1.0);
        }
        let pad = 0.06 * (hi - lo);
        let (lo, hi) = (lo - pad, hi + pad);
        let span_t = if t1 > t0 { t1 - t0 } else { 1.0 };
        let px = |tv: f64| l + (tv - t0) / span_t * (r - l);
        let py = |v: f64| b - (v - lo) / (hi - lo) * (b - t);
        let _ = writeln!(o, r##"<g font-size="10" fill="#333">"##);
        let _ = writeln!(
            o,
            r#"<text x="{:.1}" y="{:.1}" font-size="12">{}</text>"#,
            l,
            y0 + 16.0,
            escape(&self.title)
        );
        // The series' names on their own row, under the title.
        let mut lx = l;
        for sr in &self.series {
            let _ = writeln!(
                o,
                r#"<line x1="{lx:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-size="11">{}<tspan font-size="8" dy="2">{}</tspan></text>"#,
                y0 + 27.0,
                lx + 14.0,
                y0 + 27.0,
                sr.colour,
                lx + 17.0,
                y0 + 31.0,
                escape(&sr.name),
                sr.sub
            );
            lx += 52.0;
        }
        let _ = writeln!(
            o,
            r##"<rect x="{l:.1}" y="{t:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#888" stroke-width="0.8"/>"##,
            r - l,
            b - t
        );
        for v in nice_ticks(lo, hi, 5) {
            let y = py(v);
            let _ = writeln!(
                o,
                r##"<line x1="{l:.1}" y1="{y:.2}" x2="{r:.1}" y2="{y:.2}" stroke="#e3e5ea" stroke-width="0.7"/><text x="{:.1}" y="{:.2}" text-anchor="end">{}</text>"##,
                l - 4.0,
                y + 3.5,
                tick_label(v)
            );
        }
        if lo < 0.0 && hi > 0.0 {
            let y = py(0.0);
            let _ = writeln!(
                o,
                r##"<line x1="{l:.1}" y1="{y:.2}" x2="{r:.1}" y2="{y:.2}" stroke="#999" stroke-width="0.8"/>"##
            );
        }
        for v in nice_ticks(t0, t0 + span_t, 6) {
            let x = px(v);
            let _ = writeln!(
                o,
                r#"<text x="{x:.2}" y="{:.1}" text-anchor="middle">{}</text>"#,
                b + 13.0,
                tick_label(v)
            );
        }
        let _ = writeln!(
            o,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="end">t</text>"#,
            r,
            b + 26.0
        );
        for &k in self.key_times {
            let x = px(k);
            let _ = writeln!(
                o,
                r##"<line class="key" x1="{x:.2}" y1="{t:.1}" x2="{x:.2}" y2="{b:.1}" stroke="#7a7f8a" stroke-width="0.8" stroke-dasharray="3 3"/>"##
            );
        }
        for sr in &self.series {
            let mut d = String::new();
            for (k, (&tv, &v)) in self.times.iter().zip(&sr.values).enumerate() {
                let _ = write!(
                    d,
                    "{}{:.2},{:.2}",
                    if k == 0 { "M" } else { " L" },
                    px(tv),
                    py(v)
                );
            }
            let _ = writeln!(
                o,
                r#"<path class="series" d="{d}" fill="none" stroke="{}" stroke-width="1.5" stroke-linejoin="round"/>"#,
                sr.colour
            );
        }
        let _ = writeln!(o, "</g>");
    }
}

/// About `n` round tick values (1, 2 or 5 times a power of ten) in
/// `[lo, hi]`.
fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return Vec::new();
    }
    let raw = span / n.max(1) as f64;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A tick value with no more digits than it needs.
fn tick_label(v: f64) -> String {
    let v = if v.abs() < 1e-12 { 0.0 } else { v };
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.replace('-', "\u{2212}")
}

fn draw_orientation_legend(o: &mut String, x: f64, y: f64) {
    let _ = writeln!(
        o,
        r##"<g font-size="11" fill="#333"><line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#333" stroke-width="2"/><text x="{:.1}" y="{y:.1}">axis tip path</text><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#333" stroke-width="1.5" {DOTTED}/><text x="{:.1}" y="{y:.1}">far side</text><circle cx="{:.1}" cy="{:.1}" r="3.6" fill="#333"/><text x="{:.1}" y="{y:.1}">keyframe attitude</text><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#7a7f8a" stroke-width="0.8" stroke-dasharray="3 3"/><text x="{:.1}" y="{y:.1}">keyframe time</text></g>"##,
        y - 4.0,
        x + 18.0,
        y - 4.0,
        x + 22.0,
        x + 108.0,
        y - 4.0,
        x + 126.0,
        y - 4.0,
        x + 130.0,
        x + 196.0,
        y - 4.0,
        x + 204.0,
        x + 322.0,
        y - 8.0,
        x + 322.0,
        y + 2.0,
        x + 328.0,
    );
}

/// The start of an SVG document of `w` by `h` units: white, with `title`
/// centred above (when not empty).
fn svg_open(w: f64, h: f64, title: &str) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="Helvetica, Arial, sans-serif">"#
    );
    let _ = writeln!(o, r#"<rect width="100%" height="100%" fill="white"/>"#);
    if !title.is_empty() {
        let _ = writeln!(
            o,
            r#"<text x="{:.1}" y="21" font-size="16" text-anchor="middle">{}</text>"#,
            w / 2.0,
            escape(title)
        );
    }
    o
}

/// Geometry of one panel on the page.
struct Frame {
    cx: f64,
    cy: f64,
    r: f64,
}

impl Frame {
    fn xy(&self, x: f64, y: f64) -> (f64, f64) {
        (self.cx + self.r * x, self.cy - self.r * y)
    }
}

const DOTTED: &str = r#"stroke-dasharray="1.5 3" stroke-linecap="round""#;

fn draw_panel(o: &mut String, panel: &Panel, x0: f64, y0: f64, size: f64) {
    let title_h = if panel.title.is_empty() { 0.0 } else { 22.0 };
    let f = Frame {
        cx: x0 + size / 2.0,
        cy: y0 + title_h + (size - title_h) / 2.0,
        r: 0.44 * (size - title_h).min(size),
    };
    let v = &panel.view;
    let _ = writeln!(o, "<g>");
    if !panel.title.is_empty() {
        let _ = writeln!(
            o,
            r#"<text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle">{}</text>"#,
            x0 + size / 2.0,
            y0 + 16.0,
            escape(&panel.title)
        );
    }
    // Far side first, then the sphere drawn slightly opaque over it, then the
    // near side: the far side reads as seen through the sphere.
    for near in [false, true] {
        if panel.graticule {
            for line in graticule() {
                draw_line(o, &f, v, &line, near, "#b8bcc6", 0.6);
            }
        }
        if near {
            let _ = writeln!(
                o,
                r##"<circle cx="{:.2}" cy="{:.2}" r="{:.2}" fill="#f4f6fa" fill-opacity="0.55" stroke="#30343c" stroke-width="1.2"/>"##,
                f.cx, f.cy, f.r
            );
        }
        for (i, c) in panel.curves.iter().enumerate() {
            let colour = c
                .colour
                .clone()
                .unwrap_or_else(|| PALETTE[i % PALETTE.len()].to_string());
            let samples: Vec<[f64; 3]> = c.samples.iter().filter_map(|p| unit(*p)).collect();
            draw_line(o, &f, v, &samples, near, &colour, 2.0);
            for p in c.control_points.iter().filter_map(|p| unit(*p)) {
                let (x, y, d) = v.project(p);
                if (d >= 0.0) == near {
                    let (px, py) = f.xy(x, y);
                    let style = if near { "" } else { DOTTED };
                    let _ = writeln!(
                        o,
                        r#"<circle cx="{px:.2}" cy="{py:.2}" r="4" fill="white" fill-opacity="{}" stroke="{colour}" stroke-width="1.3" {style}/>"#,
                        if near { "1" } else { "0.4" }
                    );
                }
            }
            for p in c.interpolated.iter().filter_map(|p| unit(*p)) {
                let (x, y, d) = v.project(p);
                if (d >= 0.0) == near {
                    let (px, py) = f.xy(x, y);
                    if near {
                        let _ = writeln!(
                            o,
                            r#"<circle cx="{px:.2}" cy="{py:.2}" r="3.6" fill="{colour}" stroke="black" stroke-width="0.6"/>"#
                        );
                    } else {
                        let _ = writeln!(
                            o,
                            r#"<circle cx="{px:.2}" cy="{py:.2}" r="3.2" fill="{colour}" fill-opacity="0.45" stroke="black" stroke-width="0.7" {DOTTED}/>"#
                        );
                    }
                }
            }
        }
    }
    let labels: Vec<(String, String)> = panel
        .curves
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            let colour = c
                .colour
                .clone()
                .unwrap_or_else(|| PALETTE[i % PALETTE.len()].to_string());
            c.label.clone().map(|l| (colour, l))
        })
        .collect();
    for (k, (colour, label)) in labels.iter().enumerate() {
        let ly = y0 + size - 8.0 - 14.0 * (labels.len() - 1 - k) as f64;
        let _ = writeln!(
            o,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{colour}" stroke-width="2"/><text x="{:.1}" y="{:.1}" font-size="11">{}</text>"#,
            x0 + 8.0,
            ly - 4.0,
            x0 + 24.0,
            ly - 4.0,
            x0 + 28.0,
            ly,
            escape(label)
        );
    }
    let _ = writeln!(o, "</g>");
}

/// Draws the part of the polyline `pts` on the near (`near`) or far side,
/// cutting segments that cross the limb at the limb.
fn draw_line(
    o: &mut String,
    f: &Frame,
    v: &View,
    pts: &[[f64; 3]],
    near: bool,
    colour: &str,
    width: f64,
) {
    let runs = limb_runs(v, pts, near);
    let (style, w, op) = if near {
        ("", width, 1.0)
    } else {
        (DOTTED, width * 0.75, 0.8)
    };
    for run in runs {
        let mut d = String::new();
        for (k, &(x, y)) in run.iter().enumerate() {
            let (x, y) = f.xy(x, y);
            let _ = write!(d, "{}{x:.2},{y:.2}", if k == 0 { "M" } else { " L" });
        }
        let _ = writeln!(
            o,
            r#"<path d="{d}" fill="none" stroke="{colour}" stroke-width="{w:.2}" stroke-opacity="{op}" stroke-linejoin="round" {style}/>"#
        );
    }
}

fn draw_legend(o: &mut String, x: f64, y: f64) {
    let _ = writeln!(
        o,
        r##"<g font-size="11" fill="#333"><line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#333" stroke-width="2"/><text x="{:.1}" y="{y:.1}">curve</text><line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#333" stroke-width="1.5" {DOTTED}/><text x="{:.1}" y="{y:.1}">far side</text><circle cx="{:.1}" cy="{:.1}" r="4" fill="white" stroke="#333" stroke-width="1.3"/><text x="{:.1}" y="{y:.1}">control point</text><circle cx="{:.1}" cy="{:.1}" r="3.6" fill="#333"/><text x="{:.1}" y="{y:.1}">interpolated point</text></g>"##,
        y - 4.0,
        x + 18.0,
        y - 4.0,
        x + 22.0,
        x + 70.0,
        y - 4.0,
        x + 88.0,
        y - 4.0,
        x + 92.0,
        x + 150.0,
        y - 4.0,
        x + 158.0,
        x + 240.0,
        y - 4.0,
        x + 248.0,
    );
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `a` normalised, or `None` when it is zero or not finite.
fn unit(a: [f64; 3]) -> Option<[f64; 3]> {
    let v = glam::DVec3::from_array(a);
    let n = v.length();
    (n > 0.0 && n.is_finite()).then(|| (v / n).to_array())
}

fn to3(p: &[f64]) -> [f64; 3] {
    [p[0], p[1], p[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draw_line_splits_at_the_limb() {
        // A great circle through the viewer's direction: half near, half far.
        let v = View::new([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        let f = Frame {
            cx: 0.0,
            cy: 0.0,
            r: 100.0,
        };
        let pts: Vec<[f64; 3]> = (0..=64)
            .map(|i| {
                let a = i as f64 / 64.0 * std::f64::consts::TAU;
                [a.cos(), a.sin(), 0.0]
            })
            .collect();
        let mut near = String::new();
        draw_line(&mut near, &f, &v, &pts, true, "red", 2.0);
        let mut far = String::new();
        draw_line(&mut far, &f, &v, &pts, false, "red", 2.0);
        // Near side: two runs (start and end of the loop); far side: one run.
        assert_eq!(near.matches("<path").count(), 2, "{near}");
        assert_eq!(far.matches("<path").count(), 1, "{far}");
        assert!(far.contains("stroke-dasharray"));
        assert!(!near.contains("stroke-dasharray"));
    }

    #[test]
    fn plot_curve_rejects_s3() {
        let c = SphereBSpline::new(&[[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]], 1, None).unwrap();
        assert!(PlotCurve::from_spline(&c, 10).is_err());
    }

    #[test]
    fn figure_to_svg_escapes_titles() {
        let mut p = Panel::new("a < b & c");
        p.curves.push(PlotCurve {
            samples: vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            ..PlotCurve::default()
        });
        let svg = Figure::single(p).to_svg();
        assert!(svg.contains("a &lt; b &amp; c"));
        assert!(svg.trim_end().ends_with("</svg>"));
    }
}
