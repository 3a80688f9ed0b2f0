//! The command line's closed curves, derivatives and infeasible
//! interpolation (issue 11): the binary spawned on the CPU backend, its
//! outputs checked against the library.

use rand::Rng;
use serde_json::Value;
use sphspline::random::{points_around, rng, unit};
use sphspline::{interpolate, Error, InterpolationParams, Parametrization, Refine, SphereBSpline};

use crate::cli_support;
use cli_support::{Cli, Run};

/// Runs the binary (CPU backend) with `args`, feeding `stdin`.
fn run(args: &[&str], stdin: &str) -> Run {
    Cli::cpu().run(args, stdin)
}

fn json(r: &Run) -> Value {
    assert_eq!(r.code, 0, "stderr: {}", r.stderr);
    serde_json::from_str(&r.stdout).unwrap()
}

fn vecf(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

const LOOP: &str = r#"{"curves": [{"control_points": [[1,0,0],[0.6,0.8,0],[0,1,0.2],[0.3,0.5,0.8],[0.7,0.1,0.7]], "closed": true}]}"#;

#[test]
fn eval_closed_json_is_the_librarys_closed_curve_and_reads_back() {
    let out = json(&run(&["eval", "-", "--samples", "9"], LOOP));
    let c = &out["curves"][0];
    assert_eq!(c["closed"], Value::Bool(true));
    assert_eq!(c["knots"].as_array().unwrap().len(), 6);
    let cps: Vec<Vec<f64>> = c["control_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(vecf)
        .collect();
    assert_eq!(cps.len(), 5);
    let lib = SphereBSpline::closed(&cps, 3, None).unwrap();
    let samples = c["samples"].as_array().unwrap();
    for s in samples {
        let t = s["t"].as_f64().unwrap();
        assert!(
            dist(&vecf(&s["point"]), &lib.eval(t).unwrap()) < 1e-14,
            "t={t}"
        );
    }
    // The loop closes.
    assert!(dist(&vecf(&samples[0]["point"]), &vecf(&samples[8]["point"])) < 1e-14);
    // The output is valid input, and gives the same samples.
    let again = json(&run(&["eval", "-", "--samples", "9"], &out.to_string()));
    // (Control points written are normalised again on reading: the last bit may move.)
    let close = |a: &Value, b: &Value| {
        let (a, b) = (a.as_array().unwrap(), b.as_array().unwrap());
        a.len() == b.len()
            && a.iter().zip(b).all(|(x, y)| {
                x["t"] == y["t"] && dist(&vecf(&x["point"]), &vecf(&y["point"])) < 1e-15
            })
    };
    assert!(close(&again["curves"][0]["samples"], &c["samples"]));
    // --closed for curves that do not say.
    let open_text = LOOP.replace(r#", "closed": true"#, "");
    let flagged = json(&run(
        &["eval", "-", "--samples", "9", "--closed"],
        &open_text,
    ));
    assert_eq!(flagged["curves"][0]["samples"], c["samples"]);
    let open = json(&run(&["eval", "-", "--samples", "9"], &open_text));
    assert!(open["curves"][0].get("closed").is_none());
    assert_ne!(open["curves"][0]["samples"], c["samples"]);
}

#[test]
fn interpolate_closed_passes_through_its_points_and_loops() {
    let text = r#"{"curves": [{"points": [[1,0,0],[0.6,0.8,0],[0,1,0.2],[0.3,0.5,0.8],[0.7,0.1,0.7]], "closed": true}]}"#;
    let out = json(&run(&["interpolate", "-", "--samples", "5"], text));
    let c = &out["curves"][0];
    assert_eq!(c["closed"], Value::Bool(true));
    for ip in c["interpolated"].as_array().unwrap() {
        let t = ip["t"].as_f64().unwrap();
        let want = vecf(&ip["point"]);
        let lib = SphereBSpline::closed(
            &c["control_points"]
                .as_array()
                .unwrap()
                .iter()
                .map(vecf)
                .collect::<Vec<_>>(),
            3,
            Some(vecf(&c["knots"])),
        )
        .unwrap();
        assert!(dist(&lib.eval(t).unwrap(), &want) < 1e-13);
    }
    // Keyframe times of a loop number n + 1.
    let timed = r#"{"curves": [{"points": [[1,0,0],[0.6,0.8,0],[0,1,0.2]], "params": [0, 1, 2, 3], "closed": true}]}"#;
    let out = json(&run(&["interpolate", "-", "--samples", "3"], timed));
    // Degree 2 (lowered for 3 points): knots half-way between the times,
    // one period of 3.
    let knots = vecf(&out["curves"][0]["knots"]);
    assert_eq!(out["curves"][0]["degree"], 2);
    assert_eq!(knots, vec![-0.5, 0.5, 1.5, 2.5]);
    let short = r#"{"curves": [{"points": [[1,0,0],[0.6,0.8,0],[0,1,0.2]], "params": [0, 1, 2], "closed": true}]}"#;
    let r = run(&["interpolate", "-"], short);
    assert_eq!(r.code, 2, "{}", r.stderr);
    // The message says what a loop takes (issue 24: it said "the lengths
    // must match", which 3 points and 3 times do).
    assert!(
        r.stderr.contains(
            "3 points but 3 times: a closed curve through 3 points takes 4 times (the last closes the loop)"
        ),
        "{}",
        r.stderr
    );
}

#[test]
fn eval_derivatives_are_the_librarys_in_every_format() {
    let text = r#"{"curves": [{"control_points": [[1,0,0],[0.6,0.8,0],[0,1,0.2],[0.3,0.5,0.8],[0.7,0.1,0.7]]}]}"#;
    let lib = SphereBSpline::new(
        &[
            [1.0, 0.0, 0.0],
            [0.6, 0.8, 0.0],
            [0.0, 1.0, 0.2],
            [0.3, 0.5, 0.8],
            [0.7, 0.1, 0.7],
        ],
        3,
        None,
    )
    .unwrap();
    let out = json(&run(
        &["eval", "-", "--samples", "7", "--derivatives", "0,1,2"],
        text,
    ));
    for s in out["curves"][0]["samples"].as_array().unwrap() {
        let t = s["t"].as_f64().unwrap();
        let d = lib.derivatives(t).unwrap();
        assert_eq!(vecf(&s["velocity"]), d.velocity);
        assert_eq!(vecf(&s["acceleration"]), d.acceleration);
    }
    // Without the flag: no extra fields (unchanged output).
    let plain = json(&run(&["eval", "-", "--samples", "7"], text));
    assert!(plain["curves"][0]["samples"][0].get("velocity").is_none());
    let only_v = json(&run(
        &["eval", "-", "--samples", "7", "--derivatives", "1"],
        text,
    ));
    assert!(only_v["curves"][0]["samples"][0]
        .get("acceleration")
        .is_none());
    assert!(only_v["curves"][0]["samples"][0].get("velocity").is_some());

    let csv = run(
        &[
            "eval",
            "-",
            "--samples",
            "7",
            "--derivatives",
            "0,1,2",
            "--format",
            "csv",
        ],
        text,
    );
    assert_eq!(csv.code, 0, "{}", csv.stderr);
    let mut lines = csv.stdout.lines();
    assert_eq!(lines.next(), Some("curve,t,x,y,z,v_x,v_y,v_z,a_x,a_y,a_z"));
    for l in lines {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        let d = lib.derivatives(v[1]).unwrap();
        assert!(
            dist(&v[5..8], &d.velocity)
                < 1e-12 * (1.0 + v[5..8].iter().map(|x| x.abs()).sum::<f64>())
        );
        assert!(
            dist(&v[8..11], &d.acceleration)
                < 1e-11 * (1.0 + v[8..11].iter().map(|x| x.abs()).sum::<f64>())
        );
    }

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("S.npy");
    let r = run(
        &[
            "eval",
            "-",
            "--samples",
            "7",
            "--derivatives",
            "0,1,2",
            "--output",
            path.to_str().unwrap(),
        ],
        text,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let bytes = std::fs::read(&path).unwrap();
    let npy = npyz::NpyFile::new(&bytes[..]).unwrap();
    assert_eq!(npy.shape(), &[7, 9]);
    let data: Vec<f64> = npy.into_vec().unwrap();
    for (k, t) in lib.even_params(7).into_iter().enumerate() {
        let d = lib.derivatives(t).unwrap();
        assert!(
            dist(&data[k * 9 + 3..k * 9 + 6], &d.velocity)
                < 1e-12 * (1.0 + d.velocity.iter().map(|x| x.abs()).sum::<f64>())
        );
        assert!(
            dist(&data[k * 9 + 6..k * 9 + 9], &d.acceleration)
                < 1e-11 * (1.0 + d.acceleration.iter().map(|x| x.abs()).sum::<f64>())
        );
    }

    let r = run(
        &["eval", "-", "--derivatives", "1", "--latlon"],
        r#"{"curves": [{"control_points": [[0,0],[10,20],[0,40]]}]}"#,
    );
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("--latlon"), "{}", r.stderr);
    let r = run(&["eval", "-", "--derivatives", "3"], text);
    assert_eq!(r.code, 2);
}

/// The issue's rough loops (as in tests/numerics/interpolate_infeasible.rs).
fn rough_loop(r: &mut impl Rng) -> Vec<Vec<f64>> {
    let c = unit(r, 4);
    let mut pts: Vec<(f64, Vec<f64>)> = points_around(r, &c, 12, 60f64.to_radians())
        .into_iter()
        .map(|p| {
            let d: f64 = p.iter().zip(&c).map(|(a, b)| a * b).sum();
            let tang: Vec<f64> = p.iter().zip(&c).map(|(a, b)| a - d * b).collect();
            (tang[0].atan2(tang[1]), p)
        })
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts.into_iter().map(|x| x.1).collect()
}

fn curve_json(pts: &[Vec<f64>]) -> String {
    serde_json::json!({"curves": [{"points": pts}]}).to_string()
}

#[test]
fn interpolate_infeasible_exits_2_and_unconverged_exits_1() {
    let mut r = rng(5);
    let opts = InterpolationParams {
        parametrization: Parametrization::Uniform,
        max_iterations: 2000,
        refine: Refine::Never,
        ..Default::default()
    };
    let (mut bad, mut good) = (None, None);
    while bad.is_none() || good.is_none() {
        let pts = rough_loop(&mut r);
        match interpolate(&pts, None, &opts) {
            Err(e) if matches!(e.root(), Error::Infeasible { .. }) => bad = bad.or(Some(pts)),
            Ok(_) => good = good.or(Some(pts)),
            _ => {}
        }
    }
    let args = [
        "interpolate",
        "-",
        "--parametrization",
        "uniform",
        "--max-iterations",
        "2000",
        "--refine",
        "never",
    ];
    // Refinement (the default) answers it, and says so.
    let r = run(&args[..6], &curve_json(bad.as_ref().unwrap()));
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(
        r.stdout.contains("\"construction\": \"refined\""),
        "{}",
        r.stdout
    );
    let r = run(&args, &curve_json(bad.as_ref().unwrap()));
    assert_eq!(r.code, 2, "{}", r.stderr);
    for w in [
        "curve 0",
        "interpolation point",
        "no interpolating curve of degree 3",
        "centripetal",
        "lower degree",
        "sphspline fit",
        "allow refinement",
    ] {
        assert!(r.stderr.contains(w), "missing {w:?}: {}", r.stderr);
    }
    assert!(r.stdout.is_empty());
    // Its advice works: degree 1 goes through.
    let mut lower = args.to_vec();
    lower.extend(["--degree", "1"]);
    assert_eq!(run(&lower, &curve_json(bad.as_ref().unwrap())).code, 0);
    // A feasible input stopped by the cap: "no convergence", exit 1.
    let r = run(
        &[
            "interpolate",
            "-",
            "--parametrization",
            "uniform",
            "--max-iterations",
            "1",
        ],
        &curve_json(good.as_ref().unwrap()),
    );
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stderr.contains("no convergence"), "{}", r.stderr);
    assert!(!r.stderr.contains("no interpolating curve"), "{}", r.stderr);
}

/// Keys for the extrapolation tests: four points at times 0..=3, sampled
/// before, at and after the ends.
const EXTRA: &str = r#"{"curves": [{"points": [[1,0,0],[0.9,0.4,0.1],[0.7,0.7,0.2],[0.3,0.9,0.3]], "params": [0,1,2,3], "sample_params": [-1, -1e-8, 0, 3, 3.5, 5]}]}"#;

/// The library's curve through [`EXTRA`]'s keys, extrapolating.
fn extra_curve() -> SphereBSpline {
    let pts = [
        [1.0, 0.0, 0.0],
        [0.9, 0.4, 0.1],
        [0.7, 0.7, 0.2],
        [0.3, 0.9, 0.3],
    ];
    sphspline::interpolate(
        &pts,
        Some(&[0.0, 1.0, 2.0, 3.0]),
        &InterpolationParams::default(),
    )
    .unwrap()
    .curve
    .with_extrapolation(true)
}

/// `--extrapolate` (and `"extrapolate": true` per curve) continue the
/// curve outside its domain as the library does; without them those
/// samples are refused; the output says so and reads back into `eval`.
#[test]
fn extrapolate_flag_and_field_continue_the_curve_as_the_library() {
    let r = run(&["interpolate", "-"], EXTRA);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr
            .contains("sample 0: t = -1 lies outside the curve's domain [0, 3]"),
        "{}",
        r.stderr
    );
    let lib = extra_curve();
    let field = EXTRA.replace("\"params\"", "\"extrapolate\": true, \"params\"");
    for (args, input) in [
        (
            vec!["interpolate", "-", "--extrapolate", "--derivatives", "1"],
            EXTRA,
        ),
        (
            vec!["interpolate", "-", "--derivatives", "1"],
            field.as_str(),
        ),
    ] {
        let r = run(&args, input);
        let out = json(&r);
        let c = &out["curves"][0];
        assert_eq!(c["extrapolate"], Value::Bool(true), "{args:?}");
        let samples = c["samples"].as_array().unwrap();
        assert_eq!(samples.len(), 6);
        for s in samples {
            let t = s["t"].as_f64().unwrap();
            let d = lib.derivatives(t).unwrap();
            assert!(
                dist(&vecf(&s["point"]), &d.point) <= 1e-15,
                "{args:?} t={t}"
            );
            assert!(
                dist(&vecf(&s["velocity"]), &d.velocity) <= 1e-15,
                "{args:?} t={t}"
            );
        }
        // Read back: `eval` of the output curve, sampled outside, gives
        // the same samples (its "extrapolate" travels with it).
        let mut back = c.clone();
        back["sample_params"] = serde_json::json!([-1.0, 5.0]);
        let doc = serde_json::json!({ "curves": [back] }).to_string();
        let again = json(&run(&["eval", "-"], &doc));
        let s2 = again["curves"][0]["samples"].as_array().unwrap();
        assert_eq!(again["curves"][0]["extrapolate"], Value::Bool(true));
        assert_eq!(s2[0]["point"], samples[0]["point"]);
        assert_eq!(s2[1]["point"], samples[5]["point"]);
    }
    // The curve's own field wins over the flag.
    let off = EXTRA.replace("\"params\"", "\"extrapolate\": false, \"params\"");
    assert_eq!(run(&["interpolate", "-", "--extrapolate"], &off).code, 2);
    let bad = EXTRA.replace("\"params\"", "\"extrapolate\": 1, \"params\"");
    let r = run(&["interpolate", "-"], &bad);
    assert_eq!(r.code, 2);
    assert!(
        r.stderr.contains("\"extrapolate\" must be true or false"),
        "{}",
        r.stderr
    );
}

/// Far outside, where the continued weights have no average, the sample
/// is refused (exit 2) with the reason; never a NaN.
#[test]
fn extrapolating_too_far_is_refused_with_the_reason() {
    let far = EXTRA.replace("[-1, -1e-8, 0, 3, 3.5, 5]", "[1, 40]");
    let r = run(&["interpolate", "-", "--extrapolate"], &far);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("curve 0, sample 1 (t = 40)") && r.stderr.contains("too far outside"),
        "{}",
        r.stderr
    );
    assert!(matches!(
        extra_curve().eval(40.0).unwrap_err().root(),
        Error::NoExtrapolation { .. }
    ));
}

/// A parameter within a few units of rounding of an end is that end,
/// never refused (the library's rule), without `--extrapolate`.
#[test]
fn parameters_a_rounding_outside_the_ends_are_the_ends() {
    let hi = 3.0 + 2.0 * f64::EPSILON * 3.0;
    let input = EXTRA.replace("[-1, -1e-8, 0, 3, 3.5, 5]", &format!("[{hi:e}, 3]"));
    let out = json(&run(&["interpolate", "-"], &input));
    let s = out["curves"][0]["samples"].as_array().unwrap();
    assert!(dist(&vecf(&s[0]["point"]), &vecf(&s[1]["point"])) <= 1e-15);
}
