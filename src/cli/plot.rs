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

use sphspline::{AverageParams, Error, Interpolant, Result, SphereBSpline};

/// Default number of samples [`PlotCurve::from_spline`] callers should use:
/// enough for a smooth line at the default panel size.
pub const DEFAULT_PLOT_SAMPLES: usize = 400;

/// Default side of one square panel, in SVG user units (pixels).
pub const DEFAULT_PANEL_SIZE: f64 = 360.0;

/// Line colours given to curves that set none, in order.
pub const PALETTE: [&str; 8] = [
    "#1f5fa8", "#c0392b", "#2a8f4a", "#7d3c98", "#d35400", "#6b4f2a", "#c2185b", "#138d90",
];

/// An orthographic view of the unit sphere: the viewer looks from far away
/// along `-direction` toward the centre, with `up` pointing up on the page.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    direction: [f64; 3],
    up: [f64; 3],
    right: [f64; 3],
}

impl Default for View {
    /// A view from above the first octant (longitude 30 degrees east,
    /// latitude 25 degrees north), `z` up.
    fn default() -> Self {
        View::from_lat_lon(25.0, 30.0)
    }
}

impl View {
    /// The view from the direction `direction` (toward the viewer; any
    /// non-zero length), with `up` (projected onto the picture plane) up
    /// on the page. Falls back to a default up vector when `up` is
    /// (nearly) parallel to `direction`, and to [`View::default`] when
    /// `direction` is zero or not finite.
    pub fn new(direction: [f64; 3], up: [f64; 3]) -> View {
        let Some(d) = unit(direction) else {
            return View::default();
        };
        let mut u = None;
        for cand in [up, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]] {
            let c = dot3(cand, d);
            let p = [cand[0] - c * d[0], cand[1] - c * d[1], cand[2] - c * d[2]];
            if let Some(pu) = unit(p).filter(|_| norm3(p) > 1e-3 * norm3(cand)) {
                u = Some(pu);
                break;
            }
        }
        let u = u.unwrap_or([0.0, 1.0, 0.0]);
        // right = up x direction, so that (right, up, direction) is right-handed.
        let r = cross3(u, d);
        View {
            direction: d,
            up: u,
            right: r,
        }
    }

    /// The view from latitude `lat` and longitude `lon` (degrees), `z` up.
    pub fn from_lat_lon(lat: f64, lon: f64) -> View {
        let (la, lo) = (lat.to_radians(), lon.to_radians());
        View::new(
            [la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin()],
            [0.0, 0.0, 1.0],
        )
    }

    /// Picture coordinates of `p`: `(x, y, depth)` with `x` to the right,
    /// `y` up and `depth > 0` on the near side of the sphere.
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        (
            dot3(p, self.right),
            dot3(p, self.up),
            dot3(p, self.direction),
        )
    }
}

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
        let pts = curve.eval_many(&ts, &AverageParams::default())?;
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
        let mut sum = [0.0; 3];
        let mut count = 0usize;
        for c in &self.curves {
            for p in c
                .samples
                .iter()
                .chain(&c.control_points)
                .chain(&c.interpolated)
            {
                if let Some(u) = unit(*p) {
                    (0..3).for_each(|k| sum[k] += u[k]);
                    count += 1;
                }
            }
        }
        if count == 0 || norm3(sum) < 0.05 * count as f64 {
            return;
        }
        let d = unit(sum).unwrap_or([1.0, 0.0, 0.0]);
        // Tilt the view toward the north pole (toward y on the page when the
        // mean is near a pole), so that the limb is not the equator.
        let base = View::new(d, [0.0, 0.0, 1.0]);
        let tilt = 20f64.to_radians();
        let (s, c) = tilt.sin_cos();
        let dir = [
            c * d[0] + s * base.up[0],
            c * d[1] + s * base.up[1],
            c * d[2] + s * base.up[2],
        ];
        self.view = View::new(dir, [0.0, 0.0, 1.0]);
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
        let mut o = String::new();
        let _ = writeln!(
            o,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="Helvetica, Arial, sans-serif">"#
        );
        let _ = writeln!(o, r#"<rect width="100%" height="100%" fill="white"/>"#);
        if !self.title.is_empty() {
            let _ = writeln!(
                o,
                r#"<text x="{:.1}" y="21" font-size="16" text-anchor="middle">{}</text>"#,
                w / 2.0,
                escape(&self.title)
            );
        }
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
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let side = |p: [f64; 3]| v.project(p).2 >= 0.0;
    let put = |cur: &mut Vec<(f64, f64)>, p: [f64; 3]| {
        let (x, y, _) = v.project(p);
        cur.push(f.xy(x, y));
    };
    for (i, &p) in pts.iter().enumerate() {
        if i > 0 {
            let a = pts[i - 1];
            if side(a) != side(p) {
                // The limb crossing, on the great circle through a and p.
                let (da, dp) = (v.project(a).2, v.project(p).2);
                let s = da / (da - dp);
                let m = [
                    a[0] + s * (p[0] - a[0]),
                    a[1] + s * (p[1] - a[1]),
                    a[2] + s * (p[2] - a[2]),
                ];
                let m = unit(m).unwrap_or(a);
                if side(a) == near {
                    put(&mut cur, m);
                    runs.push(std::mem::take(&mut cur));
                } else {
                    put(&mut cur, m);
                }
            }
        }
        if side(p) == near {
            put(&mut cur, p);
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    let (style, w, op) = if near {
        ("", width, 1.0)
    } else {
        (DOTTED, width * 0.75, 0.8)
    };
    for run in runs.into_iter().filter(|r| r.len() >= 2) {
        let mut d = String::new();
        for (k, (x, y)) in run.iter().enumerate() {
            let _ = write!(d, "{}{x:.2},{y:.2}", if k == 0 { "M" } else { " L" });
        }
        let _ = writeln!(
            o,
            r#"<path d="{d}" fill="none" stroke="{colour}" stroke-width="{w:.2}" stroke-opacity="{op}" stroke-linejoin="round" {style}/>"#
        );
    }
}

/// Parallels every 30 degrees and meridians every 30 degrees, as polylines.
fn graticule() -> Vec<Vec<[f64; 3]>> {
    let mut lines = Vec::new();
    for lat in [-60.0f64, -30.0, 0.0, 30.0, 60.0] {
        let la = lat.to_radians();
        lines.push(
            (0..=120)
                .map(|i| {
                    let lo = (i as f64 * 3.0).to_radians();
                    [la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin()]
                })
                .collect(),
        );
    }
    for k in 0..6 {
        let lo = (k as f64 * 30.0).to_radians();
        lines.push(
            (0..=120)
                .map(|i| {
                    let a = (i as f64 * 3.0).to_radians();
                    [a.cos() * lo.cos(), a.cos() * lo.sin(), a.sin()]
                })
                .collect(),
        );
    }
    lines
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

fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm3(a: [f64; 3]) -> f64 {
    dot3(a, a).sqrt()
}

fn cross3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> Option<[f64; 3]> {
    let n = norm3(a);
    (n > 0.0 && n.is_finite()).then(|| [a[0] / n, a[1] / n, a[2] / n])
}

fn to3(p: &[f64]) -> [f64; 3] {
    [p[0], p[1], p[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_project_is_right_handed_and_orthonormal() {
        for v in [
            View::default(),
            View::from_lat_lon(89.999, 10.0),
            View::new([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
            View::new([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ] {
            let (r, u, d) = (v.right, v.up, v.direction);
            for (a, b) in [(r, u), (u, d), (r, d)] {
                assert!(dot3(a, b).abs() < 1e-12);
            }
            let c = cross3(r, u);
            assert!((0..3).all(|k| (c[k] - d[k]).abs() < 1e-12), "{v:?}");
            assert!((v.project(d).2 - 1.0).abs() < 1e-12);
        }
    }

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
