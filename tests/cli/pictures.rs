//! The pictures `--plot` writes, checked from outside: the orientation SVG
//! (on `S^3`) structurally, against an independent computation of where its
//! points must be, then rendered to PNG by `rsvg-convert` to prove it parses;
//! the HTML viewer in a real headless Chromium (`tests/browser/viewer_check.mjs`,
//! driven over the DevTools protocol by node): it loads from `file://`
//! without console errors, draws the curve's colour at projected samples,
//! and changes when dragged or when its time slider moves.
//!
//! The external tools (Debian `librsvg2-bin`, `chromium`, `nodejs`) are
//! installed by `.ci/run`; where one is missing the test says so and
//! passes, except under a non-empty `CI`, where it fails.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use glam::{DQuat, DVec3};
use serde_json::{json, Value};
use sphspline::picture::ViewerCurve;
use sphspline::{InterpolationParams, RotationSpline, SphereBSpline};

use crate::cli_support;
use cli_support::{run_command, s, tmp};

fn cli() -> Command {
    cli_support::command(true)
}

/// `tool` on `PATH` (or `None`, with a printed reason; a failure under CI).
fn tool(names: &[&str], why: &str) -> Option<PathBuf> {
    for n in names {
        if let Ok(out) = Command::new("sh")
            .args(["-c", &format!("command -v {n}")])
            .output()
        {
            let p = String::from_utf8_lossy(&out.stdout).trim().to_string();
            if out.status.success() && !p.is_empty() {
                return Some(PathBuf::from(p));
            }
        }
    }
    let msg = format!(
        "{} not found ({why}); .ci/run installs it",
        names.join(" or ")
    );
    if std::env::var("CI").is_ok_and(|v| !v.is_empty()) {
        panic!("{msg}");
    }
    eprintln!("skipped: {msg}");
    None
}

/// Runs `c` for at most `limit`, killing it beyond; its status and output.
fn bounded(mut c: Command, limit: Duration) -> (bool, String) {
    let mut child = c
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait().expect("wait") {
            let out = child.wait_with_output().expect("output");
            return (
                st.success(),
                format!(
                    "{}{}",
                    String::from_utf8_lossy(&out.stdout),
                    String::from_utf8_lossy(&out.stderr)
                ),
            );
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return (false, format!("killed after {limit:?}"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The keyframes of the orientation tests: a turn about a tilting axis.
fn keys() -> (Vec<DQuat>, Vec<f64>) {
    let keys = (0..5)
        .map(|i| {
            let a = i as f64;
            DQuat::from_axis_angle(DVec3::new(0.3 * a, 1.0, 0.5).normalize(), 0.45 * a)
        })
        .collect();
    (keys, vec![0.0, 1.0, 2.0, 3.5, 5.0])
}

/// The tip of body axis `a` under `q = [x, y, z, w]`, from the rotation
/// matrix written out (not the library's `body_axes`).
fn axis_tip(q: &[f64], a: usize) -> [f64; 3] {
    let (x, y, z, w) = (q[0], q[1], q[2], q[3]);
    let m = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    [m[0][a], m[1][a], m[2][a]]
}

/// The numbers of an SVG path's `d` (absolute `M`/`L` only).
fn path_points(d: &str) -> Vec<(f64, f64)> {
    d.split(['M', 'L'])
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (x, y) = p.trim().split_once(',').expect("x,y");
            (x.parse().unwrap(), y.parse().unwrap())
        })
        .collect()
}

/// Values of attribute `name` in the elements of `svg` that contain `mark`.
fn attrs<'a>(svg: &'a str, mark: &str, name: &str) -> Vec<&'a str> {
    svg.lines()
        .filter(|l| l.contains(mark))
        .filter_map(|l| {
            let i = l.find(&format!(" {name}=\""))? + name.len() + 3;
            Some(&l[i..i + l[i..].find('"')?])
        })
        .collect()
}

#[test]
fn orientation_svg_has_axes_keyframes_and_rates_where_they_belong() {
    let (keys, times) = keys();
    let pts: Vec<Vec<f64>> = keys.iter().map(|q| q.to_array().to_vec()).collect();
    let dir = tmp();
    let svg_path = dir.path().join("o.svg");
    let input = json!({"curves": [{"points": pts, "params": times}], "samples": 5});
    let r = run_command(
        cli(),
        &[
            "interpolate",
            "-",
            "--plot",
            s(&svg_path),
            "--derivatives",
            "2",
        ],
        &input.to_string(),
    )
    .ok();
    assert!(
        r.stderr.contains("wrote picture") && r.stderr.contains("on S^3"),
        "{}",
        r.stderr
    );
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    // The three axis colours, each a traced path on the sphere.
    for colour in ["#d62728", "#2ca02c", "#1f6fd0"] {
        assert!(
            svg.contains(&format!(r#"stroke="{colour}" stroke-width="2.00""#)),
            "axis {colour} traced"
        );
    }
    // Keyframe attitudes: 5 keys x 3 axes, near (black outline) or far.
    let disks = svg.matches(r#"stroke="black""#).count();
    assert_eq!(disks, 15, "keyframe attitude disks");
    // Keyframe times: a dashed line per key in each of the two charts
    // (velocity, and acceleration since --derivatives 2 was asked).
    assert_eq!(svg.matches(r#"class="key""#).count(), 2 * times.len());
    // Four series per chart: |w| and three components.
    assert_eq!(svg.matches(r#"class="series""#).count(), 8);
    assert!(svg.contains("angular velocity (body frame)"));
    assert!(svg.contains("angular acceleration (body frame)"));

    // The key disks sit where the keyframes' body axes project: the
    // interpolated curve passes through the keys, so the disks' centres are
    // the orthographic images of axis_tip(key) for some view; the view is
    // recovered from the first key's three tips (r, u are orthonormal), and
    // every other disk must then be where that view puts its key's tips.
    let disk_xy: Vec<(f64, f64)> = svg
        .lines()
        .filter(|l| l.contains(r#"r="3.6""#) && l.contains(r#"stroke="black""#))
        .map(|l| {
            let cx: f64 = attrs(l, "", "cx")[0].parse().unwrap();
            let cy: f64 = attrs(l, "", "cy")[0].parse().unwrap();
            (cx, cy)
        })
        .collect();
    let sphere = svg
        .lines()
        .find(|l| l.contains(r##"fill="#f4f6fa""##))
        .unwrap();
    let c: Vec<f64> = ["cx", "cy", "r"]
        .iter()
        .map(|a| attrs(sphere, "", a)[0].parse().unwrap())
        .collect();
    let (cx, cy, rad) = (c[0], c[1], c[2]);
    // Unit-disk coordinates of every near-side disk.
    let seen: Vec<(f64, f64)> = disk_xy
        .iter()
        .map(|(x, y)| ((x - cx) / rad, (cy - y) / rad))
        .collect();
    assert!(seen.len() >= 5, "near-side keyframe disks: {}", seen.len());
    for (x, y) in &seen {
        assert!(x * x + y * y <= 1.0 + 1e-3, "disk outside the sphere");
    }
    // Each drawn disk matches the projection of one key's axis tip for the
    // view the library picks (View::looking_at, tested in src/picture.rs):
    // every projected tip on the near side appears among the disks.
    let spline =
        RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default()).unwrap();
    let trace_pts: Vec<[f64; 3]> = spline
        .curve()
        .even_params(400)
        .iter()
        .flat_map(|&t| {
            let q = spline.curve().eval(t).unwrap();
            (0..3).map(move |a| axis_tip(&q, a))
        })
        .chain(
            keys.iter()
                .flat_map(|q| (0..3).map(move |a| axis_tip(&q.to_array(), a))),
        )
        .collect();
    let view = sphspline::picture::View::looking_at(&trace_pts).unwrap();
    let mut near = 0;
    for q in &keys {
        for a in 0..3 {
            let (x, y, d) = view.project(axis_tip(&q.to_array(), a));
            if d >= 0.0 {
                near += 1;
                let best = seen
                    .iter()
                    .map(|(sx, sy)| (sx - x).hypot(sy - y))
                    .fold(f64::INFINITY, f64::min);
                assert!(best * rad < 0.05, "key tip ({x}, {y}) not drawn: {best}");
            }
        }
    }
    assert_eq!(near, seen.len(), "one disk per near-side key tip");

    // The speed curve (first series, drawn in the first chart) is |w(t)| of
    // the spline, from the angular velocity of RotationSpline: its highest
    // point is at the time of the largest speed.
    let d = attrs(&svg, r#"class="series""#, "d")[0];
    let speed = path_points(d);
    let (t0, t1) = spline.domain();
    let best_t = (0..400)
        .map(|i| t0 + (t1 - t0) * i as f64 / 399.0)
        .max_by(|a, b| {
            let w = |t: f64| spline.angular_velocity(t).unwrap().length();
            w(*a).total_cmp(&w(*b))
        })
        .unwrap();
    let top = speed.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    let (x0, x1) = (speed[0].0, speed[speed.len() - 1].0);
    let t_top = t0 + (top.0 - x0) / (x1 - x0) * (t1 - t0);
    assert!(
        (t_top - best_t).abs() < 0.03 * (t1 - t0),
        "fastest at {best_t}, drawn at {t_top}"
    );

    if let Some(rsvg) = tool(&["rsvg-convert"], "renders the SVG to PNG") {
        let png = dir.path().join("o.png");
        let (ok, out) = bounded(
            {
                let mut c = Command::new(rsvg);
                c.arg(&svg_path).arg("-o").arg(&png);
                c
            },
            Duration::from_secs(60),
        );
        assert!(ok, "rsvg-convert: {out}");
        let bytes = std::fs::read(&png).unwrap();
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000);
    }
}

#[test]
fn curves_on_higher_spheres_are_said_not_drawn() {
    let dir = tmp();
    let svg = dir.path().join("h.svg");
    let input = json!({"curves": [{"points": [[1, 0, 0, 0, 0], [0.8, 0.6, 0, 0, 0], [0.6, 0.8, 0, 0, 0]]}]});
    let r = run_command(
        cli(),
        &["interpolate", "-", "--plot", s(&svg)],
        &input.to_string(),
    )
    .ok();
    assert!(
        r.stderr
            .contains("curves on S^d for d > 3 are not drawn: 1 curve is not"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("no picture written"), "{}", r.stderr);
    assert!(!svg.exists());
}

/// The front pages' pictures (`docs/demo.svg`, `docs/orientation.svg`) are
/// what the commands written beside them in the README draw today: each
/// command is run as documented (its `--plot` redirected to a temporary
/// file) and its picture compared byte for byte with the committed one, so
/// a change to the drawing that is not followed by a regeneration fails
/// here.
#[test]
fn front_page_pictures_are_what_their_documented_commands_draw() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let dir = tmp();
    // (as the README writes the command, the picture it writes, the arguments)
    let pictures: [(&str, &str, &[&str]); 2] = [
        (
            "cargo run --release -- demo --quick --plot docs/demo.svg",
            "docs/demo.svg",
            &["demo", "--quick", "--plot"],
        ),
        (
            "sphspline interpolate docs/orientation-keys.json --derivatives 2 --plot docs/orientation.svg",
            "docs/orientation.svg",
            &["interpolate", "docs/orientation-keys.json", "--derivatives", "2", "--plot"],
        ),
    ];
    for (documented, committed, args) in pictures {
        assert!(
            readme.contains(documented),
            "README.md documents `{documented}`"
        );
        let out = dir.path().join("picture.svg");
        let mut c = cli_support::command(false);
        c.current_dir(root);
        let mut all = args.to_vec();
        all.push(s(&out));
        run_command(c, &all, "").ok();
        let drawn = std::fs::read(&out).unwrap();
        let kept = std::fs::read(root.join(committed)).unwrap();
        assert!(
            drawn == kept,
            "{committed} is not what `{documented}` draws now ({} bytes drawn, {} committed): \
             run the command to regenerate it",
            drawn.len(),
            kept.len()
        );
    }
}

/// The page's data: the JSON between `<script type="application/json" id="data">` and `</script>`.
fn page_data(html: &str) -> Value {
    let open = r#"<script type="application/json" id="data">"#;
    let i = html.find(open).unwrap() + open.len();
    let j = i + html[i..].find("</script>").unwrap();
    serde_json::from_str(&html[i..j]).unwrap()
}

/// Runs the browser check of `page`, expecting `colour` at `points`.
fn browser_check(page: &Path, points: &[[f64; 3]], colour: [u8; 3], slider: bool) {
    let Some(chromium) = tool(
        &["chromium", "chromium-browser"],
        "the viewer's browser test",
    ) else {
        return;
    };
    let Some(node) = tool(&["node", "nodejs"], "drives the browser") else {
        return;
    };
    let html = std::fs::read_to_string(page).unwrap();
    assert!(!html.contains("http://") && !html.contains("https://") && !html.contains("src="));
    let data = page_data(&html);
    let rows: Vec<Vec<f64>> = serde_json::from_value(data["view"].clone()).unwrap();
    let dot = |r: &[f64], p: &[f64; 3]| r[0] * p[0] + r[1] * p[1] + r[2] * p[2];
    let xy: Vec<[f64; 2]> = points
        .iter()
        .map(|p| [dot(&rows[0], p), dot(&rows[1], p)])
        .collect();
    let expect = page.with_extension("expect.json");
    std::fs::write(
        &expect,
        json!({"points": points, "xy": xy, "colour": colour, "slider": slider}).to_string(),
    )
    .unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/viewer_check.mjs");
    let mut c = Command::new(node);
    c.arg(script).arg(chromium).arg(page).arg(&expect);
    let (ok, out) = bounded(c, Duration::from_secs(90));
    eprintln!("{out}");
    assert!(ok, "browser check failed: {out}");
}

#[test]
fn viewer_of_curves_on_s2_loads_draws_and_turns_in_a_browser() {
    let dir = tmp();
    let page = dir.path().join("v.html");
    let pts = [
        [1.0, 0.0, 0.0],
        [0.6, 0.8, 0.0],
        [0.0, 0.8, 0.6],
        [0.0, 0.3, 0.95],
    ];
    let input = json!({"curves": [{"points": pts}], "samples": 1000});
    let r = run_command(
        cli(),
        &["interpolate", "-", "--plot", s(&page)],
        &input.to_string(),
    )
    .ok();
    assert!(r.stderr.contains("interactive"), "{}", r.stderr);
    let html = std::fs::read_to_string(&page).unwrap();
    let data = page_data(&html);
    assert_eq!(data["curves"].as_array().unwrap().len(), 1);
    assert_eq!(data["written"], 1000);
    // Samples on the curve, from the library's own interpolation of the
    // same points, away from the ends.
    let curve = sphspline::interpolate(&pts, None, &InterpolationParams::default())
        .unwrap()
        .curve;
    let on: Vec<[f64; 3]> = (1..12)
        .map(|i| {
            let p = curve.eval(i as f64 / 12.0).unwrap();
            [p[0], p[1], p[2]]
        })
        .collect();
    browser_check(&page, &on, [0x1f, 0x5f, 0xa8], false);
}

#[test]
fn viewer_of_an_orientation_path_has_a_slider_that_moves_the_frame() {
    let (keys, times) = keys();
    let spline =
        RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default()).unwrap();
    let key_pts: Vec<Vec<f64>> = keys.iter().map(|q| q.to_array().to_vec()).collect();
    let html = sphspline::picture::viewer_html(
        &[ViewerCurve {
            curve: spline.curve(),
            keys: key_pts,
            key_params: times.clone(),
            samples: 1_000_000,
            label: Some("path </script> & co".into()),
        }],
        "an orientation path",
    )
    .unwrap();
    let data = page_data(&html);
    assert_eq!(data["curves"][0]["label"], "path </script> & co");
    assert!(data["drawn"].as_u64().unwrap() <= sphspline::picture::VIEWER_POINTS_PER_CURVE as u64);
    assert!(html.contains("decimated for drawing"));
    let dir = tmp();
    let page = dir.path().join("o.html");
    std::fs::write(&page, &html).unwrap();
    // Body x's tip along the path (red), from the rotation matrix written out.
    let c: &SphereBSpline = spline.curve();
    let tips: Vec<[f64; 3]> = (1..16)
        .map(|i| axis_tip(&c.eval(5.0 * i as f64 / 16.0).unwrap(), 0))
        .collect();
    browser_check(&page, &tips, [0xd6, 0x27, 0x28], true);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]

    /// The trace's axes are the columns of the rotation matrix of the
    /// curve's point, and its rates agree with central differences of the
    /// curve's points: w_space = vec(2 q' conj(q)), w_body = conj(q) w q,
    /// acceleration the difference quotient of the velocity in each frame.
    #[test]
    fn orientation_trace_matches_finite_differences(
        angles in proptest::collection::vec(-1.2f64..1.2, 12),
        body in proptest::bool::ANY,
    ) {
        // Each key turns from the one before by 0.4 rad about x and up to
        // 0.5 rad about each axis more: distinct keys, close enough for a
        // cubic through them to exist.
        let mut keys = vec![DQuat::from_euler(glam::EulerRot::XYZ, angles[0], angles[1], angles[2])];
        for i in 1..4 {
            let a = &angles[3 * i..3 * i + 3];
            let step = DQuat::from_euler(glam::EulerRot::XYZ, 0.4 + 0.4 * a[0], 0.4 * a[1], 0.4 * a[2]);
            keys.push(keys[i - 1] * step);
        }
        let times = [0.0, 0.7, 1.9, 3.0];
        let s = RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default())
            .unwrap();
        let c = s.curve();
        let frame = if body { sphspline::Frame::Body } else { sphspline::Frame::Space };
        let ts: Vec<f64> = (1..20).map(|i| 3.0 * i as f64 / 20.0).collect();
        let tr = sphspline::picture::orientation_trace(c, &ts, frame, true).unwrap();
        let q_at = |t: f64| sphspline::point_to_quat(&c.eval(t).unwrap()).unwrap();
        let h = 1e-5;
        let rate = |t: f64| {
            let (a, b, q) = (q_at(t - h), q_at(t + h), q_at(t));
            let b = if a.dot(b) < 0.0 { -b } else { b };
            let dq = (b - a) * (0.5 / h);
            let w = (dq * q.conjugate()) * 2.0;
            let w = DVec3::new(w.x, w.y, w.z);
            if body { q.conjugate() * w } else { w }
        };
        for (i, &t) in ts.iter().enumerate() {
            let q = c.eval(t).unwrap();
            for a in 0..3 {
                let want = axis_tip(&q, a);
                let got = tr.axes[a][i];
                for k in 0..3 {
                    proptest::prop_assert!((want[k] - got[k]).abs() < 1e-12);
                }
            }
            let w = DVec3::from_array(tr.angular_velocity[i]);
            proptest::prop_assert!((w - rate(t)).length() < 1e-6 * (1.0 + w.length()), "t={t}: {w:?} vs {:?}", rate(t));
            proptest::prop_assert!((tr.angular_speed[i] - w.length()).abs() < 1e-15);
            let da = (rate(t + 1e-4) - rate(t - 1e-4)) / 2e-4;
            let acc = DVec3::from_array(tr.angular_acceleration[i]);
            proptest::prop_assert!((acc - da).length() < 1e-4 * (1.0 + acc.length()), "t={t}: {acc:?} vs {da:?}");
        }
    }
}

#[test]
fn viewer_html_refuses_what_it_cannot_draw_naming_the_curve() {
    let s2 = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 1, None).unwrap();
    let s4 = SphereBSpline::new(
        &[[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0]],
        1,
        None,
    )
    .unwrap();
    let item = |c: &'static SphereBSpline| ViewerCurve {
        curve: c,
        keys: Vec::new(),
        key_params: Vec::new(),
        samples: 10,
        label: None,
    };
    let s2: &'static SphereBSpline = Box::leak(Box::new(s2));
    let s4: &'static SphereBSpline = Box::leak(Box::new(s4));
    assert!(sphspline::picture::viewer_html(&[], "x")
        .unwrap_err()
        .to_string()
        .contains("1 to"));
    let e = sphspline::picture::viewer_html(&[item(s2), item(s4)], "x")
        .unwrap_err()
        .to_string();
    assert!(e.contains("curve 1") && e.contains("S^2 and S^3"), "{e}");
    let mut bad = item(s2);
    bad.keys = vec![vec![1.0, 0.0, 0.0]];
    bad.key_params = vec![0.0, 1.0];
    let e = sphspline::picture::viewer_html(&[item(s2), bad], "x")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("curve 1") && e.contains("1 keys but 2 key parameters"),
        "{e}"
    );
    // The page's view is the library's View for the drawn points, and it
    // draws at least 400 points of a short output.
    let html = sphspline::picture::viewer_html(&[item(s2)], "x").unwrap();
    let data = page_data(&html);
    let drawn: Vec<[f64; 3]> = serde_json::from_value(data["curves"][0]["p"].clone()).unwrap();
    assert_eq!(drawn.len(), 400);
    let exact: Vec<[f64; 3]> = s2
        .even_params(400)
        .iter()
        .map(|&t| {
            let p = s2.eval(t).unwrap();
            [p[0], p[1], p[2]]
        })
        .collect();
    let v = sphspline::picture::View::looking_at(&exact).unwrap();
    let rows: Vec<Vec<f64>> = serde_json::from_value(data["view"].clone()).unwrap();
    // (The drawn points are the same evaluations in another order of
    // summation: equal to rounding.)
    for (row, want) in rows.iter().zip([v.right(), v.up(), v.direction()]) {
        assert!((0..3).all(|k| (row[k] - want[k]).abs() < 1e-12), "{rows:?}");
    }
    for (d, e) in drawn.iter().zip(&exact) {
        assert!((0..3).all(|k| (d[k] - e[k]).abs() <= 5e-5));
    }
}
