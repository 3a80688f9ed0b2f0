//! NPY inputs read chunk by chunk (issues 8, 14 and 24): `eval
//! --control-points C.npy` and `interpolate --points P.npy` give the same
//! bytes as the same curves given as JSON (one chunk, the per-curve path),
//! whatever the chunk size (`SPHSPLINE_CHUNK_CURVES`, a test knob), in every
//! output format, and `average --points P.npy` the same bytes in chunks
//! of any size (`SPHSPLINE_CHUNK_SETS`) as in one and as the same sets
//! given as JSON; errors in a later chunk are the ones the whole run
//! reports; and memory stays bounded (a measurement at CI's size, a knob
//! for the full one).
//!
//! Byte equality is the right test here: both paths build every curve with
//! the same library calls on the same `f64` values (JSON numbers written with
//! Rust's shortest round-trip formatting parse back to the same `f64`), so
//! any difference is a bug in the chunking, not rounding.

use std::path::Path;

use rand::Rng;
use sphspline::random::{path_around, rng};

use crate::cli_support;
use cli_support::{npy_write as write_npy, Cli, Run};

/// Runs the command in `dir` on the CPU backend, with chunks of `chunk`
/// curves when given.
fn run(dir: &Path, args: &[&str], stdin: &str, chunk: Option<usize>) -> Run {
    Cli::cpu().dir(dir).chunk_curves(chunk).run(args, stdin)
}

/// `m` sets of `n` points of `dim` coordinates, each in order along a path
/// within 0.5 rad of its own centre (as interpolation data come), flat.
fn point_sets(m: usize, n: usize, dim: usize, seed: u64) -> Vec<f64> {
    let mut r = rng(seed);
    let mut flat = Vec::with_capacity(m * n * dim);
    for _ in 0..m {
        for p in path_around(&mut r, dim, n, 0.5) {
            flat.extend(p);
        }
    }
    flat
}

/// The same sets as a JSON document of curves with the field `field`.
fn sets_json(flat: &[f64], m: usize, n: usize, dim: usize, field: &str) -> String {
    let curves: Vec<String> = (0..m)
        .map(|i| {
            let pts: Vec<String> = (0..n)
                .map(|j| {
                    let p = &flat[(i * n + j) * dim..(i * n + j + 1) * dim];
                    let xs: Vec<String> = p.iter().map(|x| format!("{x:?}")).collect();
                    format!("[{}]", xs.join(", "))
                })
                .collect();
            format!("{{\"{field}\": [{}]}}", pts.join(", "))
        })
        .collect();
    format!("{{\"curves\": [{}]}}", curves.join(",\n"))
}

/// Reads every file `names` in `dir`.
fn read_all(dir: &Path, names: &[&str]) -> Vec<Vec<u8>> {
    names
        .iter()
        .map(|n| std::fs::read(dir.join(n)).unwrap_or_else(|e| panic!("{n}: {e}")))
        .collect()
}

/// For each output format, the bytes of `args` + the output flag, from the
/// NPY input in chunks of each size in `chunks` (None: the default, one
/// chunk here), compared with the JSON input's.
fn same_as_json(dir: &Path, npy_args: &[&str], json_args: &[&str], json: &str, chunks: &[usize]) {
    for (out, files) in [
        ("S.json", vec!["S.json"]),
        ("S.csv", vec!["S.csv"]),
        ("S.npy", vec!["S.npy", "S.params.npy"]),
    ] {
        let mut a: Vec<&str> = json_args.to_vec();
        a.extend(["-o", out]);
        let r = run(dir, &a, json, None);
        assert_eq!(r.code, 0, "JSON input, {out}: {}", r.stderr);
        let want = read_all(dir, &files);
        for &k in chunks.iter() {
            for chunk in [Some(k), None] {
                let mut a: Vec<&str> = npy_args.to_vec();
                a.extend(["-o", out]);
                let r = run(dir, &a, "", chunk);
                assert_eq!(
                    r.code, 0,
                    "NPY input, {out}, chunks {chunk:?}: {}",
                    r.stderr
                );
                let got = read_all(dir, &files);
                for (f, (g, w)) in files.iter().zip(got.iter().zip(&want)) {
                    assert!(
                        g == w,
                        "{f} from the NPY input (chunks of {chunk:?} curves) differs from the \
                         JSON input's ({} vs {} bytes)",
                        g.len(),
                        w.len()
                    );
                }
            }
        }
    }
    // Standard output too (JSON), in chunks.
    let r = run(dir, json_args, json, None);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let r2 = run(dir, npy_args, "", Some(chunks[0]));
    assert_eq!(r2.code, 0, "{}", r2.stderr);
    assert!(r.raw == r2.raw, "standard output differs");
}

#[test]
fn eval_npy_in_chunks_is_the_json_path_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n) = (23, 5);
    for dim in [3, 4] {
        let flat = point_sets(m, n, dim, 11 + dim as u64);
        write_npy(&dir.join("C.npy"), &[m, n, dim], &flat);
        let json = sets_json(&flat, m, n, dim, "control_points");
        same_as_json(
            dir,
            &["eval", "--control-points", "C.npy", "--samples", "9"],
            &["eval", "-", "--samples", "9"],
            &json,
            &[1, 4, 22],
        );
    }
    // Derivatives, on S^2, in chunks of 5.
    let flat = point_sets(m, n, 3, 5);
    write_npy(&dir.join("C.npy"), &[m, n, 3], &flat);
    let json = sets_json(&flat, m, n, 3, "control_points");
    same_as_json(
        dir,
        &[
            "eval",
            "--control-points",
            "C.npy",
            "--samples",
            "4",
            "--derivatives",
            "0,1,2",
        ],
        &["eval", "-", "--samples", "4", "--derivatives", "0,1,2"],
        &json,
        &[5],
    );
}

#[test]
fn eval_npy_knots_and_latlon_in_chunks_equal_one_chunk() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n, k) = (17, 6, 2);
    let flat = point_sets(m, n, 3, 21);
    write_npy(&dir.join("C.npy"), &[m, n, 3], &flat);
    // Non-uniform clamped knots of degree 2 (the degree they imply).
    let mut knots = Vec::new();
    for i in 0..m {
        let a = 0.2 + 0.3 * (i as f64) / (m as f64);
        knots.extend([0.0, 0.0, 0.0, a * 0.5, a, 0.8, 1.0, 1.0, 1.0]);
    }
    assert_eq!(knots.len(), m * (n + k + 1));
    write_npy(&dir.join("K.npy"), &[m, n + k + 1], &knots);
    // The same points as [lat, lon].
    let ll: Vec<f64> = flat
        .chunks_exact(3)
        .flat_map(|p| {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            [
                (p[2] / r).asin().to_degrees(),
                p[1].atan2(p[0]).to_degrees(),
            ]
        })
        .collect();
    write_npy(&dir.join("L.npy"), &[m, n, 2], &ll);
    for args in [
        vec![
            "eval",
            "--control-points",
            "C.npy",
            "--knots",
            "K.npy",
            "--samples",
            "7",
        ],
        vec![
            "eval",
            "--control-points",
            "L.npy",
            "--latlon",
            "--samples",
            "5",
        ],
        vec![
            "eval",
            "--control-points",
            "C.npy",
            "--closed",
            "--samples",
            "6",
        ],
    ] {
        for (out, files) in [
            ("S.json", vec!["S.json"]),
            ("S.csv", vec!["S.csv"]),
            ("S.npy", vec!["S.npy", "S.params.npy"]),
        ] {
            let mut a = args.clone();
            a.extend(["-o", out]);
            let r = run(dir, &a, "", None);
            assert_eq!(r.code, 0, "{a:?}: {}", r.stderr);
            let want = read_all(dir, &files);
            for chunk in [1, 3, 16] {
                let r = run(dir, &a, "", Some(chunk));
                assert_eq!(r.code, 0, "{a:?}: {}", r.stderr);
                assert!(
                    read_all(dir, &files) == want,
                    "{a:?} in chunks of {chunk} differs from one chunk"
                );
            }
        }
    }
}

#[test]
fn interpolate_npy_in_chunks_is_the_json_path_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n) = (19, 5);
    let flat = point_sets(m, n, 3, 31);
    write_npy(&dir.join("P.npy"), &[m, n, 3], &flat);
    let json = sets_json(&flat, m, n, 3, "points");
    same_as_json(
        dir,
        &["interpolate", "--points", "P.npy", "--samples", "6"],
        &["interpolate", "-", "--samples", "6"],
        &json,
        &[1, 7],
    );
    // S^3, centripetal, degree 2.
    let flat = point_sets(m, n, 4, 32);
    write_npy(&dir.join("P.npy"), &[m, n, 4], &flat);
    let json = sets_json(&flat, m, n, 4, "points");
    let extra = [
        "--parametrization",
        "centripetal",
        "--degree",
        "2",
        "--samples",
        "5",
    ];
    let mut npy_args = vec!["interpolate", "--points", "P.npy"];
    npy_args.extend(extra);
    let mut json_args = vec!["interpolate", "-"];
    json_args.extend(extra);
    same_as_json(dir, &npy_args, &json_args, &json, &[4]);
}

#[test]
fn interpolate_npy_params_and_closed_in_chunks_equal_one_chunk() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n) = (13, 5);
    let flat = point_sets(m, n, 3, 41);
    write_npy(&dir.join("P.npy"), &[m, n, 3], &flat);
    let times: Vec<f64> = (0..m)
        .flat_map(|i| (0..n).map(move |j| (j * j) as f64 + 0.1 * i as f64))
        .collect();
    write_npy(&dir.join("T.npy"), &[m, n], &times);
    let closed_times: Vec<f64> = (0..m)
        .flat_map(|_| (0..=n).map(|j| j as f64 * 0.5))
        .collect();
    write_npy(&dir.join("TC.npy"), &[m, n + 1], &closed_times);
    for args in [
        vec![
            "interpolate",
            "--points",
            "P.npy",
            "--params",
            "T.npy",
            "--samples",
            "7",
        ],
        vec![
            "interpolate",
            "--points",
            "P.npy",
            "--closed",
            "--samples",
            "6",
        ],
        vec![
            "interpolate",
            "--points",
            "P.npy",
            "--closed",
            "--params",
            "TC.npy",
            "--samples",
            "6",
        ],
    ] {
        for (out, files) in [
            ("S.json", vec!["S.json"]),
            ("S.npy", vec!["S.npy", "S.params.npy"]),
        ] {
            let mut a = args.clone();
            a.extend(["-o", out]);
            let r = run(dir, &a, "", None);
            assert_eq!(r.code, 0, "{a:?}: {}", r.stderr);
            let want = read_all(dir, &files);
            for chunk in [1, 6] {
                let r = run(dir, &a, "", Some(chunk));
                assert_eq!(r.code, 0, "{a:?}: {}", r.stderr);
                assert!(
                    read_all(dir, &files) == want,
                    "{a:?} in chunks of {chunk} differs from one chunk"
                );
            }
        }
    }
}

/// A bad curve in a later chunk gives the message and exit code of the
/// whole run, numbered as in the input, and leaves no output behind.
#[test]
fn errors_in_a_later_chunk_are_the_whole_runs() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n) = (12, 4);
    let mut flat = point_sets(m, n, 3, 51);
    // Curve 9, control point 2: the zero vector.
    flat[(9 * n + 2) * 3..(9 * n + 3) * 3].fill(0.0);
    write_npy(&dir.join("C.npy"), &[m, n, 3], &flat);
    let whole = run(
        dir,
        &["eval", "--control-points", "C.npy", "-o", "S.npy"],
        "",
        None,
    );
    assert_eq!(whole.code, 2, "{}", whole.stderr);
    assert!(whole.stderr.contains("curve 9"), "{}", whole.stderr);
    for chunk in [1, 4, 5] {
        let r = run(
            dir,
            &["eval", "--control-points", "C.npy", "-o", "S.npy"],
            "",
            Some(chunk),
        );
        assert_eq!(r.code, 2, "{}", r.stderr);
        assert_eq!(r.stderr, whole.stderr, "chunks of {chunk}");
        assert!(!dir.join("S.npy").exists() && !dir.join("S.params.npy").exists());
    }
    // Interpolation: a repeated point in curve 7.
    let mut flat = point_sets(m, n, 3, 52);
    let p: Vec<f64> = flat[(7 * n) * 3..(7 * n + 1) * 3].to_vec();
    flat[(7 * n + 1) * 3..(7 * n + 2) * 3].copy_from_slice(&p);
    write_npy(&dir.join("P.npy"), &[m, n, 3], &flat);
    let args = ["interpolate", "--points", "P.npy", "-o", "S.json"];
    let whole = run(dir, &args, "", None);
    assert_eq!(whole.code, 2, "{}", whole.stderr);
    assert!(whole.stderr.contains("curve 7"), "{}", whole.stderr);
    for chunk in [1, 3, 7] {
        let r = run(dir, &args, "", Some(chunk));
        assert_eq!(r.code, 2, "{}", r.stderr);
        assert_eq!(r.stderr, whole.stderr, "chunks of {chunk}");
        assert!(!dir.join("S.json").exists());
    }
}

/// Peak memory of `eval --control-points C.npy --samples 4 -o S.npy` over
/// curves of 4 control points on S^2 read in chunks (issue 14 measured
/// 1.1 GB for 1.5 million curves, a 144 MB input, before the input was read
/// in chunks; docs/cli.md: 80 MB). Run on two inputs, one ten times the
/// other, in chunks of 8,192 curves: the peak may grow at most a byte a
/// byte of input ([`cli_support::check_growth`]), and stay within the
/// input's size plus 512 MiB. `SPHSPLINE_NPY_CURVES` sets the larger
/// input's curves (default 150,000, a 14 MB input and a second or two;
/// docs/cli.md's figure: 1,500,000 with `SPHSPLINE_CHUNK_CURVES=65536`), with
/// `cargo test --release --test cli npy_chunks::eval_npy_memory -- --nocapture`.
#[test]
fn eval_npy_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let m = cli_support::knob("SPHSPLINE_NPY_CURVES", 150_000) as usize;
    let chunk = std::env::var("SPHSPLINE_CHUNK_CURVES").unwrap_or_else(|_| "8192".into());
    let n = 4;
    let run = |m: usize| {
        let mut r = rng(7);
        let flat: Vec<f64> = (0..m * n)
            .flat_map(|_| [r.random_range(-0.5..0.5), r.random_range(-0.5..0.5), 1.0])
            .collect();
        write_npy(&dir.join("C.npy"), &[m, n, 3], &flat);
        drop(flat);
        let input = std::fs::metadata(dir.join("C.npy")).unwrap().len();
        let kb = Cli::cpu()
            .dir(dir)
            .env("SPHSPLINE_CHUNK_CURVES", &chunk)
            .peak_rss_kb(
                &[
                    "eval",
                    "--control-points",
                    "C.npy",
                    "--samples",
                    "4",
                    "-o",
                    "S.npy",
                ],
                None,
            );
        let samples = std::fs::metadata(dir.join("S.npy")).unwrap().len();
        assert_eq!(
            samples,
            128 + (m * 4 * 3 * 8) as u64,
            "every sample written"
        );
        (input, kb)
    };
    let small = run(m / 10);
    let large = run(m);
    cli_support::check_growth(
        &format!("eval ({m} curves of {n} points, to NPY)"),
        small,
        large,
    );
}

/// `average --points P.npy` with `args` and `-o out`, in chunks of `chunk`
/// sets (None: the default, one chunk here).
fn average_npy(dir: &Path, args: &[&str], out: &str, chunk: Option<usize>) -> Run {
    let mut a = vec!["average", "--points", "P.npy"];
    a.extend(args);
    if out != "-" {
        a.extend(["-o", out]);
    }
    let mut c = Cli::cpu().dir(dir);
    if let Some(k) = chunk {
        c = c.env("SPHSPLINE_CHUNK_SETS", &k.to_string());
    }
    c.run(&a, "")
}

/// The sets of `P.npy` in chunks of 1, 3 and 7 give the bytes of one chunk
/// (and of the same sets as JSON) in every format, with weights, with
/// `--latlon`, and with `--keep-going` over failed sets in several chunks
/// (their rows, status codes and messages in input order).
#[test]
fn average_npy_in_chunks_is_one_chunk_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n) = (17, 3);
    let flat = point_sets(m, n, 3, 61);
    let mut r = rng(62);
    let weights: Vec<f64> = (0..m * n).map(|_| r.random_range(0.5..2.0)).collect();
    // Sets 2 and 11: the zero vector (no average); set 14: a negative weight.
    let mut bad = flat.clone();
    bad[(2 * n) * 3..(2 * n + 1) * 3].fill(0.0);
    bad[(11 * n + 1) * 3..(11 * n + 2) * 3].fill(0.0);
    let mut bad_w = weights.clone();
    bad_w[14 * n] = -1.0;
    let latlon: Vec<f64> = flat
        .chunks_exact(3)
        .flat_map(|p| [p[2].asin().to_degrees(), p[1].atan2(p[0]).to_degrees()])
        .collect();
    // (what, points, shape, weights, flags)
    type Case<'a> = (
        &'a str,
        Vec<f64>,
        Vec<usize>,
        Option<Vec<f64>>,
        Vec<&'a str>,
    );
    let cases: Vec<Case> = vec![
        ("plain", flat.clone(), vec![m, n, 3], None, vec![]),
        (
            "weights",
            flat.clone(),
            vec![m, n, 3],
            Some(weights.clone()),
            vec![],
        ),
        ("latlon", latlon, vec![m, n, 2], None, vec!["--latlon"]),
        (
            "keep going",
            bad,
            vec![m, n, 3],
            Some(bad_w),
            vec!["--keep-going"],
        ),
    ];
    for (what, points, shape, w, flags) in cases {
        write_npy(&dir.join("P.npy"), &shape, &points);
        let mut args = flags.clone();
        if let Some(w) = &w {
            write_npy(&dir.join("W.npy"), &[m, n], w);
            args.extend(["--weights", "W.npy"]);
        }
        let keep = flags.contains(&"--keep-going");
        for (out, files) in [
            ("A.json", vec!["A.json"]),
            ("A.csv", vec!["A.csv", "A.status.npy"]),
            ("A.npy", vec!["A.npy", "A.status.npy"]),
        ] {
            let files: Vec<&str> = if keep { files } else { files[..1].to_vec() };
            let whole = average_npy(dir, &args, out, None);
            let want_code = if keep { 1 } else { 0 };
            assert_eq!(whole.code, want_code, "{what}, {out}: {}", whole.stderr);
            let want = read_all(dir, &files);
            for chunk in [1, 3, 7] {
                let r = average_npy(dir, &args, out, Some(chunk));
                assert_eq!(
                    r.code, want_code,
                    "{what}, {out}, chunks of {chunk}: {}",
                    r.stderr
                );
                assert_eq!(r.stderr, whole.stderr, "{what}, {out}, chunks of {chunk}");
                let got = read_all(dir, &files);
                for (f, (g, w)) in files.iter().zip(got.iter().zip(&want)) {
                    assert!(
                        g == w,
                        "{what}: {f} in chunks of {chunk} differs from one chunk"
                    );
                }
            }
        }
        // Standard output (JSON), in chunks.
        let whole = average_npy(dir, &args, "-", None);
        let r = average_npy(dir, &args, "-", Some(2));
        assert_eq!(r.code, whole.code, "{what}: {}", r.stderr);
        assert!(
            r.raw == whole.raw,
            "{what}: standard output differs in chunks"
        );
        // The same sets as JSON give the same averages, byte for byte.
        if what == "plain" || what == "weights" {
            let sets: Vec<String> = (0..m)
                .map(|i| {
                    let pts: Vec<String> = (0..n)
                        .map(|j| {
                            let p = &points[(i * n + j) * 3..(i * n + j + 1) * 3];
                            format!("[{:?}, {:?}, {:?}]", p[0], p[1], p[2])
                        })
                        .collect();
                    match &w {
                        Some(w) => {
                            let ws: Vec<String> = w[i * n..(i + 1) * n]
                                .iter()
                                .map(|x| format!("{x:?}"))
                                .collect();
                            format!(
                                "{{\"points\": [{}], \"weights\": [{}]}}",
                                pts.join(", "),
                                ws.join(", ")
                            )
                        }
                        None => format!("{{\"points\": [{}]}}", pts.join(", ")),
                    }
                })
                .collect();
            let json = format!("{{\"batch\": [{}]}}", sets.join(",\n"));
            let j = Cli::cpu().dir(dir).run(&["average", "-"], &json);
            assert_eq!(j.code, 0, "{}", j.stderr);
            assert!(
                j.raw == whole.raw,
                "{what}: the JSON input's averages differ"
            );
        }
    }
}

/// A set with no average in a later chunk, without `--keep-going`: the
/// whole run's message and exit code, numbered as in the input, and no
/// output left behind. A bad `[lat, lon]` pair in a later chunk is exit 2
/// before any average is computed (so before a failure in an earlier set).
#[test]
fn average_errors_in_a_later_chunk_are_the_whole_runs() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (m, n) = (12, 3);
    let mut flat = point_sets(m, n, 3, 63);
    flat[(9 * n + 1) * 3..(9 * n + 2) * 3].fill(0.0);
    write_npy(&dir.join("P.npy"), &[m, n, 3], &flat);
    let whole = average_npy(dir, &[], "A.npy", None);
    assert_eq!(whole.code, 2, "{}", whole.stderr);
    assert!(
        whole.stderr.contains("average 9, point 1"),
        "{}",
        whole.stderr
    );
    for chunk in [1, 4, 5] {
        let r = average_npy(dir, &[], "A.npy", Some(chunk));
        assert_eq!((r.code, &r.stderr), (2, &whole.stderr), "chunks of {chunk}");
        assert!(!dir.join("A.npy").exists());
    }
    // [lat, lon]: set 0 antipodal pairs (no average: exit 1 if computed),
    // set 10 a latitude of 91 degrees (exit 2, found before any work).
    let mut ll: Vec<f64> = (0..m * n).flat_map(|k| [10.0, k as f64]).collect();
    ll[..6].copy_from_slice(&[0.0, 0.0, 0.0, 180.0, 0.0, 90.0]);
    ll[(10 * n + 2) * 2] = 91.0;
    write_npy(&dir.join("P.npy"), &[m, n, 2], &ll);
    let whole = average_npy(dir, &["--latlon"], "A.json", None);
    assert_eq!(whole.code, 2, "{}", whole.stderr);
    assert!(
        whole.stderr.contains("average 10, point 2: latitude 91"),
        "{}",
        whole.stderr
    );
    for chunk in [1, 4] {
        let r = average_npy(dir, &["--latlon"], "A.json", Some(chunk));
        assert_eq!((r.code, &r.stderr), (2, &whole.stderr), "chunks of {chunk}");
        assert!(!dir.join("A.json").exists());
    }
}

/// Peak memory of `average --points P.npy` over sets of 2 points on S^2,
/// to NPY and to JSON (issue 24 measured 1.08 GB for a 240 MB input, read
/// whole). Run on two inputs, one ten times the other: the peak may grow
/// at most a byte a byte of input ([`cli_support::check_growth`]), and
/// stay within the input's size plus 512 MiB. `SPHSPLINE_NPY_SETS` sets
/// the larger input's sets (default 400,000, a 19 MB input and a few
/// seconds), with
/// `cargo test --release --test cli npy_chunks::average_npy_memory -- --nocapture`.
#[test]
fn average_npy_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let m = cli_support::knob("SPHSPLINE_NPY_SETS", 400_000) as usize;
    let n = 2;
    for out in ["A.npy", "A.json"] {
        let run = |m: usize| {
            let mut r = rng(8);
            let flat: Vec<f64> = (0..m * n)
                .flat_map(|_| [r.random_range(-0.5..0.5), r.random_range(-0.5..0.5), 1.0])
                .collect();
            write_npy(&dir.join("P.npy"), &[m, n, 3], &flat);
            drop(flat);
            let input = std::fs::metadata(dir.join("P.npy")).unwrap().len();
            let kb = Cli::cpu()
                .dir(dir)
                .peak_rss_kb(&["average", "--points", "P.npy", "-o", out], None);
            if out == "A.npy" {
                let written = std::fs::metadata(dir.join(out)).unwrap().len();
                assert_eq!(written, 128 + (m * 3 * 8) as u64, "every average written");
            }
            (input, kb)
        };
        let small = run(m / 10);
        let large = run(m);
        cli_support::check_growth(
            &format!("average ({m} sets of {n} points, NPY to {out})"),
            small,
            large,
        );
    }
}
