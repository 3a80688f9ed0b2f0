//! Integration tests of the `sphspline` binary: every subcommand on small
//! inputs, the JSON contract field by field against closed forms computed
//! here (never by the crate), NPY files read and written by a small NPY
//! codec in this file, every class of bad input with its exit code and
//! message, and the demo on a machine whose Vulkan driver is hidden.
//!
//! The contract tests pin `SPHSPLINE_BACKEND=cpu` so that results are `f64`
//! whatever the machine; the GPU tests at the end run when an adapter is
//! found, say they skip otherwise (`sphspline::gpu::skip_gpu_test`), and fail
//! when `CI` is set to anything non-empty.

use std::io::{Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};

use serde_json::{json, Value};

use crate::cli_support;
use cli_support::{files, npy_read, npy_write, run_command, s, tmp, Run};

/// The binary with a clean environment: CPU backend unless `gpu`.
fn cmd(gpu: bool) -> Command {
    cli_support::command(!gpu)
}

/// Runs `c` with `args`, feeding `stdin`, in `dir` if given.
fn run_in(mut c: Command, args: &[&str], stdin: &str, dir: Option<&Path>) -> Run {
    if let Some(d) = dir {
        c.current_dir(d);
    }
    run_command(c, args, stdin)
}

/// Runs on the CPU backend with `stdin` as input.
fn run(args: &[&str], stdin: &str) -> Run {
    run_in(cmd(false), args, stdin, None)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(f)
        .collect()
}

fn norm(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn unit(a: &[f64]) -> Vec<f64> {
    let n = norm(a);
    a.iter().map(|x| x / n).collect()
}

/// Angle between two vectors, stable near 0 and pi: 2 atan2(|a-b|, |a+b|).
fn angle(a: &[f64], b: &[f64]) -> f64 {
    let (a, b) = (unit(a), unit(b));
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let s: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
    2.0 * norm(&d).atan2(norm(&s))
}

/// Slerp written out: sin((1-t)w)/sin(w) a + sin(tw)/sin(w) b.
fn slerp(a: &[f64], b: &[f64], t: f64) -> Vec<f64> {
    let w = angle(a, b);
    let (ca, cb) = (((1.0 - t) * w).sin() / w.sin(), (t * w).sin() / w.sin());
    a.iter().zip(b).map(|(x, y)| ca * x + cb * y).collect()
}

/// The point at angle `a` on the equator.
fn eq(a: f64) -> [f64; 3] {
    [a.cos(), a.sin(), 0.0]
}

fn assert_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
    let e = angle(got, want);
    assert!(
        e <= tol,
        "{what}: got {got:?}, want {want:?}: angle {e:e} > tolerance {tol:e}"
    );
}

// The NPY files are read and written by the tests' own codec
// (`tests/cli_support`), independent of the command's.

// ------------------------------------------------------------- average

#[test]
fn average_of_two_points_is_the_slerp_midpoint() {
    let (a, b) = ([0.3, -0.2, 0.9], [-0.5, 0.7, 0.4]);
    let input = json!({"points": [a, b]}).to_string();
    let out = run(&["average", "-"], &input).ok().json();
    let want = slerp(&unit(&a), &unit(&b), 0.5);
    assert_close(&vecf(&out["average"]), &want, 2e-16, "average");
    assert!((norm(&vecf(&out["average"])) - 1.0).abs() < 1e-15);
    assert!(
        out["iterations"].as_u64().is_some(),
        "iterations: {}",
        out["iterations"]
    );
    assert!(f(&out["residual"]) <= 1e-15, "residual {}", out["residual"]);
    assert_eq!(out["algorithm"], "a2");
    assert_eq!(out["backend"], "cpu");
}

#[test]
fn average_on_a_great_circle_is_the_weighted_mean_angle() {
    // On a great circle the log map is the angle difference, so the
    // spherical average of eq(a_i) with weights w_i is eq(sum w_i a_i / sum w_i).
    let angles = [0.0, 0.5, 1.2];
    let weights = [1.0, 2.0, 3.0];
    let input = json!({"points": angles.map(eq), "weights": weights}).to_string();
    let want = eq((0.0 + 1.0 + 3.6) / 6.0);
    for alg in ["a1", "a2"] {
        let out = run(&["average", "-", "--algorithm", alg], &input)
            .ok()
            .json();
        assert_close(&vecf(&out["average"]), &want, 1e-14, alg);
        assert_eq!(out["algorithm"], alg);
    }
}

#[test]
fn average_batch_gives_one_output_per_input() {
    let input = json!({"batch": [
        {"points": [eq(0.0), eq(1.0)]},
        {"points": [eq(0.0), eq(1.0)], "weights": [3.0, 1.0]},
        {"points": [[1.0, 0.0], [0.0, 1.0]]},
        {"points": [[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0]]}
    ]})
    .to_string();
    let out = run(&["average", "-"], &input).ok().json();
    let avgs = out["averages"].as_array().expect("averages");
    assert_eq!(avgs.len(), 4);
    assert_close(&vecf(&avgs[0]["average"]), &eq(0.5), 1e-15, "equal weights");
    assert_close(&vecf(&avgs[1]["average"]), &eq(0.25), 1e-15, "weights 3:1");
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_close(&vecf(&avgs[2]["average"]), &[h, h], 1e-15, "S^1");
    assert_close(
        &vecf(&avgs[3]["average"]),
        &[h, h, 0.0, 0.0, 0.0],
        1e-15,
        "S^4",
    );
    for a in avgs {
        for k in ["average", "iterations", "residual", "algorithm"] {
            assert!(a.get(k).is_some(), "missing {k} in {a}");
        }
    }
}

#[test]
fn average_latlon_in_and_out() {
    let out = run(
        &["average", "-", "--latlon"],
        r#"{"points": [[0, 0], [0, 90]]}"#,
    )
    .ok()
    .json();
    let ll = vecf(&out["average"]);
    assert_eq!(ll.len(), 2);
    assert!(
        ll[0].abs() < 1e-12 && (ll[1] - 45.0).abs() < 1e-12,
        "{ll:?}"
    );
}

#[test]
fn average_npy_round_trip() {
    let dir = tmp();
    let (p, w, a) = (
        dir.path().join("P.npy"),
        dir.path().join("W.npy"),
        dir.path().join("A.npy"),
    );
    // m = 3 sets of n = 2 points on the equator, weights 1:3.
    let sets = [(0.0, 1.0), (0.5, 0.7), (-1.0, 1.0)];
    let pts: Vec<f64> = sets
        .iter()
        .flat_map(|&(x, y)| eq(x).into_iter().chain(eq(y)))
        .collect();
    npy_write(&p, &[3, 2, 3], &pts);
    npy_write(&w, &[3, 2], &[1.0, 3.0, 1.0, 3.0, 1.0, 3.0]);
    run(
        &[
            "average",
            "--points",
            s(&p),
            "--weights",
            s(&w),
            "--output",
            s(&a),
        ],
        "",
    )
    .ok();
    let (shape, data) = npy_read(&a);
    assert_eq!(shape, vec![3, 3]);
    for (k, &(x, y)) in sets.iter().enumerate() {
        let want = eq(0.25 * x + 0.75 * y);
        assert_close(&data[3 * k..3 * k + 3], &want, 1e-15, &format!("set {k}"));
    }
    // Without weights: equal weights.
    run(&["average", "--points", s(&p), "-o", s(&a)], "").ok();
    let (_, data) = npy_read(&a);
    assert_close(&data[..3], &eq(0.5), 1e-15, "equal weights");
}

#[test]
fn average_csv_has_a_header_and_one_row_per_set() {
    let dir = tmp();
    let o = dir.path().join("a.csv");
    let input = json!({"batch": [{"points": [eq(0.0), eq(1.0)]}, {"points": [eq(0.2), eq(0.4)]}]});
    run(&["average", "-", "-o", s(&o)], &input.to_string()).ok();
    let text = std::fs::read_to_string(&o).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows[0], "average,x,y,z,iterations,residual");
    assert_eq!(rows.len(), 3);
    let cells: Vec<f64> = rows[2].split(',').map(|c| c.parse().unwrap()).collect();
    assert_close(&cells[1..4], &eq(0.3), 1e-15, "row 2");
}

// ------------------------------------------------------------- eval

#[test]
fn eval_on_a_great_circle_follows_the_blended_angle() {
    // Control points on the equator: s(t) = eq(sum_j N_j(t) a_j). For the
    // quadratic Bezier, N = ((1-t)^2, 2t(1-t), t^2).
    let a = [0.0, 0.6, 1.0];
    let input = json!({"curves": [{"control_points": a.map(eq), "degree": 2}], "samples": 5});
    let out = run(&["eval", "-"], &input.to_string()).ok().json();
    assert_eq!(out["backend"], "cpu");
    let c = &out["curves"][0];
    assert_eq!(c["degree"], 2);
    assert_eq!(vecf(&c["knots"]), vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    assert_eq!(c["control_points"].as_array().unwrap().len(), 3);
    assert!(c.get("interpolated").is_none() && c.get("residual").is_none());
    let samples = c["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 5);
    for (j, smp) in samples.iter().enumerate() {
        let t = j as f64 / 4.0;
        assert_eq!(f(&smp["t"]), t, "samples evenly spaced, ends included");
        let blend = (1.0 - t).powi(2) * a[0] + 2.0 * t * (1.0 - t) * a[1] + t * t * a[2];
        assert_close(&vecf(&smp["point"]), &eq(blend), 1e-15, &format!("t = {t}"));
    }
}

#[test]
fn eval_explicit_knots_sample_params_and_samples_flag() {
    let cps = [eq(0.0), eq(0.4), eq(0.8), eq(1.2)];
    // Cubic Bezier on [0, 2]: domain from the knots, explicit parameters.
    let input = json!({"curves": [{"control_points": cps, "knots": [0, 0, 0, 0, 2, 2, 2, 2],
                                   "sample_params": [0, 0.5, 2]}]});
    let out = run(&["eval", "-"], &input.to_string()).ok().json();
    let c = &out["curves"][0];
    assert_eq!(c["degree"], 3, "degree implied by the knots");
    let ts: Vec<f64> = c["samples"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| f(&x["t"]))
        .collect();
    assert_eq!(ts, vec![0.0, 0.5, 2.0]);
    // Equally spaced angles: the blended angle is linear in t (0.6 t).
    for smp in c["samples"].as_array().unwrap() {
        assert_close(
            &vecf(&smp["point"]),
            &eq(0.6 * f(&smp["t"])),
            1e-15,
            "linear",
        );
    }
    // Top-level sample_params, and --samples overriding a count.
    let input = json!({"curves": [{"control_points": cps}], "sample_params": [0.25]});
    let out = run(&["eval", "-"], &input.to_string()).ok().json();
    assert_eq!(out["curves"][0]["samples"].as_array().unwrap().len(), 1);
    let input = json!({"curves": [{"control_points": cps}], "samples": 3});
    let out = run(&["eval", "-", "--samples", "7"], &input.to_string())
        .ok()
        .json();
    assert_eq!(out["curves"][0]["samples"].as_array().unwrap().len(), 7);
    // Default: 64 samples, clamped uniform cubic knots.
    let input =
        json!({"curves": [{"control_points": [eq(0.0), eq(0.3), eq(0.6), eq(0.9), eq(1.2)]}]});
    let out = run(&["eval", "-"], &input.to_string()).ok().json();
    assert_eq!(out["curves"][0]["samples"].as_array().unwrap().len(), 64);
    assert_eq!(
        vecf(&out["curves"][0]["knots"]),
        vec![0., 0., 0., 0., 0.5, 1., 1., 1., 1.]
    );
}

#[test]
fn eval_output_is_valid_eval_input() {
    let input = json!({"curves": [{"control_points": [[1, 0, 0], [0.6, 0.8, 0.1], [0.1, 0.9, 0.5], [0, 0.5, 1]]}],
                       "samples": 9});
    let first = run(&["eval", "-"], &input.to_string()).ok();
    let second = run(&["eval", "-", "--samples", "9"], &first.stdout).ok();
    let (a, b) = (first.json(), second.json());
    let (a, b) = (&a["curves"][0], &b["curves"][0]);
    assert_eq!(a["knots"], b["knots"]);
    // Normalising a unit vector again may move its last bit, no more.
    let (sa, sb) = (
        a["samples"].as_array().unwrap(),
        b["samples"].as_array().unwrap(),
    );
    assert_eq!(sa.len(), sb.len());
    for (x, y) in sa.iter().zip(sb) {
        assert_eq!(x["t"], y["t"]);
        assert_close(&vecf(&x["point"]), &vecf(&y["point"]), 1e-15, "resampled");
    }
}

#[test]
fn eval_s3_and_other_dimensions() {
    let input = json!({"curves": [
        {"control_points": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]], "degree": 2},
        {"control_points": [[1, 0], [0, 1], [-1, 0.5]], "degree": 1}
    ], "samples": 3});
    let out = run(&["eval", "-"], &input.to_string()).ok().json();
    let q = vecf(&out["curves"][0]["samples"][1]["point"]);
    assert_eq!(q.len(), 4);
    assert!(
        (q[0] - q[2]).abs() < 1e-15 && q[3] == 0.0,
        "symmetric: {q:?}"
    );
    // Degree 1 on S^1: the midpoint of the first leg is at 45 degrees.
    let p = vecf(&out["curves"][1]["samples"][1]["point"]);
    assert_close(&p, &[0.0, 1.0], 1e-15, "S^1 at the middle knot");
}

#[test]
fn eval_csv_rows() {
    let dir = tmp();
    let o = dir.path().join("s.csv");
    let input = json!({"curves": [{"control_points": [eq(0.0), eq(1.0)], "degree": 1},
                                  {"control_points": [eq(1.0), eq(2.0)], "degree": 1}], "samples": 3});
    run(&["eval", "-", "-o", s(&o)], &input.to_string()).ok();
    let text = std::fs::read_to_string(&o).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows[0], "curve,t,x,y,z");
    assert_eq!(rows.len(), 7);
    let last: Vec<f64> = rows[6].split(',').map(|c| c.parse().unwrap()).collect();
    assert_eq!((last[0], last[1]), (1.0, 1.0));
    assert_close(&last[2..], &eq(2.0), 1e-15, "last sample");
}

#[test]
fn eval_npy_output_matches_json_bit_for_bit() {
    let dir = tmp();
    let o = dir.path().join("S.npy");
    let input = json!({"curves": [
        {"control_points": [[1, 0, 0], [0.6, 0.8, 0.1], [0.1, 0.9, 0.5], [0, 0.5, 1]]},
        {"control_points": [[0, 0, 1], [0.3, 0.1, 0.9], [0.5, 0.5, 0.5]], "degree": 2}
    ], "samples": 11})
    .to_string();
    let json_out = run(&["eval", "-"], &input).ok().json();
    run(&["eval", "-", "--output", s(&o)], &input).ok();
    let (shape, pts) = npy_read(&o);
    let (pshape, params) = npy_read(&dir.path().join("S.params.npy"));
    assert_eq!(shape, vec![22, 3]);
    assert_eq!(pshape, vec![22, 2]);
    let mut row = 0;
    for (c, curve) in json_out["curves"].as_array().unwrap().iter().enumerate() {
        for smp in curve["samples"].as_array().unwrap() {
            // JSON numbers round-trip f64 exactly, so the two agree bit for bit.
            assert_eq!(
                vecf(&smp["point"]),
                pts[3 * row..3 * row + 3].to_vec(),
                "row {row}"
            );
            assert_eq!(params[2 * row], f(&smp["t"]));
            assert_eq!(params[2 * row + 1], c as f64);
            row += 1;
        }
    }
}

#[test]
fn eval_npy_input_matches_json_input() {
    let dir = tmp();
    let c = dir.path().join("C.npy");
    let cps = [
        [eq(0.0), eq(0.5), eq(1.0), eq(1.5)],
        [eq(2.0), eq(2.2), eq(2.4), eq(2.6)],
    ];
    let flat: Vec<f64> = cps.iter().flatten().flatten().copied().collect();
    npy_write(&c, &[2, 4, 3], &flat);
    let from_npy = run(&["eval", "--control-points", s(&c), "--samples", "5"], "")
        .ok()
        .json();
    let input =
        json!({"curves": [{"control_points": cps[0]}, {"control_points": cps[1]}], "samples": 5});
    let from_json = run(&["eval", "-"], &input.to_string()).ok().json();
    assert_eq!(from_npy, from_json);
}

// ------------------------------------------------------------- interpolate

/// Chord-length parameters computed here.
fn chordal(points: &[[f64; 3]]) -> Vec<f64> {
    let mut t = vec![0.0];
    for w in points.windows(2) {
        t.push(t.last().unwrap() + angle(&w[0], &w[1]));
    }
    let total = *t.last().unwrap();
    t.iter().map(|x| x / total).collect()
}

fn ll(lat: f64, lon: f64) -> [f64; 3] {
    let (a, o) = (lat.to_radians(), lon.to_radians());
    [a.cos() * o.cos(), a.cos() * o.sin(), a.sin()]
}

#[test]
fn interpolate_passes_through_its_points() {
    let pts = [
        ll(0.0, -55.0),
        ll(10.0, -45.0),
        ll(35.0, 5.0),
        ll(5.0, 55.0),
        ll(-10.0, 80.0),
    ];
    for par in ["uniform", "chordal", "centripetal"] {
        let input = json!({"curves": [{"points": pts, "parametrization": par}], "samples": 9});
        let out = run(&["interpolate", "-"], &input.to_string()).ok().json();
        let c = &out["curves"][0];
        let interp = c["interpolated"].as_array().unwrap();
        assert_eq!(interp.len(), pts.len());
        let ts: Vec<f64> = interp.iter().map(|x| f(&x["t"])).collect();
        if par == "chordal" {
            for (a, b) in ts.iter().zip(chordal(&pts)) {
                assert!((a - b).abs() < 1e-15, "{par}: t {a} vs {b}");
            }
        }
        if par == "uniform" {
            assert_eq!(ts, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        }
        for (x, p) in interp.iter().zip(&pts) {
            assert_close(&vecf(&x["point"]), p, 1e-15, "echoed point");
        }
        assert!(
            f(&c["residual"]) <= 1e-13,
            "{par}: residual {}",
            c["residual"]
        );
        assert!(c["iterations"].as_u64().is_some());
        assert_eq!(c["samples"].as_array().unwrap().len(), 9);
        // Feed the curve back to eval at the interpolation parameters: it
        // must pass through every point.
        let back = json!({"curves": [{"control_points": c["control_points"], "knots": c["knots"],
                                      "degree": c["degree"], "sample_params": ts}]});
        let e = run(&["eval", "-"], &back.to_string()).ok().json();
        for (smp, p) in e["curves"][0]["samples"]
            .as_array()
            .unwrap()
            .iter()
            .zip(&pts)
        {
            assert_close(
                &vecf(&smp["point"]),
                p,
                1e-13,
                &format!("{par}: s(t_i) = c_i"),
            );
        }
    }
}

#[test]
fn interpolate_with_keyframe_times_and_latlon() {
    let input = r#"{"curves": [{"points": [[0, 0], [10, 20], [0, 40]], "params": [0, 1, 3]}], "samples": 4}"#;
    let out = run(&["interpolate", "-", "--latlon"], input).ok().json();
    let c = &out["curves"][0];
    let knots = vecf(&c["knots"]);
    assert_eq!(
        (knots[0], *knots.last().unwrap()),
        (0.0, 3.0),
        "domain of the keyframes"
    );
    let ts: Vec<f64> = c["interpolated"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| f(&x["t"]))
        .collect();
    assert_eq!(ts, vec![0.0, 1.0, 3.0]);
    let mid = vecf(&c["interpolated"][1]["point"]);
    assert!(
        (mid[0] - 10.0).abs() < 1e-12 && (mid[1] - 20.0).abs() < 1e-12,
        "{mid:?}"
    );
    assert_eq!(vecf(&c["samples"][3]["point"]).len(), 2, "lat/lon out");
    assert_eq!(c["degree"], 2, "degree lowered to n for 3 points");
}

#[test]
fn interpolate_npy_points_and_params() {
    let dir = tmp();
    let (p, t, o) = (
        dir.path().join("P.npy"),
        dir.path().join("T.npy"),
        dir.path().join("S.npy"),
    );
    let pts = [[ll(0.0, 0.0), ll(20.0, 30.0), ll(0.0, 60.0), ll(-20.0, 90.0)]; 2];
    npy_write(
        &p,
        &[2, 4, 3],
        &pts.iter().flatten().flatten().copied().collect::<Vec<_>>(),
    );
    npy_write(&t, &[2, 4], &[0.0, 1.0, 2.0, 3.0, 0.0, 2.0, 3.0, 4.0]);
    run(
        &[
            "interpolate",
            "--points",
            s(&p),
            "--params",
            s(&t),
            "--samples",
            "4",
            "-o",
            s(&o),
        ],
        "",
    )
    .ok();
    let (shape, data) = npy_read(&o);
    let (_, params) = npy_read(&dir.path().join("S.params.npy"));
    assert_eq!(shape, vec![8, 3]);
    // Both ends are interpolated points.
    assert_close(&data[..3], &pts[0][0], 1e-13, "start");
    assert_close(&data[21..24], &pts[1][3], 1e-13, "end");
    assert_eq!(
        params[..8].to_vec(),
        vec![0.0, 0.0, 1.0, 0.0, 2.0, 0.0, 3.0, 0.0]
    );
    assert_eq!((params[14], params[15]), (4.0, 1.0));
}

// ------------------------------------------------------------- plots

#[test]
fn plot_draws_curves_control_points_and_interpolated_points() {
    let dir = tmp();
    let svg = dir.path().join("c.svg");
    let input = json!({"curves": [
        {"points": [ll(0.0, -40.0), ll(30.0, 0.0), ll(0.0, 40.0), ll(-20.0, 100.0), ll(10.0, 160.0)]},
        {"points": [[1, 0, 0, 0], [0.8, 0.6, 0, 0], [0.6, 0.8, 0, 0]]}
    ], "samples": 3});
    let r = run(&["interpolate", "-", "--plot", s(&svg)], &input.to_string()).ok();
    assert!(r.stderr.contains("wrote picture"), "{}", r.stderr);
    assert!(
        r.stderr.contains("only curves on S^2 are drawn"),
        "{}",
        r.stderr
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"));
    // 5 interpolated disks (filled with the curve colour, black outline),
    // 5 control circles (white), and a dotted far side (the curve reaches
    // 100 degrees of longitude away from the view).
    assert_eq!(
        text.matches(r#"stroke="black""#).count(),
        5,
        "interpolated disks"
    );
    assert!(
        text.matches(r#"r="4" fill="white""#).count() >= 5,
        "control circles"
    );
    assert!(text.contains("stroke-dasharray"), "far side dotted");
}

// ------------------------------------------------------------- errors

/// Runs a failing command with `--output` in a fresh folder; checks the
/// exit code, that stderr names the reason, and that nothing was written.
fn fails(args: &[&str], input: &str, code: i32, message: &str) {
    let dir = tmp();
    let out = dir.path().join("out.json");
    let mut a: Vec<&str> = args.to_vec();
    if !args.contains(&"--output") {
        a.extend(["--output", s(&out)]);
    }
    let r = run_in(cmd(false), &a, input, Some(dir.path()));
    assert_eq!(r.code, code, "{args:?}: exit code; stderr: {}", r.stderr);
    assert!(
        r.stderr.contains(message),
        "{args:?}: stderr lacks {message:?}:\n{}",
        r.stderr
    );
    assert!(r.stdout.is_empty(), "{args:?}: stdout: {}", r.stdout);
    assert!(
        files(dir.path()).is_empty(),
        "{args:?}: left {:?}",
        files(dir.path())
    );
}

#[test]
fn bad_json_is_exit_2_with_line_and_column() {
    fails(
        &["average", "-"],
        "{\"points\": [[1, 0, 0],\n [0, 1, 0]",
        2,
        "<stdin>: invalid JSON at line 2 column",
    );
    fails(
        &["eval", "-"],
        "{\"curves\": [}",
        2,
        "invalid JSON at line 1 column 13",
    );
    fails(&["average", "-"], "", 2, "empty input");
    fails(
        &["average", "-"],
        "[1, 2]",
        2,
        "expected an object, found an array",
    );
}

#[test]
fn bad_values_name_the_item() {
    // Python's json writes NaN for a NaN float: the message names the point.
    let mut curves = vec![json!({"control_points": [eq(0.0), eq(0.5), eq(1.0)]}); 3];
    curves.push(json!("PLACEHOLDER"));
    let nan_curve = (0..9)
        .map(|i| {
            if i == 7 {
                "[0, NaN, 1]".to_string()
            } else {
                format!("[1, {}, 0]", i as f64 * 0.1)
            }
        })
        .collect::<Vec<_>>()
        .join(", ");
    let text = json!({"curves": curves}).to_string().replace(
        "\"PLACEHOLDER\"",
        &format!("{{\"control_points\": [{nan_curve}]}}"),
    );
    fails(
        &["eval", "-"],
        &text,
        2,
        "<stdin>: curve 3, point 7: not a finite number",
    );
    fails(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1]]}]}"#,
        2,
        "curve 0, point 1: 2 coordinates, expected 3",
    );
    fails(
        &["average", "-"],
        r#"{"points": [[1, 0, 0], [0, Infinity, 0]]}"#,
        2,
        "point 1: not a finite number",
    );
    fails(
        &["average", "-"],
        r#"{"points": [[1, 0, 0], [0, 1, 0]], "weights": [1, -1]}"#,
        2,
        "weight 1: negative",
    );
    fails(
        &["average", "-"],
        r#"{"points": [[1, 0, 0], [0, 1, 0]], "weights": [1]}"#,
        2,
        "2 points but 1 weights",
    );
    fails(
        &["average", "-"],
        r#"{"points": [[1, 0, 0]], "wieghts": [1]}"#,
        2,
        "unknown field \"wieghts\"",
    );
    fails(
        &["average", "-", "--latlon"],
        r#"{"points": [[1, 0, 0]]}"#,
        2,
        "point 0: with --latlon a point is [latitude, longitude]",
    );
    fails(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1,0,0],[0,1,0],[0,0,1]], "degree": 2, "sample_params": [0.5, 2]}]}"#,
        2,
        "curve 0, sample 1: t = 2 lies outside the curve's domain [0, 1]",
    );
    fails(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1,0,0],[0,1,0],[0,0,1]], "degree": 2, "knots": [0, 1, 0.5, 1, 1, 1]}]}"#,
        2,
        "curve 0: invalid knot vector",
    );
    fails(
        &["interpolate", "-"],
        r#"{"curves": [{"points": [[1,0,0],[0,1,0],[0,1,0]]}]}"#,
        2,
        "curve 0, points 1 and 2 coincide",
    );
    fails(
        &["interpolate", "-"],
        r#"{"curves": [{"points": [[1,0,0],[0,1,0],[0,0,1]], "params": [0, 2, 1]}]}"#,
        2,
        "curve 0, parameter 2: parameters must be finite and strictly increasing",
    );
}

#[test]
fn antipodal_average_is_exit_2_naming_the_average() {
    let mut batch: Vec<Value> = (0..12)
        .map(|i| json!({"points": [eq(0.0), eq(0.1 * i as f64)]}))
        .collect();
    batch.push(json!({"points": [[1, 0, 0], [-1, 0, 0]]}));
    fails(
        &["average", "-"],
        &json!({"batch": batch}).to_string(),
        2,
        "average 12: points do not lie in an open hemisphere, so the spherical average is not defined",
    );
    fails(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [-1, 0, 0]], "degree": 1}]}"#,
        2,
        "curve 0, span 1",
    );
}

#[test]
fn bad_npy_and_usage_are_exit_2() {
    let dir = tmp();
    let p = dir.path().join("P.npy");
    npy_write(&p, &[2, 3], &[0.0; 6]);
    fails(
        &["average", "--points", s(&p)],
        "",
        2,
        "expected an array of shape [m, n, d+1]",
    );
    let w = dir.path().join("W.npy");
    let p3 = dir.path().join("P3.npy");
    npy_write(&p3, &[1, 2, 3], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    npy_write(&w, &[1, 3], &[1.0; 3]);
    fails(
        &["average", "--points", s(&p3), "--weights", s(&w)],
        "",
        2,
        "expected weights of shape [1, 2]",
    );
    std::fs::write(dir.path().join("junk.npy"), b"not numpy").unwrap();
    fails(
        &["eval", "--control-points", s(&dir.path().join("junk.npy"))],
        "",
        2,
        "not a readable NPY file",
    );
    fails(
        &["eval", "missing.json"],
        "",
        2,
        "missing.json: cannot read",
    );
    fails(
        &[
            "average", "-", "--output", "x.npy", "--format", "npy", "--bogus",
        ],
        "{}",
        2,
        "--bogus",
    );
    let r = run(&["eval", "-", "--format", "npy"], r#"{"curves": []}"#);
    assert_eq!(r.code, 2);
    assert!(r.stderr.contains("needs a file"), "{}", r.stderr);
    let r = run(&["eval", "-", "--output", "x.txt"], r#"{"curves": []}"#);
    assert_eq!(r.code, 2);
    assert!(
        r.stderr.contains("cannot tell the output format"),
        "{}",
        r.stderr
    );
    let r = run_in(
        cmd(false),
        &["average", "-", "--tolerance", "-1"],
        "{}",
        None,
    );
    assert_eq!(r.code, 2, "clap rejects a negative tolerance");
}

#[test]
fn runtime_failures_are_exit_1_and_write_nothing() {
    // A1 needs more than one iteration for spread points.
    fails(
        &["average", "-", "--algorithm", "a1", "--max-iterations", "1"],
        &json!({"points": [eq(0.0), eq(1.0), [0, 0, 1]], "weights": [1, 2, 3]}).to_string(),
        1,
        "no convergence after",
    );
    // A picture that cannot be written fails the run before the output is.
    fails(
        &["eval", "-", "--plot", "/nonexistent/dir/c.svg"],
        &json!({"curves": [{"control_points": [eq(0.0), eq(1.0)]}]}).to_string(),
        1,
        "/nonexistent/dir/c.svg: cannot create the output file",
    );
    // No GPU: validate says so.
    let mut c = cmd(true);
    c.env("VK_DRIVER_FILES", "/nonexistent")
        .env("VK_ICD_FILENAMES", "/nonexistent");
    let r = run_in(c, &["validate"], "", None);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stderr.contains("validate needs a GPU"), "{}", r.stderr);
    let r = run_in(cmd(false), &["validate"], "", None);
    assert_eq!(r.code, 1);
    assert!(
        r.stderr.contains("SPHSPLINE_BACKEND=cpu selects the CPU"),
        "{}",
        r.stderr
    );
}

#[test]
fn a_failed_run_keeps_the_old_output() {
    let dir = tmp();
    let out = dir.path().join("out.json");
    std::fs::write(&out, "old").unwrap();
    let r = run(
        &["average", "-", "-o", s(&out)],
        r#"{"points": [[1, 0, 0], [-1, 0, 0]]}"#,
    );
    assert_eq!(r.code, 2);
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "old");
    assert_eq!(files(dir.path()), vec!["out.json".to_string()]);
    // A successful run replaces it whole.
    run(
        &["average", "-", "-o", s(&out)],
        r#"{"points": [[1, 0, 0]]}"#,
    )
    .ok();
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(vecf(&v["average"]), vec![1.0, 0.0, 0.0]);
}

#[test]
fn a_closed_stdout_is_not_an_error() {
    let mut child = cmd(false)
        .args(["eval", "-", "--samples", "100000"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(
            json!({"curves": [{"control_points": [eq(0.0), eq(0.5), eq(1.0), eq(1.5)]}]})
                .to_string()
                .as_bytes(),
        )
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 16];
    stdout.read_exact(&mut first).unwrap();
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

// ------------------------------------------------------------- demo, info, help

fn hidden_vulkan() -> Command {
    let mut c = cmd(true);
    c.env("VK_DRIVER_FILES", "/nonexistent")
        .env("VK_ICD_FILENAMES", "/nonexistent");
    c
}

#[test]
fn demo_without_a_vulkan_driver_falls_back_to_the_cpu() {
    let dir = tmp();
    // The plain demo, as the README runs it: picture in the current folder.
    let r = run_in(hidden_vulkan(), &["demo"], "", Some(dir.path())).ok();
    assert!(r.stdout.contains("falling back to the CPU"), "{}", r.stdout);
    for k in [
        "backend      cpu",
        "adapter      CPU",
        "samples/s",
        "max angular error",
        "picture      sphspline-demo.svg",
    ] {
        assert!(r.stdout.contains(k), "summary lacks {k:?}:\n{}", r.stdout);
    }
    let svg = std::fs::read_to_string(dir.path().join("sphspline-demo.svg")).unwrap();
    assert!(svg.starts_with("<svg"));
    assert_eq!(svg.matches("Fig. ").count(), 4, "four panels");
    assert!(svg.contains("stroke-dasharray"), "far side dotted");
    // --plot elsewhere; the backend forced by the environment.
    let other = dir.path().join("sub.svg");
    let r = run_in(
        cmd(false),
        &["demo", "--quick", "--plot", s(&other)],
        "",
        None,
    )
    .ok();
    assert!(
        r.stdout.contains("chosen by SPHSPLINE_BACKEND=cpu"),
        "{}",
        r.stdout
    );
    assert!(other.exists());
    let r = run_in(
        cmd(false),
        &["demo", "--quick", "--no-plot"],
        "",
        Some(dir.path()),
    )
    .ok();
    assert!(!r.stdout.contains("picture"));
}

#[test]
fn info_lists_adapters_or_says_there_are_none() {
    let r = run_in(hidden_vulkan(), &["info"], "", None).ok();
    assert!(
        r.stdout.contains("GPU adapters      0 found"),
        "{}",
        r.stdout
    );
    assert!(
        r.stdout.contains("would use         the CPU"),
        "{}",
        r.stdout
    );
    let r = run_in(cmd(true), &["info", "--format", "json"], "", None).ok();
    let v = r.json();
    for a in v["adapters"].as_array().unwrap() {
        assert!(a["shader_f64"] == "yes" || a["shader_f64"] == "no");
        assert!(a["limits"]["max_storage_buffer_binding_size"]
            .as_u64()
            .is_some());
    }
}

#[test]
fn every_subcommand_help_shows_its_input_format_and_an_example() {
    let r = run(&["--help"], "").ok();
    for sub in ["demo", "average", "eval", "interpolate", "validate", "info"] {
        assert!(r.stdout.contains(sub), "top-level help lacks {sub}");
        let h = run(&[sub, "--help"], "").ok();
        assert!(
            h.stdout.contains("Example"),
            "{sub} --help lacks an example:\n{}",
            h.stdout
        );
    }
    for (sub, needle) in [
        ("average", r#"{"points": [[1, 0, 0], [0, 1, 0]]"#),
        ("eval", r#""control_points""#),
        ("interpolate", r#""params""#),
    ] {
        let h = run(&[sub, "--help"], "").ok();
        assert!(
            h.stdout.contains(needle),
            "{sub} --help lacks {needle}:\n{}",
            h.stdout
        );
        assert!(
            h.stdout.contains("Output"),
            "{sub} --help lacks the output format"
        );
    }
}

// ------------------------------------------------------------- GPU

/// Whether the binary finds a GPU adapter; fails the test under CI without one.
fn gpu_available() -> bool {
    let r = run_in(cmd(true), &["info", "--format", "json"], "", None).ok();
    let n = r.json()["adapters"].as_array().map_or(0, |a| a.len());
    if n == 0 {
        sphspline::gpu::skip_gpu_test("`sphspline info` lists none");
    }
    n > 0
}

#[test]
fn gpu_backend_is_used_and_agrees_with_the_cpu() {
    if !gpu_available() {
        return;
    }
    let input = json!({"curves": [
        {"control_points": [[1, 0, 0], [0.6, 0.8, 0.1], [0.1, 0.9, 0.5], [0, 0.5, 1]]},
        {"control_points": [[1, 0, 0, 0], [0.8, 0.6, 0, 0], [0.6, 0.6, 0.5, 0.1]], "degree": 2}
    ], "samples": 33})
    .to_string();
    let g = run_in(cmd(true), &["eval", "-", "--backend", "gpu"], &input, None)
        .ok()
        .json();
    let c = run(&["eval", "-"], &input).ok().json();
    assert_eq!(g["backend"], "gpu");
    for (gc, cc) in g["curves"]
        .as_array()
        .unwrap()
        .iter()
        .zip(c["curves"].as_array().unwrap())
    {
        for (gs, cs) in gc["samples"]
            .as_array()
            .unwrap()
            .iter()
            .zip(cc["samples"].as_array().unwrap())
        {
            assert_eq!(gs["t"], cs["t"]);
            // The documented bound of the f32 engine (README).
            assert_close(&vecf(&gs["point"]), &vecf(&cs["point"]), 1e-6, "GPU vs CPU");
        }
    }
    let a = run_in(
        cmd(true),
        &["average", "-", "--backend", "gpu"],
        r#"{"points": [[1,0,0],[0,1,0]]}"#,
        None,
    )
    .ok()
    .json();
    assert_eq!(a["backend"], "gpu");
    let dir = tmp();
    let path = dir.path().join("curves.json");
    std::fs::write(&path, &input).unwrap();
    let v = run_in(cmd(true), &["validate", s(&path)], "", None).ok();
    assert!(v.stdout.contains("PASS"), "{}", v.stdout);
    // It says how many samples it compared: all 66 here (none left to the
    // CPU).
    assert!(v.stdout.contains("compared            66 "), "{}", v.stdout);
    assert!(v.stdout.contains("cpu_decided         0 "), "{}", v.stdout);
    let v = run_in(
        cmd(true),
        &["validate", s(&path), "--max-error", "1e-15"],
        "",
        None,
    );
    assert_eq!(v.code, 1, "{}", v.stdout);
    assert!(v.stdout.contains("FAIL"), "{}", v.stdout);
    let d = run_in(cmd(true), &["demo", "--quick", "--no-plot"], "", None).ok();
    assert!(d.stdout.contains("backend      gpu"), "{}", d.stdout);
    assert!(d.stdout.contains("GPU against CPU"), "{}", d.stdout);
}

/// Issue 23 item 2: a point set too large for the GPU is averaged on the
/// CPU and the command says so; the answer is the CPU's. One set of 1,100
/// points (above `MAX_GPU_SET_POINTS`) and one of 30, in JSON.
#[test]
fn gpu_says_it_left_large_sets_to_the_cpu() {
    if !gpu_available() {
        return;
    }
    let big: Vec<Value> = (0..1100)
        .map(|i| {
            let a = i as f64 * 1e-3;
            json!([a.cos(), a.sin(), 0.3])
        })
        .collect();
    let small: Vec<Value> = big[..30].to_vec();
    let input = json!({"batch": [{"points": big}, {"points": small}]}).to_string();
    let g = run_in(
        cmd(true),
        &["average", "-", "--backend", "gpu"],
        &input,
        None,
    )
    .ok();
    assert!(
        g.stderr
            .contains("note: 1 of 2 point sets have more than 1024 points")
            && g.stderr.contains("averaged them in f64"),
        "{}",
        g.stderr
    );
    let c = run(&["average", "-"], &input).ok();
    assert!(!c.stderr.contains("note:"), "{}", c.stderr);
    let (g, c) = (g.json(), c.json());
    assert_eq!(g["backend"], "gpu");
    assert_eq!(
        g["averages"][0]["average"], c["averages"][0]["average"],
        "the large set's average is the CPU's"
    );
    let small = run_in(
        cmd(true),
        &["average", "-", "--backend", "gpu"],
        &json!({"points": big[..30]}).to_string(),
        None,
    )
    .ok();
    assert!(!small.stderr.contains("note:"), "{}", small.stderr);
}

/// On lavapipe (Mesa), without `XDG_RUNTIME_DIR`, the engine used to print
/// libwayland's `error: XDG_RUNTIME_DIR is invalid ...` twice per instance
/// (Mesa's device-select layer connects to Wayland when the instance enables
/// `VK_KHR_wayland_surface`; the engine now leaves the window-system
/// extensions out). `demo`, `validate` and `bench` on the GPU print nothing
/// on standard error.
#[test]
fn gpu_runs_print_no_driver_noise() {
    if !gpu_available() {
        return;
    }
    let dir = tmp();
    let path = dir.path().join("curves.json");
    std::fs::write(
        &path,
        json!({"curves": [{"control_points": [[1, 0, 0], [0.6, 0.8, 0.1], [0.1, 0.9, 0.5]]}],
               "samples": 9})
        .to_string(),
    )
    .unwrap();
    let runs: [&[&str]; 3] = [
        &["demo", "--quick", "--no-plot", "--backend", "gpu"],
        &["validate", s(&path)],
        &["bench", "--size", "tiny", "--backend", "gpu"],
    ];
    for args in runs {
        let mut c = cmd(true);
        c.env_remove("XDG_RUNTIME_DIR")
            .env_remove("WAYLAND_DISPLAY")
            .env_remove("DISPLAY");
        let r = run_in(c, args, "", Some(dir.path())).ok();
        assert!(
            r.stderr.trim().is_empty(),
            "sphspline {args:?} printed on standard error:\n{}",
            r.stderr
        );
    }
}

/// `--precision f64`: the GPU's answers within 1e-15 rad of the CPU's, by
/// `validate` and by `eval` against `--backend cpu`.
#[test]
fn gpu_precision_f64_agrees_with_the_cpu_to_1e_15() {
    if !gpu_available() {
        return;
    }
    let input = json!({"curves": [
        {"control_points": [[1, 0, 0], [0.6, 0.8, 0.1], [0.1, 0.9, 0.5], [0, 0.5, 1]]},
        {"control_points": [[1, 0, 0, 0], [0.8, 0.6, 0, 0], [0.6, 0.6, 0.5, 0.1]], "degree": 2}
    ], "samples": 33})
    .to_string();
    let dir = tmp();
    let path = dir.path().join("curves.json");
    std::fs::write(&path, &input).unwrap();
    let v = run_in(
        cmd(true),
        &[
            "validate",
            s(&path),
            "--precision",
            "f64",
            "--max-error",
            "1e-15",
        ],
        "",
        None,
    )
    .ok();
    assert!(v.stdout.contains("PASS"), "{}", v.stdout);
    let g = run_in(
        cmd(true),
        &["eval", "-", "--backend", "gpu", "--precision", "f64"],
        &input,
        None,
    )
    .ok()
    .json();
    let c = run(&["eval", "-"], &input).ok().json();
    assert_eq!(g["backend"], "gpu");
    for (gc, cc) in g["curves"]
        .as_array()
        .unwrap()
        .iter()
        .zip(c["curves"].as_array().unwrap())
    {
        for (gs, cs) in gc["samples"]
            .as_array()
            .unwrap()
            .iter()
            .zip(cc["samples"].as_array().unwrap())
        {
            assert_close(
                &vecf(&gs["point"]),
                &vecf(&cs["point"]),
                1e-15,
                "GPU f64 vs CPU",
            );
        }
    }
}

// ------------------------------------------------------------- bench

/// The CPU workloads of `sphspline bench`, by the start of their names, and
/// how many rows each gives.
const BENCH_CPU_WORKLOADS: [(&str, usize); 4] = [
    ("one average, ", 5),
    ("interpolate ", 4),
    ("curve samples, ", 2),
    ("independent averages, ", 1),
];

#[test]
fn bench_json_rows_on_the_cpu() {
    let r = run_in(
        cmd(true),
        &["bench", "--size", "tiny", "--json", "--backend", "cpu"],
        "",
        None,
    )
    .ok();
    let v = r.json();
    let rows = v.as_array().expect("a JSON list");
    let want: usize = BENCH_CPU_WORKLOADS.iter().map(|(_, n)| n).sum();
    assert_eq!(rows.len(), want, "{}", r.stdout);
    for row in rows {
        for k in ["workload", "backend", "adapter"] {
            assert!(
                row[k].as_str().is_some_and(|s| !s.is_empty()),
                "{k} missing or empty in {row}"
            );
        }
        assert_eq!(row["backend"], "cpu", "{row}");
        assert!(row["adapter"].as_str().unwrap().starts_with("CPU"), "{row}");
        for k in [
            "samples_per_second",
            "microseconds_per_item",
            "median_seconds",
        ] {
            let x = f(&row[k]);
            assert!(x.is_finite() && x > 0.0, "{k} = {x} in {row}");
        }
        assert!(row["items"].as_u64().is_some_and(|n| n > 0), "{row}");
    }
    for (prefix, n) in BENCH_CPU_WORKLOADS {
        let got = rows
            .iter()
            .filter(|row| row["workload"].as_str().unwrap().starts_with(prefix))
            .count();
        assert_eq!(got, n, "rows for {prefix:?}:\n{}", r.stdout);
    }
    // The JSON stays clean; the note on the skipped GPU rows goes to stderr.
    assert!(r.stderr.contains("GPU rows skipped"), "{}", r.stderr);
}

#[test]
fn bench_without_a_vulkan_driver_prints_a_cpu_table_and_skips_the_gpu() {
    let r = run_in(
        hidden_vulkan(),
        &["bench", "--size", "tiny", "--backend", "auto"],
        "",
        None,
    )
    .ok();
    let lines: Vec<&str> = r.stdout.lines().collect();
    let header = lines.first().expect("a header");
    let cols = [
        "workload",
        "backend",
        "adapter",
        "items",
        "samples/s",
        "µs per item",
        "median s",
    ];
    let mut at = 0;
    for c in cols {
        let i = header[at..]
            .find(c)
            .unwrap_or_else(|| panic!("header lacks {c:?} (in order): {header}"));
        at += i + c.len();
    }
    let want: usize = BENCH_CPU_WORKLOADS.iter().map(|(_, n)| n).sum();
    let rows = &lines[1..=want];
    for (prefix, n) in BENCH_CPU_WORKLOADS {
        let got = rows.iter().filter(|l| l.starts_with(prefix)).count();
        assert_eq!(got, n, "lines for {prefix:?}:\n{}", r.stdout);
    }
    // Aligned: every row as wide as the header, the backend column in the
    // same place.
    let backend_at = header.find("backend").unwrap();
    for l in rows {
        assert_eq!(l.chars().count(), header.chars().count(), "{}", r.stdout);
        let (before, after) = l.split_at(l.char_indices().nth(backend_at).unwrap().0);
        assert!(before.ends_with("  "), "{l}");
        assert!(after.starts_with("cpu "), "{l}");
    }
    let rest = &lines[want + 1..];
    assert_eq!(rest.len(), 1, "{}", r.stdout);
    assert!(
        rest[0].starts_with("GPU rows skipped: no GPU adapter"),
        "{}",
        r.stdout
    );
}

#[test]
fn bench_backend_gpu_without_a_driver_is_exit_1() {
    let r = run_in(
        hidden_vulkan(),
        &["bench", "--size", "tiny", "--backend", "gpu"],
        "",
        None,
    );
    assert_eq!(r.code, 1, "stdout:\n{}\nstderr:\n{}", r.stdout, r.stderr);
    assert!(r.stdout.is_empty(), "{}", r.stdout);
    assert!(
        r.stderr
            .contains("error: bench --backend gpu needs a GPU, and there is none"),
        "{}",
        r.stderr
    );
}

#[test]
fn bench_help_explains_the_workloads_and_points_to_cargo_bench() {
    let h = run(&["bench", "--help"], "").ok();
    for k in [
        "one average",
        "interpolate",
        "curve samples",
        "independent averages",
        "BENCHMARKS.md",
        "cargo bench",
        "--size",
        "--json",
        "Example",
    ] {
        assert!(
            h.stdout.contains(k),
            "bench --help lacks {k:?}:\n{}",
            h.stdout
        );
    }
}

#[test]
fn bench_on_the_gpu_gives_gpu_rows() {
    if !gpu_available() {
        return;
    }
    let r = run_in(
        cmd(true),
        &["bench", "--size", "tiny", "--backend", "gpu", "--json"],
        "",
        None,
    )
    .ok();
    let v = r.json();
    let rows = v.as_array().expect("a JSON list");
    let gpu: Vec<&Value> = rows.iter().filter(|row| row["backend"] == "gpu").collect();
    // The batch workloads run on both engines: 2 curve batches, 1 of averages.
    assert_eq!(gpu.len(), 3, "{}", r.stdout);
    for row in gpu {
        assert!(f(&row["samples_per_second"]) > 0.0, "{row}");
        assert!(
            !row["adapter"].as_str().unwrap().starts_with("CPU"),
            "{row}"
        );
    }
    assert!(!r.stderr.contains("GPU rows skipped"), "{}", r.stderr);
}
