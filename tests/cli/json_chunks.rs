//! JSON inputs read chunk by chunk (issues 14 and 24): `eval` and
//! `interpolate` of a JSON input of more curves than a chunk holds
//! (`SPHSPLINE_CHUNK_CURVES`, a test knob), and `average` of a batch of more
//! sets than a chunk holds (`SPHSPLINE_CHUNK_SETS`), give the same bytes as
//! the whole input in one chunk, in every output format, with
//! `--keep-going`, and with the errors of the whole run (an input error in a
//! late curve or set is found before any is computed; one that fails in a
//! later chunk leaves no output behind).
//!
//! Byte equality is the right test when every curve asks for evenly spaced
//! samples: both runs build every curve with the same library calls on the
//! same `f64` values and the engine sweeps each curve from the same warm
//! starts, so any difference is a bug in the chunking, not rounding. When
//! some curves ask for explicit parameters, a batch that holds one of them
//! holds explicit parameters for every curve (the batch keeps curve order),
//! and an evenly sampled curve is then warm-started from its last sample
//! instead of a cubic extrapolation: the same answers to the solver's
//! tolerance, not to the bit. Those inputs are compared number by number
//! (1e-15 rad, the `f64` solver's reach) with everything else equal.

use std::path::Path;

use rand::Rng;
use sphspline::random::{path_around, rng};

use crate::cli_support;
use cli_support::{files, status_codes, Cli, Run};

/// The bytes of the files `names` in `dir`.
fn contents(dir: &Path, names: &[&str]) -> Vec<Vec<u8>> {
    names
        .iter()
        .map(|n| std::fs::read(dir.join(n)).unwrap_or_else(|e| panic!("{n}: {e}")))
        .collect()
}

fn run(dir: &Path, args: &[&str], stdin: &str, chunk: Option<usize>) -> Run {
    Cli::cpu().dir(dir).chunk_curves(chunk).run(args, stdin)
}

fn point(p: &[f64]) -> String {
    let xs: Vec<String> = p.iter().map(|x| format!("{x:?}")).collect();
    format!("[{}]", xs.join(", "))
}

fn points(pts: &[Vec<f64>]) -> String {
    let xs: Vec<String> = pts.iter().map(|p| point(p)).collect();
    format!("[{}]", xs.join(", "))
}

/// `m` curves of their own sizes, degrees and samples (counts, or with
/// `explicit` for some of them parameters; some closed), on `S^dim` where
/// `dims` says; `field` is "control_points" (eval) or "points"
/// (interpolate).
fn curves_json(
    m: usize,
    dims: &dyn Fn(usize) -> usize,
    field: &str,
    explicit: bool,
    seed: u64,
) -> String {
    let mut r = rng(seed);
    let curves: Vec<String> = (0..m)
        .map(|i| {
            let n = 4 + i % 5;
            let pts = path_around(&mut r, dims(i), n, 0.6);
            let mut c = format!("{{\"{field}\": {}", points(&pts));
            c.push_str(&format!(", \"degree\": {}", 1 + i % 3));
            match i % 4 {
                0 => c.push_str(&format!(", \"samples\": {}", 2 + i % 7)),
                1 if explicit => {
                    let ts: Vec<String> = (0..3)
                        .map(|_| format!("{:?}", r.random_range(0.0..1.0)))
                        .collect();
                    c.push_str(&format!(", \"sample_params\": [{}]", ts.join(", ")));
                }
                2 if field == "points" => c.push_str(", \"closed\": true"),
                _ => {}
            }
            c.push('}');
            c
        })
        .collect();
    format!("{{\"curves\": [{}], \"samples\": 5}}", curves.join(",\n"))
}

/// Every output file in `dir` and its bytes.
fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = files(dir)
        .into_iter()
        .filter(|f| f.starts_with("S."))
        .map(|f| {
            let b = std::fs::read(dir.join(&f)).unwrap();
            (f, b)
        })
        .collect();
    out.sort();
    out
}

/// Whether two JSON documents are the same but for numbers that differ by
/// at most `tol`.
fn close(a: &serde_json::Value, b: &serde_json::Value, tol: f64) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => (x.as_f64().unwrap() - y.as_f64().unwrap()).abs() <= tol,
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| close(x, y, tol))
        }
        (V::Object(x), V::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .zip(y)
                    .all(|((kx, x), (ky, y))| kx == ky && close(x, y, tol))
        }
        _ => a == b,
    }
}

/// `args` with each output (and standard output), whole and in chunks of
/// each size in `chunks`: the same exit code, standard error and bytes.
fn same_in_chunks(dir: &Path, args: &[&str], json: &str, chunks: &[usize], outs: &[&str]) {
    for out in outs.iter().map(|o| Some(*o)).chain([None]) {
        let mut a: Vec<&str> = args.to_vec();
        if let Some(o) = out {
            a.extend(["-o", o]);
        }
        for f in files(dir).into_iter().filter(|f| f.starts_with("S.")) {
            std::fs::remove_file(dir.join(f)).unwrap();
        }
        let whole = run(dir, &a, json, None);
        let want = outputs(dir);
        assert!(
            whole.code == 0 || whole.code == 1,
            "{a:?}: exit {}: {}",
            whole.code,
            whole.stderr
        );
        for &k in chunks {
            for f in files(dir).into_iter().filter(|f| f.starts_with("S.")) {
                std::fs::remove_file(dir.join(f)).unwrap();
            }
            let r = run(dir, &a, json, Some(k));
            assert_eq!(r.code, whole.code, "{a:?}, chunks of {k}: {}", r.stderr);
            assert_eq!(r.stderr, whole.stderr, "{a:?}, chunks of {k}");
            assert!(
                r.raw == whole.raw,
                "{a:?}, chunks of {k}: standard output differs"
            );
            let got = outputs(dir);
            assert_eq!(
                got.iter().map(|f| &f.0).collect::<Vec<_>>(),
                want.iter().map(|f| &f.0).collect::<Vec<_>>(),
                "{a:?}, chunks of {k}"
            );
            for ((f, g), (_, w)) in got.iter().zip(&want) {
                assert!(
                    g == w,
                    "{a:?}, chunks of {k}: {f} differs ({} vs {} bytes)",
                    g.len(),
                    w.len()
                );
            }
        }
    }
}

/// `args` on standard output, whole and in chunks of each size in
/// `chunks`: the same exit code and standard error, and the same JSON to
/// `tol` in every number.
fn close_in_chunks(dir: &Path, args: &[&str], json: &str, chunks: &[usize], tol: f64) {
    let whole = run(dir, args, json, None);
    assert_eq!(whole.code, 0, "{args:?}: {}", whole.stderr);
    for &k in chunks {
        let r = run(dir, args, json, Some(k));
        assert_eq!(r.code, 0, "{args:?}, chunks of {k}: {}", r.stderr);
        assert_eq!(r.stderr, whole.stderr, "{args:?}, chunks of {k}");
        assert!(
            close(&r.json(), &whole.json(), tol),
            "{args:?}, chunks of {k}: output differs"
        );
    }
}

#[test]
fn eval_json_in_chunks_is_the_whole_input_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let json = curves_json(13, &|_| 3, "control_points", false, 61);
    same_in_chunks(
        d.path(),
        &["eval", "-"],
        &json,
        &[1, 4, 5],
        &["S.json", "S.csv", "S.npy"],
    );
    let args = ["eval", "-", "--derivatives", "0,1,2"];
    same_in_chunks(d.path(), &args, &json, &[3], &["S.csv", "S.npy"]);
    // Curves on S^2, S^3 and S^4 side by side (JSON output only).
    let json = curves_json(11, &|i| 3 + i % 3, "control_points", false, 62);
    same_in_chunks(d.path(), &["eval", "-"], &json, &[2, 4], &["S.json"]);
    // Some curves at explicit parameters.
    let json = curves_json(13, &|i| 3 + i % 3, "control_points", true, 67);
    close_in_chunks(d.path(), &["eval", "-"], &json, &[1, 4, 5], 1e-15);
}

#[test]
fn interpolate_json_in_chunks_is_the_whole_input_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let json = curves_json(10, &|_| 3, "points", false, 63);
    same_in_chunks(
        d.path(),
        &["interpolate", "-"],
        &json,
        &[1, 3, 4],
        &["S.json", "S.csv", "S.npy"],
    );
    let json = curves_json(9, &|i| 3 + i % 2, "points", false, 64);
    same_in_chunks(d.path(), &["interpolate", "-"], &json, &[2], &["S.json"]);
    let json = curves_json(9, &|i| 3 + i % 2, "points", true, 68);
    close_in_chunks(d.path(), &["interpolate", "-"], &json, &[1, 2, 4], 1e-15);
}

/// Curves that fail (a zero control point, a parameter outside the
/// domain) in several chunks: `--keep-going` marks the same curves with
/// the same messages and writes the same bytes in chunks as whole.
#[test]
fn keep_going_in_chunks_marks_the_same_curves() {
    let d = tempfile::tempdir().unwrap();
    let json = curves_json(14, &|_| 3, "control_points", false, 65).replacen(
        "{\"control_points\": [[",
        "{\"control_points\": [[0.0, 0.0, 0.0], [",
        1,
    );
    let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["curves"][6]["sample_params"] = serde_json::json!([0.5, 2.0]);
    v["curves"][11]["control_points"][1] = serde_json::json!([0.0, 0.0, 0.0]);
    let json = v.to_string();
    let args = ["eval", "-", "--keep-going"];
    same_in_chunks(
        d.path(),
        &args,
        &json,
        &[1, 4, 6],
        &["S.json", "S.csv", "S.npy"],
    );
    let r = run(
        d.path(),
        &["eval", "-", "--keep-going", "-o", "S.npy"],
        &json,
        Some(4),
    );
    assert_eq!(r.code, 1, "{}", r.stderr);
    let codes = status_codes(&d.path().join("S.status.npy"));
    let failed: Vec<usize> = (0..codes.len()).filter(|&i| codes[i] != 0).collect();
    assert_eq!(failed, [0, 6, 11], "{}", r.stderr);
}

/// An input error in the last curve is reported (and nothing built or
/// written) whatever the chunks; a curve that fails to build in a later
/// chunk is the whole run's error, and no output is left behind.
#[test]
fn errors_are_the_whole_runs() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let base: serde_json::Value =
        serde_json::from_str(&curves_json(12, &|_| 3, "control_points", true, 66)).unwrap();
    // A string where a coordinate belongs, in curve 11; a zero point in
    // curve 2 (a build error, found after every curve is read).
    let mut v = base.clone();
    v["curves"][11]["control_points"][0][1] = serde_json::json!("x");
    v["curves"][2]["control_points"][0] = serde_json::json!([0.0, 0.0, 0.0]);
    let late_parse = v.to_string();
    let mut v = base.clone();
    v["curves"][10]["control_points"][1] = serde_json::json!([0.0, 0.0, 0.0]);
    let late_build = v.to_string();
    // A curve on S^3 in a later chunk: CSV needs one dimension.
    let mut v = base;
    v["curves"][9]["control_points"] =
        serde_json::json!([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]);
    let late_dim = v.to_string();
    for (json, out, want) in [
        (
            &late_parse,
            "S.json",
            "curve 11, control point 0: expected a number, found a string",
        ),
        (&late_build, "S.npy", "curve 10"),
        (&late_dim, "S.csv", "curve 9 has 4"),
    ] {
        let args = ["eval", "-", "-o", out];
        let whole = run(dir, &args, json, None);
        assert_eq!(whole.code, 2, "{}", whole.stderr);
        assert!(whole.stderr.contains(want), "{}", whole.stderr);
        for chunk in [1, 3, 5] {
            let r = run(dir, &args, json, Some(chunk));
            assert_eq!(r.code, 2, "chunks of {chunk}: {}", r.stderr);
            assert_eq!(r.stderr, whole.stderr, "chunks of {chunk}");
            assert!(
                files(dir).iter().all(|f| !f.starts_with("S.")),
                "{:?}",
                files(dir)
            );
        }
    }
}

/// `average` of the JSON `input` with `args`, in chunks of `chunk` sets
/// (None: the default, one chunk here).
fn average(dir: &Path, args: &[&str], input: &str, chunk: Option<usize>) -> Run {
    let mut a = vec!["average", "-"];
    a.extend(args);
    let mut c = Cli::cpu().dir(dir);
    if let Some(k) = chunk {
        c = c.env("SPHSPLINE_CHUNK_SETS", &k.to_string());
    }
    c.run(&a, input)
}

/// A batch of `m` sets of 3 points (sets 2 and 11 with a zero point, set
/// 14 with a negative weight, when `bad`).
fn average_batch(m: usize, bad: bool) -> String {
    let mut r = rng(71);
    let sets: Vec<String> = (0..m)
        .map(|i| {
            let mut pts = path_around(&mut r, 3, 3, 0.5);
            if bad && (i == 2 || i == 11) {
                pts[1] = vec![0.0, 0.0, 0.0];
            }
            let mut w: Vec<f64> = (0..3).map(|_| r.random_range(0.5..2.0)).collect();
            if bad && i == 14 {
                w[0] = -1.0;
            }
            let ws: Vec<String> = w.iter().map(|x| format!("{x:?}")).collect();
            format!(
                "{{\"points\": {}, \"weights\": [{}]}}",
                points(&pts),
                ws.join(", ")
            )
        })
        .collect();
    format!("{{\"batch\": [{}]}}", sets.join(",\n"))
}

/// `average` of a JSON batch in chunks of 1, 3 and 7 sets gives the bytes
/// of one chunk in every format, with `--keep-going` over failed sets in
/// several chunks (results, status files and messages in input order).
#[test]
fn average_json_in_chunks_is_one_chunk_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    for bad in [false, true] {
        let input = average_batch(17, bad);
        let flags: Vec<&str> = if bad { vec!["--keep-going"] } else { vec![] };
        for out in ["-", "A.json", "A.csv", "A.npy"] {
            let mut args = flags.clone();
            if out != "-" {
                args.extend(["-o", out]);
            }
            let names: Vec<&str> = match (out, bad) {
                ("-", _) => vec![],
                ("A.json", _) | (_, false) => vec![out],
                _ => vec![out, "A.status.npy"],
            };
            let whole = average(dir, &args, &input, None);
            assert_eq!(whole.code, i32::from(bad), "{out}: {}", whole.stderr);
            let want = contents(dir, &names);
            for chunk in [1, 3, 7] {
                let r = average(dir, &args, &input, Some(chunk));
                assert_eq!(r.code, whole.code, "{out}, chunks of {chunk}: {}", r.stderr);
                assert_eq!(r.stderr, whole.stderr, "{out}, chunks of {chunk}");
                assert!(
                    r.raw == whole.raw,
                    "{out}, chunks of {chunk}: standard output"
                );
                assert!(contents(dir, &names) == want, "{out}, chunks of {chunk}");
            }
        }
    }
}

/// Without `--keep-going`, a set with no average in a later chunk is the
/// whole run's error, with no output left behind; an input error in a late
/// set (and a key given twice, and a syntax error after it) is found before
/// any set is averaged, so it wins over a failure in an earlier set.
#[test]
fn average_json_errors_in_a_later_chunk_are_the_whole_runs() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let input = average_batch(12, false);
    let sets: Vec<&str> = input.split(",\n").collect();
    let zero = r#"{"points": [[1, 0, 0], [0, 0, 0]]}"#;
    let antipodal = r#"{"points": [[1, 0, 0], [-1, 0, 0]]}"#;
    let with = |k: usize, set: &str| -> String {
        let mut s: Vec<String> = sets.iter().map(|x| x.to_string()).collect();
        let last = k == s.len() - 1;
        s[k] = match (k, last) {
            (0, _) => format!("{{\"batch\": [{set}"),
            (_, true) => format!("{set}]}}"),
            _ => set.to_string(),
        };
        s.join(",\n")
    };
    let late = with(9, zero);
    let whole = average(dir, &["-o", "A.npy"], &late, None);
    assert_eq!(whole.code, 2, "{}", whole.stderr);
    assert!(whole.stderr.contains("average 9"), "{}", whole.stderr);
    for chunk in [1, 4, 5] {
        let r = average(dir, &["-o", "A.npy"], &late, Some(chunk));
        assert_eq!((r.code, &r.stderr), (2, &whole.stderr), "chunks of {chunk}");
        assert!(!dir.join("A.npy").exists());
    }
    // Set 0 has no average (exit 1 once computed); later, an input error.
    let early = with(0, antipodal);
    for (what, bad, code, want) in [
        (
            "a set that is not one",
            r#"{"points": 5}"#,
            2,
            "average 10: ",
        ),
        (
            "an unknown field",
            r#"{"points": [[1, 0, 0]], "weight": [1]}"#,
            2,
            "unknown field",
        ),
        (
            "a key twice",
            r#"{"points": [[1, 0, 0]], "points": [[0, 1, 0]]}"#,
            2,
            "each key may appear once",
        ),
        (
            "a syntax error",
            r#"{"points": [[1, 0, 0]]"#,
            2,
            "invalid JSON at line",
        ),
    ] {
        let s: Vec<String> = early.split(",\n").map(String::from).collect();
        let mut s = s;
        s[10] = bad.to_string();
        let text = s.join(",\n");
        let whole = average(dir, &["-o", "A.json"], &text, None);
        assert_eq!(whole.code, code, "{what}: {}", whole.stderr);
        assert!(whole.stderr.contains(want), "{what}: {}", whole.stderr);
        for chunk in [1, 4] {
            let r = average(dir, &["-o", "A.json"], &text, Some(chunk));
            assert_eq!(
                (r.code, &r.stderr),
                (code, &whole.stderr),
                "{what}, chunks of {chunk}"
            );
            assert!(!dir.join("A.json").exists());
        }
    }
    // A key twice before a syntax error: the syntax error is the one
    // reported (as when the whole text was parsed first).
    let text = format!(
        "{{\"batch\": [{{\"points\": [[1, 0, 0]], \"points\": [[0, 1, 0]]}}, {}",
        r#"{"points": [[1, 0, 0]]}"#
    );
    let r = average(dir, &["-o", "A.json"], &text, Some(1));
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("invalid JSON at line") && !r.stderr.contains("key"),
        "{}",
        r.stderr
    );
}
