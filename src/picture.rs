//! The geometry behind the pictures, shared by every front end that draws:
//! the command's SVG (`src/cli/plot.rs`), the Python package's matplotlib
//! figures and the HTML viewer ([`viewer_html`], whose page and script are
//! `src/viewer/viewer.html` and `src/viewer/viewer.js`).
//!
//! - [`View`]: an orthographic view of the unit sphere `S^2`, and
//!   [`View::project`] onto the picture plane (the unit disk, `y` up).
//! - [`limb_runs`]: a polyline on `S^2` cut into the runs on the near or the
//!   far side of the view, each crossing of the limb replaced by the point on
//!   the limb (so that near runs are drawn solid and far runs dotted).
//! - [`orientation_trace`]: an orientation path (a curve on `S^3`, unit
//!   quaternions `[x, y, z, w]`) as the tips of its rotated body axes on
//!   `S^2` and its angular velocity, speed and acceleration against time,
//!   from the curve's own derivatives ([`SphereBSpline::derivatives`]).

use std::fmt::Write as _;

use glam::{DQuat, DVec3};

use crate::error::{Error, Result};
use crate::rotation::{point_to_quat, rates_at, Frame};
use crate::SphereBSpline;

/// An orthographic view of the unit sphere: the viewer looks from far away
/// along `-direction` toward the centre, with `up` pointing up on the page
/// and `right = up x direction` to the right (a right-handed frame).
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

    /// The view of the mean direction of `points` (so that most of them are
    /// on the near side), tilted 20 degrees toward the north pole so that
    /// the limb is not the equator; `None` when the points are none or
    /// balance out around the centre (the mean of their directions shorter
    /// than 0.05). Points that are zero or not finite are left out.
    pub fn looking_at<'a>(points: impl IntoIterator<Item = &'a [f64; 3]>) -> Option<View> {
        let mut sum = [0.0; 3];
        let mut count = 0usize;
        for u in points.into_iter().filter_map(|p| unit(*p)) {
            (0..3).for_each(|k| sum[k] += u[k]);
            count += 1;
        }
        if count == 0 || norm3(sum) < 0.05 * count as f64 {
            return None;
        }
        let d = unit(sum).unwrap_or([1.0, 0.0, 0.0]);
        let base = View::new(d, [0.0, 0.0, 1.0]);
        let (s, c) = 20f64.to_radians().sin_cos();
        let dir = [
            c * d[0] + s * base.up[0],
            c * d[1] + s * base.up[1],
            c * d[2] + s * base.up[2],
        ];
        Some(View::new(dir, [0.0, 0.0, 1.0]))
    }

    /// The unit vector toward the viewer.
    pub fn direction(&self) -> [f64; 3] {
        self.direction
    }

    /// The unit vector up on the page.
    pub fn up(&self) -> [f64; 3] {
        self.up
    }

    /// The unit vector to the right on the page.
    pub fn right(&self) -> [f64; 3] {
        self.right
    }

    /// Picture coordinates of `p`: `(x, y, depth)` with `x` to the right,
    /// `y` up and `depth > 0` on the near side of the sphere; for a unit
    /// `p`, `(x, y)` lies in the unit disk.
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        (
            dot3(p, self.right),
            dot3(p, self.up),
            dot3(p, self.direction),
        )
    }

    /// Whether `p` is on the near side (`depth >= 0`: the limb counts as
    /// near).
    pub fn is_near(&self, p: [f64; 3]) -> bool {
        self.project(p).2 >= 0.0
    }
}

/// The parts of the polyline `points` (on `S^2`; normalised here, points
/// that are zero or not finite left out) on the near side of `view`
/// (`near`) or on its far side, as runs of picture coordinates `(x, y)`.
///
/// A segment that crosses the limb is cut at the limb, at the point where
/// the chord crosses the picture plane (normalised back onto the sphere),
/// and that point ends one run and starts the next. Runs of one point are
/// left out.
pub fn limb_runs(view: &View, points: &[[f64; 3]], near: bool) -> Vec<Vec<(f64, f64)>> {
    let pts: Vec<[f64; 3]> = points.iter().filter_map(|p| unit(*p)).collect();
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let put = |cur: &mut Vec<(f64, f64)>, p: [f64; 3]| {
        let (x, y, _) = view.project(p);
        cur.push((x, y));
    };
    for (i, &p) in pts.iter().enumerate() {
        if i > 0 {
            let a = pts[i - 1];
            if view.is_near(a) != view.is_near(p) {
                let (da, dp) = (view.project(a).2, view.project(p).2);
                let s = da / (da - dp);
                let m = [
                    a[0] + s * (p[0] - a[0]),
                    a[1] + s * (p[1] - a[1]),
                    a[2] + s * (p[2] - a[2]),
                ];
                let m = unit(m).unwrap_or(a);
                put(&mut cur, m);
                if view.is_near(a) == near {
                    runs.push(std::mem::take(&mut cur));
                }
            }
        }
        if view.is_near(p) == near {
            put(&mut cur, p);
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs.retain(|r| r.len() >= 2);
    runs
}

/// Parallels every 30 degrees (latitudes -60 to 60) and meridians every 30
/// degrees, as polylines on `S^2` (121 points each).
pub fn graticule() -> Vec<Vec<[f64; 3]>> {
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

/// The world-frame images of the body axes `x`, `y`, `z` under the rotation
/// `q = [x, y, z, w]` (normalised first): the columns of its rotation
/// matrix, three points of `S^2`.
///
/// # Errors
/// [`Error::DimensionMismatch`] unless `q` has 4 coordinates;
/// [`Error::InvalidParameter`] if it is zero or not finite.
pub fn body_axes(q: &[f64]) -> Result<[[f64; 3]; 3]> {
    let q = point_to_quat(q)?;
    let n = q.length();
    if !(n > 0.0 && n.is_finite()) {
        return Err(Error::InvalidParameter(format!(
            "a rotation needs a non-zero, finite quaternion, got {q:?}"
        )));
    }
    let q = q / n;
    Ok([DVec3::X, DVec3::Y, DVec3::Z].map(|e| (q * e).to_array()))
}

/// An orientation path sampled for drawing: see [`orientation_trace`].
#[derive(Debug, Clone, PartialEq)]
pub struct OrientationTrace {
    /// The frame of [`OrientationTrace::angular_velocity`] and
    /// [`OrientationTrace::angular_acceleration`].
    pub frame: Frame,
    /// The sample times (the curve's parameter).
    pub times: Vec<f64>,
    /// The orientation at each time, `[x, y, z, w]`.
    pub quaternions: Vec<[f64; 4]>,
    /// `axes[a][i]`: where body axis `a` (`x`, `y`, `z`) points in the world
    /// at time `i`, a point of `S^2`.
    pub axes: [Vec<[f64; 3]>; 3],
    /// The angular velocity in [`OrientationTrace::frame`], radians per unit
    /// of time.
    pub angular_velocity: Vec<[f64; 3]>,
    /// Its length, the angular speed (the same in both frames), radians per
    /// unit of time.
    pub angular_speed: Vec<f64>,
    /// The angular acceleration in [`OrientationTrace::frame`], radians per
    /// unit of time squared; empty unless asked for.
    pub angular_acceleration: Vec<[f64; 3]>,
}

/// The orientation path `curve` (on `S^3`, quaternions `[x, y, z, w]`) at
/// `times`: the rotated body axes and the angular rates of
/// [`crate::RotationSpline`] (the same formulas: `w = vec(2 q' conj(q))`,
/// `w' = vec(2 q'' conj(q))` in the space frame, turned by `conj(q)` into
/// the body frame), with the angular acceleration when `acceleration`.
///
/// # Errors
/// [`Error::InvalidParameter`] unless the curve is on `S^3`; the curve's
/// evaluation errors (a time outside the domain, ...), located at the
/// sample.
pub fn orientation_trace(
    curve: &SphereBSpline,
    times: &[f64],
    frame: Frame,
    acceleration: bool,
) -> Result<OrientationTrace> {
    if curve.dim() != 4 {
        return Err(Error::InvalidParameter(format!(
            "an orientation path is a curve on S^3 (4 coordinates, a quaternion [x, y, z, w]); \
             this one has {}",
            curve.dim()
        )));
    }
    let mut tr = OrientationTrace {
        frame,
        times: times.to_vec(),
        quaternions: Vec::with_capacity(times.len()),
        axes: Default::default(),
        angular_velocity: Vec::with_capacity(times.len()),
        angular_speed: Vec::with_capacity(times.len()),
        angular_acceleration: Vec::new(),
    };
    for (i, &t) in times.iter().enumerate() {
        let (q, w, a): (DQuat, DVec3, DVec3) =
            rates_at(curve, t, frame).map_err(|e| e.at(format!("sample {i}")))?;
        let qa = q.to_array();
        tr.quaternions.push(qa);
        let axes = body_axes(&qa)?;
        (0..3).for_each(|k| tr.axes[k].push(axes[k]));
        tr.angular_velocity.push(w.to_array());
        tr.angular_speed.push(w.length());
        if acceleration {
            tr.angular_acceleration.push(a.to_array());
        }
    }
    Ok(tr)
}

/// Points of each curve the viewer draws at most, and points it draws in
/// all: the page stays quick with hundreds of curves and a million samples
/// written, because it draws each curve at fewer, evenly spaced parameters
/// (and says so).
pub const VIEWER_POINTS_PER_CURVE: usize = 2000;
/// See [`VIEWER_POINTS_PER_CURVE`].
pub const VIEWER_POINTS_TOTAL: usize = 150_000;
/// Curves the viewer draws at most (the first ones).
pub const VIEWER_MAX_CURVES: usize = 1000;

/// One curve for [`viewer_html`]: a curve on `S^2` (drawn as a line) or on
/// `S^3` (an orientation path, drawn as its body axes, with a time slider).
#[derive(Debug, Clone)]
pub struct ViewerCurve<'a> {
    /// The curve.
    pub curve: &'a SphereBSpline,
    /// Points it passes through (keys) or data points, with their
    /// parameters in `key_params` (may be empty).
    pub keys: Vec<Vec<f64>>,
    /// The parameter of each key (as many as `keys`, or none).
    pub key_params: Vec<f64>,
    /// Samples written for this curve (shown beside the drawn count).
    pub samples: usize,
    /// Name shown for the curve, if any.
    pub label: Option<String>,
}

const VIEWER_HTML: &str = include_str!("viewer/viewer.html");
const VIEWER_JS: &str = include_str!("viewer/viewer.js");

/// A self-contained HTML page (no network: its script and data inline) in
/// which the sphere turns with the mouse or a finger and zooms with the
/// wheel or a pinch; it shows the curves (on `S^2`), their control points
/// and keys, the parameter of the sample under the pointer and, for
/// orientation paths (on `S^3`), the body axes' traces and a time slider
/// that shows and plays the body frame.
///
/// Each curve is drawn at `min(max(samples, 400), VIEWER_POINTS_PER_CURVE,
/// max(VIEWER_POINTS_TOTAL / curves, 16))` evenly spaced parameters,
/// rounded to 4 decimals (1e-4 of the sphere's radius); the page says how
/// many it draws of how many written. Curves beyond [`VIEWER_MAX_CURVES`]
/// are refused: draw the first ones.
///
/// # Errors
/// [`Error::InvalidParameter`] for no curves, more than
/// [`VIEWER_MAX_CURVES`], a curve not on `S^2` or `S^3`, or keys and
/// `key_params` of different lengths (located at the curve); evaluation
/// errors of a curve.
pub fn viewer_html(curves: &[ViewerCurve<'_>], title: &str) -> Result<String> {
    if curves.is_empty() || curves.len() > VIEWER_MAX_CURVES {
        return Err(Error::InvalidParameter(format!(
            "the viewer draws 1 to {VIEWER_MAX_CURVES} curves, got {}",
            curves.len()
        )));
    }
    let per = (VIEWER_POINTS_TOTAL / curves.len()).clamp(16, VIEWER_POINTS_PER_CURVE);
    let mut data = String::new();
    let mut drawn_total = 0usize;
    let mut written_total = 0usize;
    let mut all3: Vec<[f64; 3]> = Vec::new();
    let _ = write!(data, "{{\"curves\":[");
    for (i, c) in curves.iter().enumerate() {
        let at = |e: Error| e.at(format!("curve {i}"));
        let dim = c.curve.dim();
        if dim != 3 && dim != 4 {
            return Err(at(Error::InvalidParameter(format!(
                "the viewer draws curves on S^2 and S^3 (3 or 4 coordinates); this one has {dim}"
            ))));
        }
        if !c.key_params.is_empty() && c.key_params.len() != c.keys.len() {
            return Err(at(Error::InvalidParameter(format!(
                "{} keys but {} key parameters",
                c.keys.len(),
                c.key_params.len()
            ))));
        }
        if let Some(k) = c.keys.iter().position(|k| k.len() != dim) {
            return Err(at(Error::InvalidParameter(format!(
                "key {k} has {} coordinates, the curve {dim}",
                c.keys[k].len()
            ))));
        }
        // Short outputs are drawn smooth, long ones decimated.
        let n = c.samples.max(400).min(per);
        let ts = c.curve.even_params(n);
        let pts = c.curve.eval_many(&ts, &Default::default()).map_err(at)?;
        drawn_total += n;
        written_total += c.samples;
        if i > 0 {
            data.push(',');
        }
        let label = json_string(c.label.as_deref().unwrap_or(""));
        let _ = write!(
            data,
            "{{\"dim\":{dim},\"label\":{label},\"samples\":{},\"t\":",
            c.samples
        );
        write_numbers(&mut data, ts.iter().copied(), true);
        data.push_str(",\"p\":");
        write_points(&mut data, pts.iter().map(|p| p.as_slice()));
        data.push_str(",\"cp\":");
        write_points(&mut data, c.curve.control_points());
        data.push_str(",\"keys\":");
        write_points(&mut data, c.keys.iter().map(|p| p.as_slice()));
        data.push_str(",\"kt\":");
        write_numbers(&mut data, c.key_params.iter().copied(), true);
        data.push('}');
        if dim == 3 {
            all3.extend(pts.iter().map(|p| [p[0], p[1], p[2]]));
        } else {
            for p in pts.iter().step_by(8) {
                all3.extend(body_axes(p).map_err(at)?);
            }
        }
    }
    let view = View::looking_at(&all3).unwrap_or_default();
    let _ = write!(data, "],\"view\":");
    // The view in full precision: the page projects with it exactly as
    // View::project does.
    let rows =
        [view.right(), view.up(), view.direction()].map(|r| r.map(|x| format!("{x:e}")).join(","));
    let _ = write!(data, "[[{}],[{}],[{}]]", rows[0], rows[1], rows[2]);
    // The title goes in as JSON and the script sets it as text, so nothing
    // in it is read as markup.
    let title = json_string(title);
    let _ = write!(
        data,
        ",\"title\":{title},\"drawn\":{drawn_total},\"written\":{written_total}}}"
    );
    // Inside <script>, "</" would end the element: the JSON has no "<" but
    // in the title and labels, which json_string leaves as they are.
    let data = data.replace('<', "\\u003c");
    Ok(VIEWER_HTML
        .replacen("{{DATA}}", &data, 1)
        .replacen("{{SCRIPT}}", VIEWER_JS, 1))
}

/// `s` as a JSON string literal, escaped as `serde_json` escapes it (so the
/// page is byte for byte what it was when serde_json wrote it): `"` and `\`
/// with a backslash, the control characters below U+0020 as `\b \t \n \f
/// \r` or `\u00xx` (lowercase hex), everything else as it is. Here rather
/// than through serde_json so that the library does not depend on it.
fn json_string(s: &str) -> String {
    let mut o = String::with_capacity(s.len() + 2);
    o.push('"');
    for c in s.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            '\u{08}' => o.push_str("\\b"),
            '\t' => o.push_str("\\t"),
            '\n' => o.push_str("\\n"),
            '\u{0c}' => o.push_str("\\f"),
            '\r' => o.push_str("\\r"),
            c if c < ' ' => {
                let _ = write!(o, "\\u{:04x}", u32::from(c));
            }
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

/// Numbers as a JSON array: parameters with 7 significant digits
/// (`precise`), else coordinates with 4 decimals; non-finite as `null`.
fn write_numbers(o: &mut String, xs: impl Iterator<Item = f64>, precise: bool) {
    o.push('[');
    for (k, x) in xs.enumerate() {
        if k > 0 {
            o.push(',');
        }
        if !x.is_finite() {
            o.push_str("null");
        } else if precise {
            let _ = write!(o, "{x:.6e}");
        } else {
            let s = format!("{x:.4}");
            let s = s.trim_end_matches('0').trim_end_matches('.');
            o.push_str(if s == "-0" || s.is_empty() { "0" } else { s });
        }
    }
    o.push(']');
}

fn write_points<'p>(o: &mut String, pts: impl Iterator<Item = &'p [f64]>) {
    o.push('[');
    for (k, p) in pts.enumerate() {
        if k > 0 {
            o.push(',');
        }
        write_numbers(o, p.iter().copied(), false);
    }
    o.push(']');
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The escaping is serde_json's (the page's bytes were written by
        /// it before), on any string, and on it followed by each ASCII
        /// character (every control character among them).
        #[test]
        fn json_string_is_serde_jsons(s in any::<String>()) {
            prop_assert_eq!(json_string(&s), serde_json::to_string(&s).unwrap());
            for c in (0u8..0x80).map(char::from) {
                let t = format!("{s}{c}");
                prop_assert_eq!(json_string(&t), serde_json::to_string(&t).unwrap());
            }
        }
    }

    #[test]
    fn view_project_is_right_handed_and_orthonormal() {
        for v in [
            View::default(),
            View::from_lat_lon(89.999, 10.0),
            View::new([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]),
            View::new([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ] {
            let (r, u, d) = (v.right(), v.up(), v.direction());
            for (a, b) in [(r, u), (u, d), (r, d)] {
                assert!(dot3(a, b).abs() < 1e-12);
            }
            let c = cross3(r, u);
            assert!((0..3).all(|k| (c[k] - d[k]).abs() < 1e-12), "{v:?}");
            assert!((v.project(d).2 - 1.0).abs() < 1e-12);
        }
    }
}
