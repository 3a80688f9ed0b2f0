//! `eval --keep-going` and `interpolate --keep-going` (issue 11 item 2): in
//! a batch with failing curves among good ones, the good curves are written
//! exactly as a run of the good curves alone writes them, each failure is
//! one stderr line (the text the run without the flag prints) and is marked
//! in the output (JSON: an "error" object; NPY: rows of zeros; CSV: no rows;
//! `S.status.npy` beside NPY and CSV files), and the exit status is 1.
//! Without the flag the first failure stops the run as before.
//!
//! Which curves fail, and how, is decided by the library itself on the same
//! settings (interpolate, evaluate_curves), not by the command.

use std::path::Path;

use rand::Rng;
use serde_json::Value;
use sphspline::batch::{CurveBatch, Status};
use sphspline::random::{path_around, points_around, rng, unit};
use sphspline::{
    interpolate, Backend, Engine, Error, InterpolationParams, Iteration, Parametrization, Refine,
};

use crate::cli_support;
use cli_support::{npy_read as read_npy, Cli, Run};

/// Runs `args` in `dir` on the CPU backend.
fn run(dir: &Path, args: &[&str], stdin: &str) -> Run {
    Cli::cpu().dir(dir).run(args, stdin)
}

/// The rough loops on S^3 (as in tests/numerics/interpolate_infeasible.rs).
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

/// What the library says of one curve's interpolation.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fate {
    Good,
    Infeasible,
    Unconverged,
}

/// Rough loops and an iteration cap under which the library finds some
/// good, one infeasible (an input failure) and one unconverged (a runtime
/// failure): `(cap, [good, infeasible, good, unconverged, good])`.
fn interpolation_batch() -> (usize, Vec<Vec<Vec<f64>>>) {
    let mut r = rng(11);
    let loops: Vec<Vec<Vec<f64>>> = (0..80).map(|_| rough_loop(&mut r)).collect();
    for cap in [3, 4, 5, 6, 8, 10] {
        let opts = InterpolationParams {
            parametrization: Parametrization::Uniform,
            max_iterations: cap,
            // The classic interpolant: refinement would answer the
            // infeasible ones.
            refine: Refine::Never,
            ..Default::default()
        };
        let fates: Vec<Fate> = loops
            .iter()
            .map(|p| match interpolate(p, None, &opts) {
                Ok(_) => Fate::Good,
                Err(e) if matches!(e.root(), Error::Infeasible { .. }) => Fate::Infeasible,
                Err(e) if matches!(e.root(), Error::NoConvergence { .. }) => Fate::Unconverged,
                Err(e) => panic!("unexpected {e}"),
            })
            .collect();
        let pick = |f: Fate, k: usize| {
            loops
                .iter()
                .zip(&fates)
                .filter(|(_, g)| **g == f)
                .nth(k)
                .map(|(p, _)| p.clone())
        };
        if let (Some(g0), Some(g1), Some(g2), Some(bad), Some(slow)) = (
            pick(Fate::Good, 0),
            pick(Fate::Good, 1),
            pick(Fate::Good, 2),
            pick(Fate::Infeasible, 0),
            pick(Fate::Unconverged, 0),
        ) {
            return (cap, vec![g0, bad, g1, slow, g2]);
        }
    }
    panic!("no cap gives good, infeasible and unconverged loops");
}

fn points_json(curves: &[&Vec<Vec<f64>>]) -> String {
    serde_json::json!({"curves": curves.iter().map(|p| serde_json::json!({"points": p})).collect::<Vec<_>>()})
        .to_string()
}

/// Checks a `--keep-going` run of `all` (indices `failed` fail, with the
/// status codes `codes`) against the run of the good curves alone, in
/// JSON, CSV and NPY.
fn check_keep_going(
    dir: &Path,
    args: &[&str],
    all: &str,
    good_only: &str,
    n_curves: usize,
    failed: &[(usize, i32)],
) {
    let good: Vec<usize> = (0..n_curves)
        .filter(|i| !failed.iter().any(|(f, _)| f == i))
        .collect();
    let codes: Vec<f64> = (0..n_curves)
        .map(|i| failed.iter().find(|(f, _)| *f == i).map_or(0, |(_, c)| *c) as f64)
        .collect();

    // Without the flag: the first failure stops the run, nothing written.
    let mut a = args.to_vec();
    a.extend(["-o", "S.json"]);
    let plain = run(dir, &a, all);
    let first_code = failed[0].1;
    assert_eq!(plain.code, first_code, "{}", plain.stderr);
    assert!(!dir.join("S.json").exists());
    let first_line = plain.stderr.lines().next().unwrap().to_string();
    assert!(
        first_line.contains(&format!("curve {}", failed[0].0)),
        "{first_line}"
    );

    // JSON.
    let r = run(dir, &a, good_only);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let want: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("S.json")).unwrap()).unwrap();
    let mut k = a.clone();
    k.push("--keep-going");
    let r = run(dir, &k, all);
    assert_eq!(r.code, 1, "{}", r.stderr);
    // One line per failure, the first the text of the run without the flag.
    let lines: Vec<&str> = r.stderr.lines().collect();
    assert_eq!(lines[0], first_line, "{}", r.stderr);
    for (i, _) in failed {
        assert_eq!(
            lines
                .iter()
                .filter(|l| l.contains(&format!("curve {i}")))
                .count(),
            1,
            "curve {i}: {}",
            r.stderr
        );
    }
    assert!(
        lines
            .last()
            .unwrap()
            .contains(&format!("{} of {n_curves} curves failed", failed.len())),
        "{}",
        r.stderr
    );
    let got: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("S.json")).unwrap()).unwrap();
    let got_curves = got["curves"].as_array().unwrap();
    assert_eq!(got_curves.len(), n_curves);
    for (g, &i) in good.iter().enumerate() {
        assert_eq!(got_curves[i], want["curves"][g], "curve {i}");
    }
    for (i, code) in failed {
        let c = &got_curves[*i];
        assert!(c.get("samples").is_none(), "{c}");
        let kind = if *code == 2 { "input" } else { "runtime" };
        assert_eq!(c["error"]["kind"], kind, "{c}");
        let msg = c["error"]["message"].as_str().unwrap();
        assert!(
            r.stderr.contains(&format!("error: {msg}")),
            "{msg} / {}",
            r.stderr
        );
    }
    assert!(
        !dir.join("S.status.npy").exists(),
        "JSON marks failures itself"
    );

    // NPY.
    let mut a = args.to_vec();
    a.extend(["-o", "S.npy"]);
    let r = run(dir, &a, good_only);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let (wshape, wpoints) = read_npy(&dir.join("S.npy"));
    let (_, wparams) = read_npy(&dir.join("S.params.npy"));
    let mut k = a.clone();
    k.push("--keep-going");
    let r = run(dir, &k, all);
    assert_eq!(r.code, 1, "{}", r.stderr);
    let (shape, points) = read_npy(&dir.join("S.npy"));
    let (_, params) = read_npy(&dir.join("S.params.npy"));
    let (sshape, status) = read_npy(&dir.join("S.status.npy"));
    assert_eq!(sshape, vec![n_curves]);
    assert_eq!(status, codes);
    let cols = wshape[1];
    let per = wshape[0] / good.len();
    assert_eq!(
        shape,
        vec![n_curves * per, cols],
        "full shape, rows aligned"
    );
    for i in 0..n_curves {
        let rows = &points[i * per * cols..(i + 1) * per * cols];
        let prow = &params[i * per * 2..(i + 1) * per * 2];
        match good.iter().position(|&g| g == i) {
            Some(g) => {
                assert_eq!(
                    rows,
                    &wpoints[g * per * cols..(g + 1) * per * cols],
                    "curve {i}"
                );
                for s in 0..per {
                    assert_eq!(prow[2 * s], wparams[(g * per + s) * 2]);
                    assert_eq!(prow[2 * s + 1], i as f64);
                }
            }
            None => {
                assert!(rows.iter().all(|&x| x == 0.0), "curve {i}: zeros");
                assert!(prow.iter().all(|&x| x == 0.0), "curve {i}: zeros");
            }
        }
    }
    assert!(points.iter().all(|x| x.is_finite()));

    // CSV.
    let mut a = args.to_vec();
    a.extend(["-o", "S.csv"]);
    let r = run(dir, &a, good_only);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let want = std::fs::read_to_string(dir.join("S.csv")).unwrap();
    std::fs::remove_file(dir.join("S.status.npy")).unwrap();
    let mut k = a.clone();
    k.push("--keep-going");
    let r = run(dir, &k, all);
    assert_eq!(r.code, 1, "{}", r.stderr);
    let got = std::fs::read_to_string(dir.join("S.csv")).unwrap();
    // The good-only run numbers its curves 0, 1, ...; renumber them.
    let renumbered: Vec<String> = want
        .lines()
        .enumerate()
        .map(|(n, l)| {
            if n == 0 {
                return l.to_string();
            }
            let (c, rest) = l.split_once(',').unwrap();
            format!("{},{rest}", good[c.parse::<usize>().unwrap()])
        })
        .collect();
    assert_eq!(got.lines().collect::<Vec<_>>(), renumbered);
    let (_, status) = read_npy(&dir.join("S.status.npy"));
    assert_eq!(status, codes);

    // Standard output: no status file, failures on stderr.
    std::fs::remove_file(dir.join("S.status.npy")).unwrap();
    let mut k = args.to_vec();
    k.extend(["--keep-going", "--format", "csv"]);
    let r = run(dir, &k, all);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert_eq!(r.stdout.lines().collect::<Vec<_>>(), renumbered);
    assert!(!dir.join("S.status.npy").exists());
}

#[test]
fn interpolate_keep_going_writes_the_good_curves_and_marks_the_rest() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (cap, loops) = interpolation_batch();
    let cap = cap.to_string();
    let args = [
        "interpolate",
        "-",
        "--parametrization",
        "uniform",
        "--max-iterations",
        &cap,
        "--samples",
        "5",
        "--refine",
        "never",
    ];
    let all = points_json(&loops.iter().collect::<Vec<_>>());
    let good_only = points_json(&[&loops[0], &loops[2], &loops[4]]);
    // Curve 1 is infeasible (input, 2), curve 3 unconverged (runtime, 1).
    check_keep_going(dir, &args, &all, &good_only, 5, &[(1, 2), (3, 1)]);
}

/// Writes loops of 12 points on S^3 as one NPY array `[m, 12, 4]`.
fn write_loops_npy(path: &Path, loops: &[Vec<Vec<f64>>]) {
    let flat: Vec<f64> = loops.iter().flatten().flatten().copied().collect();
    let mut h = format!(
        "{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, 12, 4), }}",
        loops.len()
    );
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b.extend(flat.iter().flat_map(|x| x.to_le_bytes()));
    std::fs::write(path, b).unwrap();
}

#[test]
fn interpolate_npy_keep_going_in_chunks() {
    // The NPY path (interpolate_many, chunks of 2 curves) marks the same
    // curves as the JSON path.
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (cap, loops) = interpolation_batch();
    write_loops_npy(&dir.join("P.npy"), &loops);
    let cap = cap.to_string();
    let common = [
        "--parametrization",
        "uniform",
        "--max-iterations",
        &cap,
        "--keep-going",
        "--refine",
        "never",
    ];
    let mut a = vec!["interpolate", "-", "-o", "J.npy"];
    a.extend(common);
    let json = run(dir, &a, &points_json(&loops.iter().collect::<Vec<_>>()));
    assert_eq!(json.code, 1, "{}", json.stderr);
    let mut a = vec!["interpolate", "--points", "P.npy", "-o", "N.npy"];
    a.extend(common);
    let out = Cli::cpu()
        .dir(dir)
        .env("SPHSPLINE_CHUNK_CURVES", "2")
        .run(&a, "");
    assert_eq!(out.code, 1);
    let stderr = out.stderr;
    // The same failures, named in P.npy instead of standard input.
    assert_eq!(stderr.replace("P.npy", "<stdin>"), json.stderr);
    for (j, n) in [
        ("J.npy", "N.npy"),
        ("J.params.npy", "N.params.npy"),
        ("J.status.npy", "N.status.npy"),
    ] {
        assert_eq!(read_npy(&dir.join(j)), read_npy(&dir.join(n)), "{n}");
    }
}

/// Curves on S^2: control points within `spread` rad of a centre, as JSON
/// objects.
fn eval_curves(r: &mut impl Rng, m: usize, spread: f64) -> Vec<Vec<Vec<f64>>> {
    (0..m).map(|_| path_around(r, 3, 6, spread)).collect()
}

#[test]
fn eval_keep_going_writes_the_good_curves_and_marks_the_rest() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // Find an iteration cap under which the library's CPU engine leaves
    // some sample of a wide curve unconverged while tight curves converge.
    let mut r = rng(3);
    let tight = eval_curves(&mut r, 3, 0.05);
    let wide = eval_curves(&mut r, 40, 1.4);
    let fails = |cps: &[Vec<f64>], cap: usize| -> bool {
        let mut batch = CurveBatch::new();
        batch.push_curve(cps, 3, None, 9).unwrap();
        let capped = Iteration {
            max_iterations: cap,
            ..Iteration::default()
        };
        let out = Engine::new(Backend::Cpu)
            .unwrap()
            .evaluate_curves(&batch, &capped)
            .unwrap();
        out.status().iter().any(|s| *s != Status::Converged)
    };
    let (cap, slow) = (1..6)
        .find_map(|cap| {
            if tight.iter().any(|c| fails(c, cap)) {
                return None;
            }
            wide.iter()
                .find(|c| fails(c, cap))
                .map(|c| (cap, c.clone()))
        })
        .expect("a cap that separates tight and wide curves");
    // Curve 1: a zero-length control point (input, 2); curve 3 unconverged
    // (runtime, 1).
    let mut zero = tight[0].clone();
    zero[2] = vec![0.0, 0.0, 0.0];
    let cp = |c: &Vec<Vec<f64>>| serde_json::json!({"control_points": c});
    let all = serde_json::json!({"curves": [cp(&tight[0]), cp(&zero), cp(&tight[1]), cp(&slow), cp(&tight[2])]}).to_string();
    let good_only =
        serde_json::json!({"curves": [cp(&tight[0]), cp(&tight[1]), cp(&tight[2])]}).to_string();
    let cap = cap.to_string();
    let args = ["eval", "-", "--max-iterations", &cap, "--samples", "9"];
    check_keep_going(dir, &args, &all, &good_only, 5, &[(1, 2), (3, 1)]);
}

/// Issue 23 item 3: where the work runs follows the good curves. Six good
/// curves of 7,000 samples (42,000, below the automatic GPU threshold of
/// 65,536) and five that fail to build (degree 5 on 3 control points), also
/// asking 7,000 samples each (77,000 in all): with and without the bad
/// curves the good curves' entries and `"backend"` are the same bytes. On
/// the old code the bad curves sent the run to the GPU where there is one,
/// and the good rows changed by 1.5e-7 rad.
#[test]
fn failed_curves_do_not_move_the_good_ones_to_another_engine() {
    let mut r = rng(23);
    let good: Vec<serde_json::Value> = (0..6)
        .map(|_| {
            let c = unit(&mut r, 3);
            serde_json::json!({"control_points": points_around(&mut r, &c, 6, 0.5)})
        })
        .collect();
    let bad = serde_json::json!({"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "degree": 5});
    let mut mixed = Vec::new();
    for (i, g) in good.iter().enumerate() {
        mixed.push(g.clone());
        if i < 5 {
            mixed.push(bad.clone());
        }
    }
    let input = |curves: &[serde_json::Value]| {
        serde_json::json!({"curves": curves, "samples": 7000}).to_string()
    };
    let dir = cli_support::tmp();
    let args = ["eval", "-", "--keep-going", "--output", "out.json"];
    let alone = Cli::default_backend()
        .dir(dir.path())
        .run(&args, &input(&good));
    assert_eq!(alone.code, 0, "{}", alone.stderr);
    let alone: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.json")).unwrap()).unwrap();
    let with_bad = Cli::default_backend()
        .dir(dir.path())
        .run(&args, &input(&mixed));
    assert_eq!(with_bad.code, 1, "{}", with_bad.stderr);
    let with_bad: Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out.json")).unwrap()).unwrap();
    assert_eq!(alone["backend"], with_bad["backend"]);
    let kept: Vec<&Value> = with_bad["curves"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c.get("error").is_none())
        .collect();
    assert_eq!(kept.len(), 6);
    for (a, b) in alone["curves"].as_array().unwrap().iter().zip(kept) {
        assert_eq!(a.to_string(), b.to_string(), "a good curve's entry changed");
    }
}

/// With refinement (the default), JSON and NPY inputs, with and without
/// `--keep-going`, give the same curves as the library's `interpolate` of
/// each: the loops the classic interpolant cannot take are refined.
#[test]
fn interpolate_refines_alike_from_json_and_npy() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let mut r = rng(12);
    let loops: Vec<Vec<Vec<f64>>> = (0..6).map(|_| rough_loop(&mut r)).collect();
    let opts = InterpolationParams {
        parametrization: Parametrization::Uniform,
        ..Default::default()
    };
    let lib: Vec<_> = loops
        .iter()
        .map(|p| interpolate(p, None, &opts).unwrap())
        .collect();
    assert!(lib
        .iter()
        .any(|i| i.construction == sphspline::Construction::Refined));
    write_loops_npy(&dir.join("P.npy"), &loops);
    let common = ["--parametrization", "uniform", "--samples", "7"];
    let mut a = vec!["interpolate", "-"];
    a.extend(common);
    let json = run(dir, &a, &points_json(&loops.iter().collect::<Vec<_>>()));
    assert_eq!(json.code, 0, "{}", json.stderr);
    let v: serde_json::Value = serde_json::from_str(&json.stdout).unwrap();
    for (c, want) in v["curves"].as_array().unwrap().iter().zip(&lib) {
        assert_eq!(c["construction"], want.construction.name());
        let got: Vec<Vec<f64>> = serde_json::from_value(c["control_points"].clone()).unwrap();
        let want_pts: Vec<Vec<f64>> = want.curve.control_points().map(|p| p.to_vec()).collect();
        assert_eq!(got, want_pts);
    }
    let mut outs = Vec::new();
    for keep in [false, true] {
        let mut a = vec!["interpolate", "--points", "P.npy", "-o", "N.npy"];
        a.extend(common);
        if keep {
            a.push("--keep-going");
        }
        let out = Cli::cpu()
            .dir(dir)
            .env("SPHSPLINE_CHUNK_CURVES", "2")
            .run(&a, "");
        assert_eq!(out.code, 0, "{}", out.stderr);
        outs.push(std::fs::read(dir.join("N.npy")).unwrap());
    }
    assert_eq!(outs[0], outs[1]);
    // The NPY samples are the library curves' samples.
    let (_, data) = read_npy(&dir.join("N.npy"));
    for (i, want) in lib.iter().enumerate() {
        let s = want
            .curve
            .sample(7, &sphspline::Iteration::default())
            .unwrap();
        for (j, (_, p)) in s.iter().enumerate() {
            let row = &data[(i * 7 + j) * 4..(i * 7 + j + 1) * 4];
            let d = p
                .iter()
                .zip(row)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(d <= 1e-15, "curve {i} sample {j}: {d:e}");
        }
    }
}
