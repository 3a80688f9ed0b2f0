//! Hostile inputs against the `sphspline` binary (issue 14): sizes beyond
//! the limits, output paths that are not regular files, interrupted runs,
//! inputs that would be silently mishandled, and the crashes the fuzzers
//! found. Every run must end with exit 0, 1 or 2, never 101 (panic) or 134
//! (abort).

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use cli_support::BIN;

mod cli_support;
use cli_support::{Cli, Run};

/// Runs `args` in `dir` on the CPU backend, feeding `stdin`.
fn run_in(args: &[&str], stdin: &str, dir: &Path) -> Run {
    Cli::cpu().dir(dir).run(args, stdin)
}

fn fails_in(args: &[&str], stdin: &str, dir: &Path, code: i32, needle: &str) -> Run {
    let r = run_in(args, stdin, dir);
    assert_eq!(r.code, code, "{args:?}: stderr {}", r.stderr);
    assert!(
        r.stderr.contains(needle),
        "{args:?}: stderr {:?} lacks {needle:?}",
        r.stderr
    );
    r
}

const CURVE: &str = r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}]}"#;

/// An NPY v1 file of `<f8` with the header's `shape` and `data_bytes` zero bytes.
fn npy(path: &Path, shape: &str, data_bytes: usize) {
    let mut b = cli_support::npy_header("<f8", shape);
    b.extend(vec![0u8; data_bytes]);
    std::fs::write(path, b).unwrap();
}

fn tmp_files(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect()
}

#[test]
fn sizes_beyond_the_limits_are_exit_2_with_the_limit_and_the_figure() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // Was a panic ("capacity overflow", exit 101).
    fails_in(
        &["eval", "-", "--samples", "18446744073709551615"],
        CURVE,
        dir,
        2,
        "--samples: 18446744073709551615 samples is more than the limit of 4294967294",
    );
    // Was an abort allocating 32 TB (exit 134).
    fails_in(
        &["eval", "-", "--samples", "1000000000000"],
        CURVE,
        dir,
        2,
        "1000000000000 samples is more than the limit",
    );
    // Was "at most degree + 1 = 0" (wrapped arithmetic).
    let r = fails_in(
        &["eval", "-", "--degree", "18446744073709551615"],
        CURVE,
        dir,
        2,
        "degree 18446744073709551615 is more than the limit of degree 65536",
    );
    assert!(!r.stderr.contains("= 0"), "{}", r.stderr);
    // The same figures inside the JSON.
    fails_in(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]], "samples": 1000000000000}]}"#,
        dir,
        2,
        "curve 0, \"samples\": 1000000000000 samples is more than the limit",
    );
    // Many curves each under the limit, over it together.
    let cp = r#"{"control_points": [[1, 0, 0], [0, 1, 0]], "samples": 3000000000}"#;
    fails_in(
        &["eval", "-"],
        &format!(r#"{{"curves": [{cp}, {cp}]}}"#),
        dir,
        2,
        "more than 4294967294 samples in all",
    );
    // An NPY header claiming (2^32, 2^32, 3) in a file of 128 bytes: was an abort.
    let big = dir.join("big.npy");
    npy(&big, "(4294967296, 4294967296, 3)", 0);
    fails_in(
        &["eval", "--control-points", "big.npy"],
        "",
        dir,
        2,
        "whose number of values overflows 64 bits",
    );
    // A shape product that fits but exceeds the file: was an abort or a panic.
    npy(&big, "(100000, 100000, 3)", 64);
    fails_in(
        &["interpolate", "--points", "big.npy"],
        "",
        dir,
        2,
        "more than the limit of 2147483648 values",
    );
    npy(&big, "(1000, 1000, 3)", 64);
    fails_in(
        &["average", "--points", "big.npy"],
        "",
        dir,
        2,
        "but the file holds only",
    );
    // Empty axes do not hide a huge row count.
    npy(&big, "(4000000000, 2, 0)", 0);
    fails_in(
        &["average", "--points", "big.npy"],
        "",
        dir,
        2,
        "more than the limit",
    );
}

#[test]
fn outputs_are_checked_before_anything_is_written() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    std::fs::create_dir(dir.join("some_dir")).unwrap();
    // Was: res.json written, then the picture failed.
    fails_in(
        &["eval", "-", "-o", "res.json", "--plot", "some_dir"],
        CURVE,
        dir,
        2,
        "some_dir: is a directory",
    );
    assert!(!dir.join("res.json").exists());
    // Was: the picture written over the result.
    fails_in(
        &["eval", "-", "-o", "same.json", "--plot", "same.json"],
        CURVE,
        dir,
        2,
        "are the same file",
    );
    assert!(!dir.join("same.json").exists());
    // Two spellings of one file, and a symlink beside its target.
    std::os::unix::fs::symlink("real.svg", dir.join("link.svg")).unwrap();
    fails_in(
        &["eval", "-", "-o", "./a.json", "--plot", "a.json"],
        CURVE,
        dir,
        2,
        "are the same file",
    );
    fails_in(
        &[
            "eval", "-", "-o", "r.json", "--plot", "link.svg", "--format", "json",
        ],
        CURVE,
        dir,
        0,
        "",
    );
    fails_in(
        &[
            "eval", "-", "-o", "real.svg", "--format", "json", "--plot", "link.svg",
        ],
        CURVE,
        dir,
        2,
        "are the same file",
    );
    // The NPY companion counts as an output.
    fails_in(
        &["eval", "-", "-o", "S.npy", "--plot", "S.params.npy"],
        CURVE,
        dir,
        2,
        "are the same file",
    );
    // A directory as the output.
    fails_in(&["eval", "-", "-o", "some_dir"], CURVE, dir, 2, "");
    assert!(tmp_files(dir).is_empty(), "{:?}", tmp_files(dir));
}

#[test]
fn symlinks_are_followed_and_devices_and_fifos_written_in_place() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // A symlink: its target gets the result, the link stays a link.
    std::fs::write(dir.join("target.json"), "old").unwrap();
    std::os::unix::fs::symlink("target.json", dir.join("link.json")).unwrap();
    let r = run_in(
        &["eval", "-", "-o", "link.json", "--samples", "3"],
        CURVE,
        dir,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let meta = std::fs::symlink_metadata(dir.join("link.json")).unwrap();
    assert!(meta.file_type().is_symlink(), "the link was replaced");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("target.json")).unwrap()).unwrap();
    assert_eq!(v["curves"][0]["samples"].as_array().unwrap().len(), 3);
    // A dangling symlink: the file is created at its target.
    std::os::unix::fs::symlink("new.json", dir.join("dangling.json")).unwrap();
    let r = run_in(&["eval", "-", "-o", "dangling.json"], CURVE, dir);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(dir.join("new.json").is_file());
    assert!(std::fs::symlink_metadata(dir.join("dangling.json"))
        .unwrap()
        .file_type()
        .is_symlink());
    // A character device is written in place, never replaced.
    let r = run_in(
        &["eval", "-", "-o", "/dev/null", "--format", "csv"],
        CURVE,
        dir,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    // A FIFO: the reader gets the output, the FIFO stays a FIFO.
    let fifo = dir.join("pipe");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let f2 = fifo.clone();
    let reader = std::thread::spawn(move || std::fs::read_to_string(f2).unwrap());
    let r = run_in(
        &[
            "eval",
            "-",
            "-o",
            "pipe",
            "--format",
            "csv",
            "--samples",
            "2",
        ],
        CURVE,
        dir,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let text = reader.join().unwrap();
    assert!(text.starts_with("curve,t,x,y,z\n"), "{text}");
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    assert!(tmp_files(dir).is_empty());
}

#[test]
fn an_interrupted_run_leaves_no_temporary_file() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    for sig in ["INT", "TERM"] {
        let mut child = Command::new(BIN)
            .env("SPHSPLINE_BACKEND", "cpu")
            .args(["eval", "-", "-o", "big.csv", "--samples", "400000000"])
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        child
            .stdin
            .take()
            .unwrap()
            .write_all(CURVE.as_bytes())
            .unwrap();
        // Wait until the temporary file exists (the run is under way).
        let start = std::time::Instant::now();
        while tmp_files(dir).is_empty() {
            assert!(start.elapsed().as_secs() < 60, "no temporary file appeared");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let killed = Command::new("kill")
            .args([&format!("-{sig}"), &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let status = child.wait().unwrap();
        let want = if sig == "INT" { 130 } else { 143 };
        assert_eq!(status.code(), Some(want), "SIG{sig}: {status:?}");
        assert!(tmp_files(dir).is_empty(), "SIG{sig}: {:?}", tmp_files(dir));
        assert!(!dir.join("big.csv").exists());
    }
}

#[test]
fn inputs_that_would_be_mishandled_are_exit_2_with_the_reason() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // Was: the last key won.
    fails_in(
        &["average", "-"],
        r#"{"points": [[1, 0, 0], [0, 1, 0]], "points": [[0, 0, 1]]}"#,
        dir,
        2,
        "duplicate key \"points\"",
    );
    fails_in(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]], "degree": 1, "degree": 2}]}"#,
        dir,
        2,
        "duplicate key \"degree\"",
    );
    // Was: latitude 91 accepted (a point past the pole).
    fails_in(
        &["average", "-", "--latlon"],
        r#"{"points": [[91, 0], [0, 10]]}"#,
        dir,
        2,
        "point 0: latitude 91 lies outside [-90, 90] degrees",
    );
    // The same latitude in an NPY input is located as in a JSON batch,
    // with and without --keep-going (which leaves the flat path for sets
    // the batch refuses, not for places that are not places).
    fails_in(
        &["average", "-", "--latlon"],
        r#"{"batch": [{"points": [[0, 0], [0, 10]]}, {"points": [[91, 0], [0, 10]]}]}"#,
        dir,
        2,
        "average 1, point 0: latitude 91 lies outside [-90, 90] degrees",
    );
    cli_support::npy_write(
        &dir.join("LL.npy"),
        &[2, 2, 2],
        &[0.0, 0.0, 0.0, 10.0, 0.0, 20.0, 91.0, 0.0],
    );
    for extra in [&[][..], &["--keep-going"][..]] {
        let mut args = vec!["average", "--points", "LL.npy", "--latlon"];
        args.extend(extra);
        fails_in(
            &args,
            "",
            dir,
            2,
            "LL.npy: average 1, point 1: latitude 91 lies outside [-90, 90] degrees",
        );
    }
    fails_in(
        &["interpolate", "-", "--latlon"],
        r#"{"curves": [{"points": [[0, 0], [10, Infinity], [0, 40]]}]}"#,
        dir,
        2,
        "point 1: longitude inf is not a finite number",
    );
    // Was: --params ignored beside a JSON input.
    std::fs::write(dir.join("T.npy"), b"not read").unwrap();
    fails_in(
        &["interpolate", "-", "--params", "T.npy"],
        r#"{"curves": [{"points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}]}"#,
        dir,
        2,
        "--params T.npy goes with --points P.npy",
    );
    fails_in(
        &["eval", "-", "--knots", "T.npy"],
        CURVE,
        dir,
        2,
        "--knots K.npy goes with --control-points C.npy",
    );
    fails_in(
        &["average", "-", "--weights", "T.npy"],
        r#"{"points": [[1, 0, 0]]}"#,
        dir,
        2,
        "--weights W.npy goes with --points P.npy",
    );
}

/// Peak memory of a long JSON run written to a file (issue 14: 5 million
/// samples took 2.2 GB). A measurement, not a timed test: run with
/// `cargo test --release --test cli_hardening -- --ignored --nocapture`.
#[test]
#[ignore]
fn streamed_json_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("curve.json");
    std::fs::write(&input, CURVE).unwrap();
    let kb = Cli::cpu().dir(d.path()).peak_rss_kb(
        &["eval", "-", "-o", "s.json", "--samples", "5000000"],
        Some(&input),
    );
    cli_support::check_peak_rss("eval (5,000,000 samples as JSON)", CURVE.len() as u64, kb);
}

#[test]
fn errors_in_the_knots_and_parameters_files_name_those_files() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let f8 = |name: &str, shape: &str, xs: &[f64]| {
        npy(&dir.join(name), shape, 0);
        let mut b = std::fs::read(dir.join(name)).unwrap();
        b.extend(xs.iter().flat_map(|x| x.to_le_bytes()));
        std::fs::write(dir.join(name), b).unwrap();
    };
    f8("C.npy", "(1, 3, 3)", &[1., 0., 0., 0., 1., 0., 0., 0., 1.]);
    f8("K.npy", "(1, 7)", &[0., 0., 0., 0.5, 0.2, 1., 1.]);
    f8("T.npy", "(1, 3)", &[0., 2., 1.]);
    // Was: "C.npy: curve 0: invalid knot vector ...".
    fails_in(
        &[
            "eval",
            "--control-points",
            "C.npy",
            "--knots",
            "K.npy",
            "--degree",
            "2",
        ],
        "",
        dir,
        2,
        "K.npy: curve 0: invalid knot vector",
    );
    fails_in(
        &["interpolate", "--points", "C.npy", "--params", "T.npy"],
        "",
        dir,
        2,
        "T.npy: curve 0, parameter 2: parameters must be finite and strictly increasing",
    );
}

#[test]
fn validate_refuses_inputs_without_an_answer() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    std::fs::write(
        dir.join("anti.json"),
        r#"{"points": [[1, 0, 0], [-1, 0, 0]]}"#,
    )
    .unwrap();
    let mut c = Command::new(BIN);
    let out = c
        .env_remove("SPHSPLINE_BACKEND")
        .args(["validate", "anti.json"])
        .current_dir(dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code().unwrap();
    if code == 1 && err.contains("validate needs a GPU") {
        assert!(
            std::env::var("CI").map_or(true, |v| v.is_empty()),
            "CI is set and there is no GPU adapter: {err}"
        );
        eprintln!("skipped: no GPU adapter ({err})");
        return;
    }
    // Was: PASS (both engines agree that there is no average).
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("do not lie in an open hemisphere"), "{err}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("PASS"));
}

/// Found by the `npy_input` fuzz target: a 202-byte header of nested
/// brackets took npyz's parser 28 seconds (a hang on a hostile file).
#[test]
fn fuzz_regression_npy_header_nesting_is_refused_at_once() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    std::fs::write(
        dir.join("h.npy"),
        include_bytes!("fuzz/regressions/npy_input-timeout-nested-header.npy"),
    )
    .unwrap();
    let start = std::time::Instant::now();
    fails_in(
        &["eval", "--control-points", "h.npy"],
        "",
        dir,
        2,
        "h.npy: the NPY header nests brackets more than 4 deep",
    );
    assert!(start.elapsed().as_secs() < 5, "{:?}", start.elapsed());
}
