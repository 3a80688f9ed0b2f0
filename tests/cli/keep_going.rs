//! `--keep-going` (issue 11) on `average`: a batch with a set that has no
//! average (antipodal points) and a set that does not converge within the
//! iteration cap, among good ones. With the flag every good average is
//! exactly what a run on the good sets alone gives, the failed ones are
//! marked (JSON `"error"`, zero rows and a status file for NPY, no rows and
//! a status file for CSV), each failure has its own line on standard error
//! (the text the command prints without the flag) and the exit status is 1.
//! Without the flag nothing changes: the first failure stops the run and
//! nothing is written.
//!
//! The status files are read by the tests' own NPY parser
//! (`tests/cli_support`), not by the command's reader.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

use crate::cli_support;
use cli_support::{npy_decode, npy_parts, npy_write, status_codes, Cli, Run, BIN};

/// Runs `args` in `dir` with the backend the flags choose.
fn run_in(args: &[&str], stdin: &str, dir: &Path) -> Run {
    Cli::default_backend().dir(dir).run(args, stdin)
}

/// Good sets: three points within a few degrees of a centre.
fn good(i: usize) -> Vec<[f64; 3]> {
    let a = 0.3 + 0.4 * i as f64;
    let c = [a.cos(), a.sin(), 0.5];
    (0..3)
        .map(|j| {
            let e = 0.02 * (j as f64 + 1.0);
            [c[0] + e, c[1] - e * 0.5, c[2] + e * (j as f64 - 1.0)]
        })
        .collect()
}

/// No open hemisphere holds both x and -x: no average exists.
const ILL_POSED: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

/// Three points almost 90 degrees from their average: the fixed-point
/// iteration (A1) contracts slowly, far beyond [`CAP`] iterations, where the
/// tight good sets converge in a few.
const HARD: [[f64; 3]; 3] = [[1.0, 0.0, 0.05], [-0.5, 0.866, 0.05], [-0.5, -0.866, 0.05]];

/// The iteration cap of these runs (with `--algorithm a1`).
const CAP: &str = "12";

fn flags() -> Vec<&'static str> {
    vec![
        "--backend",
        "cpu",
        "--algorithm",
        "a1",
        "--max-iterations",
        CAP,
    ]
}

/// The batch: good sets at 0, 1, 3, 5; ill-posed at 2; hard at 4.
fn sets() -> Vec<Vec<[f64; 3]>> {
    vec![
        good(0),
        good(1),
        ILL_POSED.to_vec(),
        good(2),
        HARD.to_vec(),
        good(3),
    ]
}

const GOOD: [usize; 4] = [0, 1, 3, 5];
const ILL: usize = 2;
const SLOW: usize = 4;

fn json_batch(sets: &[Vec<[f64; 3]>]) -> String {
    let items: Vec<Value> = sets
        .iter()
        .map(|s| serde_json::json!({ "points": s }))
        .collect();
    serde_json::json!({ "batch": items }).to_string()
}

fn good_sets() -> Vec<Vec<[f64; 3]>> {
    let all = sets();
    GOOD.iter().map(|&i| all[i].clone()).collect()
}

/// The rows of an `<f8` NPY output of `cols` columns.
fn f8_rows(path: &Path, cols: usize) -> Vec<Vec<f64>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (head, _) = npy_parts(&bytes, &path.display().to_string());
    assert!(head.contains("'descr': '<f8'"), "{head}");
    let (shape, xs) = npy_decode(&bytes, &path.display().to_string());
    assert_eq!(shape, [xs.len() / cols, cols], "{head}");
    xs.chunks(cols).map(|r| r.to_vec()).collect()
}

/// The message the command gives for each bad set when it is the first
/// failure of a run without the flag (run on the set alone, then located).
fn lone_failure(set: &[[f64; 3]], dir: &Path) -> (i32, String) {
    let input = json_batch(&[set.to_vec()]);
    let mut args = vec!["average", "-"];
    args.extend(flags());
    let r = run_in(&args, &input, dir);
    assert_ne!(r.code, 0, "the set fails on its own: {}", r.stdout);
    let line = r.stderr.trim().to_string();
    (r.code, line)
}

#[test]
fn the_test_sets_are_what_they_claim() {
    let dir = tempfile::tempdir().unwrap();
    // Ill-posed: an input failure (exit 2); hard: no convergence (exit 1).
    let (code, line) = lone_failure(&ILL_POSED, dir.path());
    assert_eq!(code, 2, "{line}");
    assert!(line.contains("open hemisphere"), "{line}");
    let (code, line) = lone_failure(&HARD, dir.path());
    assert_eq!(code, 1, "{line}");
    assert!(line.contains("no convergence"), "{line}");
    // ... and it does converge with room enough (so the cap is the cause).
    let input = json_batch(&[HARD.to_vec()]);
    let r = run_in(
        &[
            "average",
            "-",
            "--backend",
            "cpu",
            "--algorithm",
            "a1",
            "--max-iterations",
            "100000",
        ],
        &input,
        dir.path(),
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    // The good sets converge under the cap.
    let mut args = vec!["average", "-"];
    args.extend(flags());
    let r = run_in(&args, &json_batch(&good_sets()), dir.path());
    assert_eq!(r.code, 0, "{}", r.stderr);
}

/// The failure lines of a keep-going run: the lone runs' messages, with
/// the set's index in the batch in place of `average 0`.
fn expected_lines(dir: &Path, name: &str) -> Vec<String> {
    let relocate = |line: String| {
        line.replacen("average 0", "average {}", 1)
            .replacen("<stdin>", name, 1)
    };
    let (_, ill) = lone_failure(&ILL_POSED, dir);
    let (_, slow) = lone_failure(&HARD, dir);
    vec![
        relocate(ill).replacen("{}", &ILL.to_string(), 1),
        relocate(slow).replacen("{}", &SLOW.to_string(), 1),
    ]
}

fn assert_failure_lines(stderr: &str, expected: &[String], failed: usize, total: usize) {
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), expected.len() + 1, "{stderr}");
    for (l, e) in lines.iter().zip(expected) {
        assert_eq!(l, e);
    }
    assert_eq!(
        lines[expected.len()],
        format!(
            "error: {failed} of {total} averages failed (listed above); the others were written"
        )
    );
}

#[test]
fn json_batch_keeps_going_past_failed_averages() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec!["average", "-", "--keep-going"];
    args.extend(flags());
    let r = run_in(&args, &json_batch(&sets()), dir.path());
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert_failure_lines(&r.stderr, &expected_lines(dir.path(), "<stdin>"), 2, 6);
    let out: Value = serde_json::from_str(&r.stdout).unwrap();
    let avgs = out["averages"].as_array().unwrap();
    assert_eq!(avgs.len(), 6);

    let mut plain = vec!["average", "-"];
    plain.extend(flags());
    let alone = run_in(&plain, &json_batch(&good_sets()), dir.path());
    assert_eq!(alone.code, 0, "{}", alone.stderr);
    let alone: Value = serde_json::from_str(&alone.stdout).unwrap();
    for (k, &i) in GOOD.iter().enumerate() {
        assert_eq!(avgs[i], alone["averages"][k], "average {i}");
        assert!(avgs[i].get("error").is_none());
    }
    assert_eq!(out["backend"], alone["backend"]);
    let lines = expected_lines(dir.path(), "<stdin>");
    for (i, kind, line) in [(ILL, "input", &lines[0]), (SLOW, "runtime", &lines[1])] {
        let a = &avgs[i];
        assert!(a.get("average").is_none(), "{a}");
        assert!(a.get("residual").is_none(), "{a}");
        assert_eq!(a["error"]["kind"], kind, "{a}");
        assert_eq!(
            format!("error: {}", a["error"]["message"].as_str().unwrap()),
            *line
        );
        assert_eq!(a["algorithm"], "a1");
    }
    // No file, no status file on standard output.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn without_the_flag_the_first_failure_stops_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let input = json_batch(&sets());
    std::fs::write(dir.path().join("in.json"), &input).unwrap();
    let expected = expected_lines(dir.path(), "in.json");
    for out in ["A.json", "A.csv", "A.npy"] {
        let mut args = vec!["average", "in.json", "-o", out];
        args.extend(flags());
        let r = run_in(&args, "", dir.path());
        assert_eq!(r.code, 2, "{out}: {}", r.stderr);
        // Exactly the first failure (the ill-posed set), as before.
        assert_eq!(r.stderr.trim(), expected[0], "{out}");
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["in.json"], "{out}");
    }
    // Without the ill-posed set, the slow one stops it with exit 1.
    let mut no_ill = sets();
    no_ill.remove(ILL);
    let mut args = vec!["average", "-"];
    args.extend(flags());
    let r = run_in(&args, &json_batch(&no_ill), dir.path());
    assert_eq!(r.code, 1);
    assert!(
        r.stderr.contains("average 3: no convergence"),
        "{}",
        r.stderr
    );
    assert!(r.stdout.is_empty());
}

/// Without the flag the run stops at the first refused set (the library
/// evaluates nothing after it) and still reports the first failure in
/// input order: a refused set first among many good ones is its lone
/// message, and a set without an average before a refused one (or before
/// one that is not a point set) is that set's message.
#[test]
fn without_the_flag_a_refused_set_stops_the_run_and_an_earlier_failure_wins() {
    let dir = tempfile::tempdir().unwrap();
    let zero = vec![[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let mut args = vec!["average", "-"];
    args.extend(flags());
    let run = |items: Vec<Value>| {
        let r = run_in(
            &args,
            &serde_json::json!({ "batch": items }).to_string(),
            dir.path(),
        );
        assert!(r.stdout.is_empty(), "{}", r.stdout);
        (r.code, r.stderr.trim().to_string())
    };
    let set = |s: &[[f64; 3]]| serde_json::json!({ "points": s });
    let ragged = serde_json::json!({ "points": [[1, 0, 0], [0, 1]] });
    let many = |first: Vec<Value>| -> Vec<Value> {
        first
            .into_iter()
            .chain((0..3000).map(|i| set(&good(i % 4))))
            .collect()
    };
    let (zero_code, zero_line) = lone_failure(&zero, dir.path());
    assert_eq!(zero_code, 2);
    assert!(zero_line.contains("average 0, point 1"), "{zero_line}");
    assert_eq!(run(many(vec![set(&zero)])), (2, zero_line.clone()));
    let lone_ragged = run(vec![ragged.clone()]);
    assert_eq!(lone_ragged.0, 2);
    assert_eq!(run(many(vec![ragged.clone()])), lone_ragged);
    // The set without an average comes first in input order.
    let (ill_code, ill_line) = lone_failure(&ILL_POSED, dir.path());
    let ill_line_1 = ill_line.replace("average 0", "average 1");
    assert_ne!(ill_line_1, ill_line);
    for bad in [set(&zero), ragged] {
        let items = many(vec![set(&good(0)), set(&ILL_POSED), bad]);
        assert_eq!(run(items), (ill_code, ill_line_1.clone()));
    }
}

#[test]
fn npy_and_csv_outputs_mark_failures_in_a_status_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("in.json"), json_batch(&sets())).unwrap();
    std::fs::write(d.join("good.json"), json_batch(&good_sets())).unwrap();
    let expected = expected_lines(d, "in.json");
    let keep = |out: &str| {
        let mut a = vec!["average", "in.json", "--keep-going", "-o", out];
        a.extend(flags());
        let r = run_in(&a, "", d);
        assert_eq!(r.code, 1, "{out}: {}", r.stderr);
        assert_failure_lines(&r.stderr, &expected, 2, 6);
    };
    let alone = |out: &str| {
        let mut a = vec!["average", "good.json", "-o", out];
        a.extend(flags());
        let r = run_in(&a, "", d);
        assert_eq!(r.code, 0, "{out}: {}", r.stderr);
    };
    let want_codes = [0, 0, 2, 0, 1, 0];

    keep("A.npy");
    alone("G.npy");
    assert_eq!(status_codes(&d.join("A.status.npy")), want_codes);
    assert!(
        !d.join("G.status.npy").exists(),
        "no status file without the flag"
    );
    let rows = f8_rows(&d.join("A.npy"), 3);
    let good_rows = f8_rows(&d.join("G.npy"), 3);
    assert_eq!(rows.len(), 6);
    for (k, &i) in GOOD.iter().enumerate() {
        assert_eq!(rows[i], good_rows[k], "row {i}");
    }
    for i in [ILL, SLOW] {
        assert_eq!(rows[i], [0.0; 3], "row {i}: zeros, never NaN");
    }

    // The CSV run writes its own A.status.npy (over the NPY run's).
    std::fs::remove_file(d.join("A.status.npy")).unwrap();
    keep("A.csv");
    alone("G.csv");
    assert_eq!(status_codes(&d.join("A.status.npy")), want_codes);
    let csv = std::fs::read_to_string(d.join("A.csv")).unwrap();
    let good_csv = std::fs::read_to_string(d.join("G.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    let good_lines: Vec<&str> = good_csv.lines().collect();
    assert_eq!(lines[0], good_lines[0], "header");
    assert_eq!(lines.len(), 1 + GOOD.len(), "{csv}");
    for (k, &i) in GOOD.iter().enumerate() {
        let (idx, rest) = lines[1 + k].split_once(',').unwrap();
        let (gidx, grest) = good_lines[1 + k].split_once(',').unwrap();
        assert_eq!(idx, i.to_string());
        assert_eq!(gidx, k.to_string());
        assert_eq!(rest, grest, "average {i}");
    }

    // JSON files get no status file: the "error" objects mark failures.
    std::fs::remove_file(d.join("A.status.npy")).unwrap();
    keep("A.json");
    assert!(!d.join("A.status.npy").exists());
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("A.json")).unwrap()).unwrap();
    assert_eq!(v["averages"][ILL]["error"]["kind"], "input");
    assert_eq!(v["averages"][SLOW]["error"]["kind"], "runtime");
}

#[test]
fn npy_input_keeps_going_on_the_flat_path() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let flat =
        |sets: &[Vec<[f64; 3]>]| -> Vec<f64> { sets.iter().flatten().flatten().copied().collect() };
    npy_write(&d.join("P.npy"), &[6, 3, 3], &flat(&sets()));
    npy_write(&d.join("G.npy"), &[4, 3, 3], &flat(&good_sets()));
    let expected = expected_lines(d, "P.npy");
    for out in ["A.npy", "A.json", "A.csv"] {
        let mut a = vec!["average", "--points", "P.npy", "--keep-going", "-o", out];
        a.extend(flags());
        let r = run_in(&a, "", d);
        assert_eq!(r.code, 1, "{out}: {}", r.stderr);
        assert_failure_lines(&r.stderr, &expected, 2, 6);
    }
    let mut a = vec!["average", "--points", "G.npy", "-o", "B.npy"];
    a.extend(flags());
    assert_eq!(run_in(&a, "", d).code, 0);
    assert_eq!(status_codes(&d.join("A.status.npy")), [0, 0, 2, 0, 1, 0]);
    let rows = f8_rows(&d.join("A.npy"), 3);
    let good_rows = f8_rows(&d.join("B.npy"), 3);
    for (k, &i) in GOOD.iter().enumerate() {
        assert_eq!(rows[i], good_rows[k], "row {i}");
    }
    assert_eq!(rows[ILL], [0.0; 3]);
    assert_eq!(rows[SLOW], [0.0; 3], "the last iterate is not written");
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("A.json")).unwrap()).unwrap();
    assert_eq!(v["averages"][SLOW]["error"]["kind"], "runtime");
    assert_eq!(
        format!(
            "error: {}",
            v["averages"][ILL]["error"]["message"].as_str().unwrap()
        ),
        expected[0]
    );

    // A set the batch refuses outright (a zero point: no direction) is an
    // input failure of that set alone.
    let mut with_zero = sets();
    with_zero[1][2] = [0.0, 0.0, 0.0];
    npy_write(&d.join("Z.npy"), &[6, 3, 3], &flat(&with_zero));
    let mut a = vec![
        "average",
        "--points",
        "Z.npy",
        "--keep-going",
        "-o",
        "Z.npy.out.npy",
    ];
    a.extend(flags());
    let r = run_in(&a, "", d);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(
        r.stderr
            .lines()
            .next()
            .unwrap()
            .contains("Z.npy: average 1, point 2"),
        "{}",
        r.stderr
    );
    assert_eq!(
        status_codes(&d.join("Z.npy.out.status.npy")),
        [0, 2, 2, 0, 1, 0]
    );
    let rows = f8_rows(&d.join("Z.npy.out.npy"), 3);
    for (k, &i) in GOOD.iter().enumerate().filter(|&(_, &i)| i != 1) {
        assert_eq!(rows[i], good_rows[k], "row {i}");
    }
    // Without the flag the zero point stops the run.
    let mut a = vec!["average", "--points", "Z.npy", "-o", "C.npy"];
    a.extend(flags());
    let r = run_in(&a, "", d);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(!d.join("C.npy").exists());
}

#[test]
fn a_batch_with_no_failure_exits_0_with_all_zero_status() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("good.json"), json_batch(&good_sets())).unwrap();
    let mut a = vec!["average", "good.json", "--keep-going", "-o", "A.npy"];
    a.extend(flags());
    let r = run_in(&a, "", d);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stderr.is_empty(), "{}", r.stderr);
    assert_eq!(status_codes(&d.join("A.status.npy")), [0; 4]);
}

#[test]
fn help_documents_keep_going() {
    for cmd in ["average", "eval", "interpolate"] {
        let out = Command::new(BIN).args([cmd, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(help.contains("--keep-going"), "{cmd}");
        assert!(help.contains("S.status.npy"), "{cmd}");
        assert!(help.contains("Exit status 1"), "{cmd}");
    }
}
