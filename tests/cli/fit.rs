//! Integration tests of `sphspline fit`, spawning the built binary: the
//! JSON contract against closed forms computed here (a geodesic at constant
//! speed is fitted exactly at any smoothing; residuals are the angles from
//! the curve's own samples to the data), NPY input against the same data as
//! JSON, `--latlon`, `--plot`, the output fed back to `eval`, and every
//! class of bad input with exit code 2 and a message naming the place.

use serde_json::{json, Value};

use crate::cli_support;
use cli_support::{npy_write, Cli, Run};

/// Runs the binary (CPU backend) with `args`, feeding `stdin`.
fn run(args: &[&str], stdin: &str) -> Run {
    Cli::cpu().run(args, stdin)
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

/// Angle between two vectors, stable near 0 and pi: 2 atan2(|a-b|, |a+b|).
fn angle(a: &[f64], b: &[f64]) -> f64 {
    let (na, nb) = (norm(a), norm(b));
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x / na - y / nb).collect();
    let s: Vec<f64> = a.iter().zip(b).map(|(x, y)| x / na + y / nb).collect();
    2.0 * norm(&d).atan2(norm(&s))
}

/// The point at angle `a` on the equator.
fn eq(a: f64) -> Vec<f64> {
    vec![a.cos(), a.sin(), 0.0]
}

/// Noisy data along a curve that bends: angle `u` along the equator,
/// latitude `0.3 sin(3 u)`, a deterministic "noise" of 0.01 rad.
fn wiggly(n: usize) -> (Vec<f64>, Vec<Vec<f64>>) {
    let t: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
    let y = t
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let u = 1.5 * s;
            let lat = 0.3 * (3.0 * u).sin() + 0.01 * ((i * 7919 % 13) as f64 / 6.0 - 1.0);
            vec![lat.cos() * u.cos(), lat.cos() * u.sin(), lat.sin()]
        })
        .collect();
    (t, y)
}

#[test]
fn fit_json_recovers_a_constant_speed_geodesic_at_any_smoothing() {
    let n = 25;
    let times: Vec<f64> = (0..n).map(|i| 2.0 * i as f64 / (n - 1) as f64).collect();
    let pts: Vec<Vec<f64>> = times.iter().map(|&t| eq(0.2 + 0.7 * t)).collect();
    for smoothing in [json!(0.0), json!(1e-2), json!(100.0), json!("auto")] {
        let input = json!({"curves": [{"points": pts, "times": times, "control_points": 7,
                                       "smoothing": smoothing, "samples": 9}]});
        let out = run(&["fit", "-"], &input.to_string()).ok().json();
        let c = &out["curves"][0];
        assert_eq!(c["degree"], 3);
        assert_eq!(c["control_points"].as_array().unwrap().len(), 7);
        assert_eq!(vecf(&c["knots"]).len(), 11);
        for s in c["samples"].as_array().unwrap() {
            let t = f(&s["t"]);
            let e = angle(&vecf(&s["point"]), &eq(0.2 + 0.7 * t));
            assert!(
                e < 1e-10,
                "smoothing {smoothing}: sample at t = {t} is {e:e} rad off"
            );
        }
        let data = c["data"].as_array().unwrap();
        assert_eq!(data.len(), n);
        for d in data {
            assert!(f(&d["residual"]) < 1e-10);
            assert_eq!(f(&d["weight"]), 1.0);
        }
        let rep = &c["fit"];
        assert!(f(&rep["max_residual"]) < 1e-10);
        assert_eq!(
            rep["smoothing"],
            if smoothing == "auto" { "auto" } else { "fixed" }
        );
        if let Some(l) = smoothing.as_f64() {
            assert_eq!(f(&rep["lambda"]), l);
        }
    }
}

#[test]
fn fit_residuals_are_angles_from_the_curve_to_the_data() {
    let (t, y) = wiggly(40);
    let w: Vec<f64> = (0..40).map(|i| 1.0 + (i % 3) as f64).collect();
    let input = json!({"curves": [{"points": y, "times": t, "weights": w, "control_points": 8,
                                   "smoothing": 1e-4, "sample_params": t}]});
    let run1 = run(&["fit", "-"], &input.to_string()).ok();
    assert!(
        run1.stderr.contains("curve 0: lambda 1.000e-4"),
        "{}",
        run1.stderr
    );
    let out = run1.json();
    let c = &out["curves"][0];
    let samples = c["samples"].as_array().unwrap();
    let data = c["data"].as_array().unwrap();
    let (mut rss, mut wsum, mut max) = (0.0, 0.0, 0.0f64);
    for k in 0..40 {
        assert_eq!(f(&samples[k]["t"]), t[k]);
        let r = angle(&vecf(&samples[k]["point"]), &y[k]);
        assert!((f(&data[k]["residual"]) - r).abs() < 1e-14, "point {k}");
        assert_eq!(f(&data[k]["weight"]), w[k]);
        rss += w[k] * r * r;
        wsum += w[k];
        max = max.max(r);
    }
    let rep = &c["fit"];
    // The fit's weights are normalised to mean 1 (the mean here is 2).
    let normalised = rss / (wsum / 40.0);
    assert!((f(&rep["rss"]) - normalised).abs() < 1e-13 * normalised.max(1.0));
    assert!((f(&rep["rms_residual"]) - (rss / wsum).sqrt()).abs() < 1e-13);
    assert!((f(&rep["max_residual"]) - max).abs() < 1e-14);
    // The objective is rss + lambda R.
    let obj = f(&rep["rss"]) + 1e-4 * f(&rep["roughness"]);
    assert!((f(&rep["objective"]) - obj).abs() < 1e-14 * obj);
    assert!(f(&rep["effective_dof"]) > 4.0 && f(&rep["effective_dof"]) < 16.0);
}

#[test]
fn fit_output_is_resampled_by_eval() {
    let (t, y) = wiggly(30);
    let input = json!({"curves": [{"points": y, "times": t, "control_points": 6, "samples": 5}]});
    let out = run(&["fit", "-"], &input.to_string()).ok();
    let again = run(&["eval", "-", "--samples", "5"], &out.stdout)
        .ok()
        .json();
    let first = out.json();
    for (a, b) in first["curves"][0]["samples"]
        .as_array()
        .unwrap()
        .iter()
        .zip(again["curves"][0]["samples"].as_array().unwrap())
    {
        assert_eq!(f(&a["t"]), f(&b["t"]));
        assert!(angle(&vecf(&a["point"]), &vecf(&b["point"])) < 1e-15);
    }
}

#[test]
fn fit_npy_input_equals_json_input() {
    let dir = tempfile::tempdir().unwrap();
    let (t, y) = wiggly(50);
    let w: Vec<f64> = (0..50)
        .map(|i| if i % 5 == 0 { 0.0 } else { 1.0 })
        .collect();
    let (py, pt, pw) = (
        dir.path().join("y.npy"),
        dir.path().join("t.npy"),
        dir.path().join("w.npy"),
    );
    npy_write(&py, &[50, 3], &y.concat());
    npy_write(&pt, &[50], &t);
    npy_write(&pw, &[50], &w);
    let args = [
        "fit",
        "--points",
        py.to_str().unwrap(),
        "--times",
        pt.to_str().unwrap(),
        "--weights",
        pw.to_str().unwrap(),
        "--control-points",
        "9",
        "--smoothing",
        "auto",
    ];
    let a = run(&args, "").ok().json();
    let input = json!({"curves": [{"points": y, "times": t, "weights": w, "control_points": 9,
                                   "smoothing": "auto"}]});
    let b = run(&["fit", "-"], &input.to_string()).ok().json();
    let (ca, cb) = (&a["curves"][0], &b["curves"][0]);
    assert_eq!(ca["fit"]["lambda"], cb["fit"]["lambda"]);
    for (p, q) in ca["control_points"]
        .as_array()
        .unwrap()
        .iter()
        .zip(cb["control_points"].as_array().unwrap())
    {
        assert_eq!(vecf(p), vecf(q));
    }
    // Zero weights are reported, with the residual of the curve there.
    assert_eq!(f(&ca["data"][5]["weight"]), 0.0);
    assert!(f(&ca["data"][5]["residual"]) > 0.0);
}

#[test]
fn fit_latlon_in_and_out() {
    let lons: Vec<f64> = (0..20).map(|i| 10.0 + 3.0 * i as f64).collect();
    let pts: Vec<Vec<f64>> = lons.iter().map(|&l| vec![0.0, l]).collect();
    let input = json!({"curves": [{"points": pts, "control_points": 5, "smoothing": 1e-3,
                                   "samples": 3}]});
    let out = run(&["fit", "-", "--latlon"], &input.to_string())
        .ok()
        .json();
    let c = &out["curves"][0];
    // A constant-speed geodesic (the equator) by chord length: exact.
    let s = c["samples"].as_array().unwrap();
    for (k, want) in [(0, 10.0), (1, 38.5), (2, 67.0)] {
        let p = vecf(&s[k]["point"]);
        assert!(
            p[0].abs() < 1e-9 && (p[1] - want).abs() < 1e-9,
            "sample {k}: {p:?}"
        );
    }
    assert_eq!(vecf(&c["data"][3]["point"]), vec![0.0, 19.0]);
}

#[test]
fn fit_plot_draws_an_svg() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("fit.svg");
    let (t, y) = wiggly(30);
    let input = json!({"curves": [{"points": y, "times": t, "control_points": 6}]});
    let r = run(
        &["fit", "-", "--plot", svg.to_str().unwrap()],
        &input.to_string(),
    )
    .ok();
    assert!(r.stderr.contains("wrote picture"), "{}", r.stderr);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        text.starts_with("<svg") || text.contains("<svg"),
        "not an SVG"
    );
    // The data are drawn: one mark per point at least.
    assert!(
        text.matches("<circle").count() >= 30,
        "{} circles",
        text.matches("<circle").count()
    );
}

#[test]
fn fit_bad_input_exits_2_naming_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let outfile = dir.path().join("out.json");
    let o = outfile.to_str().unwrap();
    let bad = |input: Value, needle: &str| {
        let r = run(&["fit", "-", "-o", o], &input.to_string());
        assert_eq!(r.code, 2, "{input}: exit {}; stderr {}", r.code, r.stderr);
        assert!(
            r.stderr.contains(needle),
            "{input}: stderr {:?} lacks {needle:?}",
            r.stderr
        );
        assert!(!outfile.exists(), "an output was written for bad input");
    };
    let (t, y) = wiggly(12);
    bad(
        json!({"curves": [{"points": y, "times": t, "control_points": 20, "smoothing": 0}]}),
        "curve 0: the fit needs data of positive weight at 20 distinct times",
    );
    let mut tb = t.clone();
    tb[4] = -1.0;
    bad(
        json!({"curves": [{"points": y, "times": tb}]}),
        "curve 0: time 4 (-1) is less than time 3",
    );
    bad(
        json!({"curves": [{"points": y, "weights": vec![0.0; 12]}]}),
        "curve 0: the weights sum to zero",
    );
    let mut wb = vec![1.0; 12];
    wb[7] = -2.0;
    bad(
        json!({"curves": [{"points": y, "weights": wb}]}),
        "weight 7",
    );
    let ring: Vec<Vec<f64>> = (0..12)
        .map(|i| eq(i as f64 * std::f64::consts::TAU / 12.0))
        .collect();
    bad(json!({"curves": [{"points": ring}]}), "open hemisphere");
    bad(
        json!({"curves": [{"points": y, "closed": true}]}),
        "issue #11",
    );
    bad(
        json!({"curves": [{"points": y, "smoothing": -1}]}),
        "\"smoothing\"",
    );
    bad(
        json!({"curves": [{"points": y, "smoothing": "often"}]}),
        "\"smoothing\"",
    );
    bad(
        json!({"curves": [{"points": y, "times": &t[1..]}]}),
        "12 points but 11 times",
    );
    bad(
        json!({"curves": [{"points": y, "knots": [0, 0, 0, 0, 0.5, 0.9, 0.9, 0.9, 0.9], "times": t}]}),
        "data point 10 (t = 0.9090909090909091)",
    );
    bad(
        json!({"curves": [{"points": y, "controlpoints": 5}]}),
        "unknown field \"controlpoints\"",
    );
    bad(
        json!({"curves": [{"points": y, "control_points": 5, "knots": [0, 1]}]}),
        "not both",
    );
    // Flags and NPY shapes.
    let r = run(&["fit", "-", "--smoothing", "-3"], "{}");
    assert_eq!(r.code, 2);
    let (py, pt) = (dir.path().join("y.npy"), dir.path().join("t.npy"));
    npy_write(&py, &[12, 3], &y.concat());
    npy_write(&pt, &[11], &t[1..]);
    let r = run(
        &[
            "fit",
            "--points",
            py.to_str().unwrap(),
            "--times",
            pt.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("t.npy") && r.stderr.contains("[12]"),
        "{}",
        r.stderr
    );
}

/// `fit --keep-going` (issue 24): a curve whose fit fails (its times
/// decrease) among good ones. Every good curve
/// is exactly what a run on the good curves alone gives, the failed one is
/// marked (JSON `"error"`; NPY zero rows and a status file), its failure has
/// its own line on standard error and the exit status is 1.
#[test]
fn fit_keep_going_marks_the_failed_curve_and_writes_the_others() {
    let (t, y) = wiggly(20);
    let good = json!({"points": y, "times": t, "control_points": 6, "smoothing": 1e-4});
    let mut back = t.clone();
    back.swap(3, 4);
    let bad = json!({"points": y, "times": back, "control_points": 6, "smoothing": 1e-4});
    let doc = |curves: Vec<&Value>| json!({"curves": curves, "samples": 5}).to_string();
    let all = doc(vec![&good, &bad, &good]);
    let alone = run(&["fit", "-"], &doc(vec![&good, &good])).ok().json();
    // Was: "unexpected argument '--keep-going'".
    let r = run(&["fit", "-", "--keep-going"], &all);
    assert_eq!(r.code, 1, "{}", r.stderr);
    let v = r.json();
    let curves = v["curves"].as_array().unwrap();
    assert_eq!(curves.len(), 3);
    assert_eq!(curves[0], alone["curves"][0]);
    assert_eq!(curves[2], alone["curves"][1]);
    let e = &curves[1]["error"];
    assert_eq!(e["kind"], "input", "{e}");
    let message = e["message"].as_str().unwrap();
    assert!(
        message.starts_with("<stdin>: curve 1: time 4 ") && message.contains("non-decreasing"),
        "{message}"
    );
    assert!(curves[1].get("samples").is_none());
    // One line for the failure, the summaries of the others, the count.
    assert!(
        r.stderr.contains(&format!("error: {message}\n")),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("curve 0: lambda") && r.stderr.contains("curve 2: lambda"));
    assert!(!r.stderr.contains("curve 1: lambda"), "{}", r.stderr);
    assert!(r.stderr.contains("1 of 3 curves failed"), "{}", r.stderr);
    // Without the flag: the failure, nothing written.
    let r = run(&["fit", "-"], &all);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stdout.is_empty());
    assert!(r.stderr.contains(message), "{}", r.stderr);
    // NPY: zero rows for the failed curve, a status file beside.
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let r = Cli::cpu()
        .dir(dir)
        .run(&["fit", "-", "--keep-going", "-o", "S.npy"], &all);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert_eq!(
        cli_support::status_codes(&dir.join("S.status.npy")),
        [0, 2, 0]
    );
    let (shape, rows) = cli_support::npy_read(&dir.join("S.npy"));
    assert_eq!(shape, [15, 3]);
    let (_, params) = cli_support::npy_read(&dir.join("S.params.npy"));
    for k in 0..15 {
        let row = &rows[3 * k..3 * k + 3];
        let curve = k / 5;
        if curve == 1 {
            assert_eq!(row, [0.0; 3], "row {k}");
            assert_eq!(params[2 * k..2 * k + 2], [0.0; 2], "row {k}");
        } else {
            assert_eq!(params[2 * k + 1], curve as f64, "row {k}");
            let want = vecf(&alone["curves"][curve / 2]["samples"][k % 5]["point"]);
            assert_eq!(row, &want[..], "row {k}");
        }
    }
}

/// Automatic smoothing where every value of the GCV grid fails to converge
/// (three points, the default eight control points, a cap of 20
/// iterations): the error is the last failure itself, with its true count
/// of iterations and residual. Was: "... could be solved (the last, ...):
/// no convergence after 0 iterations (residual inf)", an error made up
/// from the successful solves, of which there were none. (The input is a
/// fuzz corpus seed, `nofit_unnormalised_points_in_20_iterations.json`.)
#[test]
fn gcv_that_solves_no_grid_value_reports_the_last_failure_as_it_was() {
    let input = r#"{"curves": [{"points": [[0.0, 0.0, 0.05], [0.9553, 0.295, -1.35], [312.0272, 0.9738, 5.10]]}]}"#;
    let r = run(&["fit", "-", "--max-iterations", "20"], input);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(
        r.stderr.contains(
            "curve 0, fit: no smoothing weight on the GCV grid could be solved; the last tried, \
             fit at smoothing "
        ),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr
            .contains(": no convergence after 20 iterations (residual "),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("after 0 iterations"), "{}", r.stderr);
    assert!(!r.stderr.contains("residual inf"), "{}", r.stderr);
    // With the default cap the same data fit.
    let r = run(&["fit", "-"], input);
    assert_eq!(r.code, 0, "{}", r.stderr);
}
