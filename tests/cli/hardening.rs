//! Hostile inputs against the `sphspline` binary (issue 14): sizes beyond
//! the limits, output paths that are not regular files, interrupted runs,
//! inputs that would be silently mishandled, and the crashes the fuzzers
//! found. Every run must end with exit 0, 1 or 2, never 101 (panic) or 134
//! (abort).

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use cli_support::BIN;

use crate::cli_support;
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

/// An output FIFO whose reader closes it early: the output asked for was
/// not written whole, so exit 1 naming the output and the broken pipe
/// (issue 24 item 7; was exit 0 with nothing said). Standard output closed
/// early by its reader stays exit 0 (`commands.rs`'s
/// `a_closed_stdout_is_not_an_error`), and a FIFO read to the end exit 0
/// (above).
#[test]
fn an_output_fifo_closed_early_by_its_reader_is_exit_1_with_the_write_error() {
    use std::io::Read;
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let made = Command::new("mkfifo")
        .arg(dir.join("pipe"))
        .status()
        .unwrap();
    assert!(made.success());
    for format in ["json", "csv"] {
        let f2 = dir.join("pipe");
        // Reads a little of the output and closes the FIFO.
        let reader = std::thread::spawn(move || {
            let mut first = [0u8; 16];
            std::fs::File::open(f2)
                .unwrap()
                .read_exact(&mut first)
                .unwrap();
        });
        let r = run_in(
            &[
                "eval",
                "-",
                "-o",
                "pipe",
                "--format",
                format,
                "--samples",
                "1000000",
            ],
            CURVE,
            dir,
        );
        reader.join().unwrap();
        assert_eq!(r.code, 1, "{format}: {}", r.stderr);
        assert!(
            r.stderr
                .contains("pipe: the reader closed it before the output was written whole")
                && r.stderr.contains("Broken pipe"),
            "{format}: {}",
            r.stderr
        );
        assert!(tmp_files(dir).is_empty());
    }
}

/// A key given twice is named where the whole-document parser names it
/// (serde_json's position just before the `:` after the key: the colon's
/// 0-based column on its line) by every reader that reads its JSON in
/// passes (`eval`, `interpolate`, `average`), from a file and from a pipe
/// (issue 24 items 2 and 8: a pass reads through a reader, whose position
/// after a key depended on the white space it had peeked at).
#[test]
fn a_key_given_twice_is_named_where_the_document_parser_names_it() {
    let d = tempfile::tempdir().unwrap();
    for (cmd, text, key) in [
        (
            "eval",
            r#"{"curves": [{"control_points": [[1,0,0]], "a": 1, "a": 2}]}"#,
            "a",
        ),
        (
            "interpolate",
            r#"{"curves": [{"points": [[1,0,0]], "a": 1, "a"   : 2}]}"#,
            "a",
        ),
        (
            "average",
            r#"{"batch": [{"points": [[1,0,0]], "a": 1, "a":2}]}"#,
            "a",
        ),
        (
            "eval",
            "{\"samples\": 2,\n \"curves\": [],\n \"samples\"\n: 3}",
            "samples",
        ),
    ] {
        let second = text.rfind(&format!("\"{key}\"")).unwrap();
        let colon = second + text[second..].find(':').unwrap();
        let line = text[..colon].matches('\n').count() + 1;
        let column = colon - text[..colon].rfind('\n').map_or(0, |i| i + 1);
        std::fs::write(d.path().join("in.json"), text).unwrap();
        let want = format!("invalid JSON at line {line} column {column}: duplicate key \"{key}\"");
        fails_in(&[cmd, "in.json"], "", d.path(), 2, &want);
        fails_in(&[cmd, "-"], text, d.path(), 2, &want);
    }
}

#[test]
fn an_interrupted_run_leaves_no_temporary_file() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    for (sig, want) in [("INT", 130), ("TERM", 143)] {
        let status = interrupt(dir, "big.csv", 1, sig);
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
/// samples took 2.2 GB, 440 bytes a sample; docs/cli.md: 8 MiB peak). The
/// output is streamed, so the peak must not grow with the samples: ten
/// times the samples may cost at most 32 MiB more. `SPHSPLINE_JSON_SAMPLES`
/// sets the larger run's samples (default 500,000, a second; docs/cli.md's
/// figure: 5,000,000), with
/// `cargo test --release --test cli hardening::streamed -- --nocapture`.
#[test]
fn streamed_json_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let input = d.path().join("curve.json");
    std::fs::write(&input, CURVE).unwrap();
    let n = cli_support::knob("SPHSPLINE_JSON_SAMPLES", 500_000);
    let peak = |samples: u64| {
        Cli::cpu().dir(d.path()).peak_rss_kb(
            &[
                "eval",
                "-",
                "-o",
                "s.json",
                "--samples",
                &samples.to_string(),
            ],
            Some(&input),
        )
    };
    let (small, large) = (peak(n / 10), peak(n));
    cli_support::check_peak_rss(
        &format!("eval ({n} samples as JSON)"),
        CURVE.len() as u64,
        large,
    );
    assert!(
        large.saturating_sub(small) < 32 * 1024,
        "{} samples more cost {} kB more",
        n - n / 10,
        large.saturating_sub(small)
    );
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
        include_bytes!("../fuzz/regressions/npy_input-timeout-nested-header.npy"),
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

// ---- Issue 24: the command-line items. ----

#[test]
fn demo_sizes_beyond_the_limit_are_exit_2_before_anything_is_built() {
    let d = tempfile::tempdir().unwrap();
    // Was: 2.8 GB after 20 s, then an abort.
    let start = std::time::Instant::now();
    fails_in(
        &["demo", "--no-plot", "--size", "100000000000"],
        "",
        d.path(),
        2,
        "--size: 100000000000 samples is more than the demo's limit of 100000000 samples",
    );
    fails_in(
        &["demo", "--no-plot", "--size", "18446744073709551615"],
        "",
        d.path(),
        2,
        "more than the demo's limit",
    );
    // fit's count of control points: was an abort allocating 8 TB of knots.
    let five = "[[1, 0, 0], [0.9, 0.4, 0], [0.6, 0.8, 0.1], [0.2, 0.9, 0.3], [0, 0.8, 0.6]]";
    let data = format!(r#"{{"curves": [{{"points": {five}}}]}}"#);
    fails_in(
        &["fit", "-", "--control-points", "1000000000000"],
        &data,
        d.path(),
        2,
        "--control-points: 1000000000000 control points is more than the limit of 1048576",
    );
    fails_in(
        &["fit", "-"],
        &format!(r#"{{"curves": [{{"points": {five}, "control_points": 1e12}}]}}"#),
        d.path(),
        2,
        "curve 0, \"control_points\": 1000000000000 control points is more than the limit",
    );
    assert!(start.elapsed().as_secs() < 10, "{:?}", start.elapsed());
}

/// Writes `data` as an `f8` NPY file of `shape` in `dir`.
fn f8(dir: &Path, name: &str, shape: &[usize], data: &[f64]) {
    cli_support::npy_write(&dir.join(name), shape, data);
}

#[test]
fn an_output_that_is_an_input_is_refused_before_anything_is_written() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let cps = [1., 0., 0., 0., 1., 0., 0., 0., 1.];
    // Was: the companion x.params.npy written over the input.
    f8(dir, "x.params.npy", &[1, 3, 3], &cps);
    let before = std::fs::read(dir.join("x.params.npy")).unwrap();
    let clash = "(an output) and x.params.npy (an input) are the same file";
    fails_in(
        &["eval", "--control-points", "x.params.npy", "-o", "x.npy"],
        "",
        dir,
        2,
        clash,
    );
    // Likewise the status file of --keep-going, for every command.
    f8(dir, "S.status.npy", &[1, 3, 3], &cps);
    for (cmd, flag) in [
        ("eval", "--control-points"),
        ("average", "--points"),
        ("interpolate", "--points"),
        ("fit", "--points"),
    ] {
        let args = [cmd, flag, "S.status.npy", "-o", "S.csv", "--keep-going"];
        fails_in(
            &args,
            "",
            dir,
            2,
            "S.status.npy (an output) and S.status.npy (an input) are the same file",
        );
        // And the companion of fit's NPY output.
        if cmd == "fit" {
            let args = [cmd, flag, "x.params.npy", "-o", "x.npy"];
            fails_in(&args, "", dir, 2, clash);
        }
    }
    // The knots, parameters, weights and times files are inputs too.
    f8(dir, "C.npy", &[1, 3, 3], &cps);
    fails_in(
        &[
            "average",
            "--points",
            "C.npy",
            "--weights",
            "A.npy",
            "-o",
            "A.npy",
        ],
        "",
        dir,
        2,
        "A.npy (an output) and A.npy (an input)",
    );
    // Any spelling, a symlink, a hard link.
    std::os::unix::fs::symlink("C.npy", dir.join("link.npy")).unwrap();
    std::fs::hard_link(dir.join("C.npy"), dir.join("hard.npy")).unwrap();
    for out in ["./C.npy", "link.npy", "hard.npy"] {
        fails_in(
            &["eval", "--control-points", "C.npy", "-o", out],
            "",
            dir,
            2,
            "(an input) are the same file",
        );
        fails_in(
            &[
                "average", "--points", "C.npy", "--format", "json", "-o", out,
            ],
            "",
            dir,
            2,
            "(an input) are the same file",
        );
    }
    // A JSON input, by name or on standard input from the file.
    std::fs::write(dir.join("in.json"), CURVE).unwrap();
    std::fs::create_dir(dir.join("sub")).unwrap();
    for flag in ["-o", "--plot"] {
        fails_in(
            &[
                "eval",
                "in.json",
                flag,
                "sub/../in.json",
                "--format",
                "json",
            ],
            "",
            dir,
            2,
            "sub/../in.json (an output) and in.json (an input) are the same file",
        );
    }
    let out = Command::new("bash")
        .arg("-c")
        .arg(r#"exec "$0" eval - -o in.json < in.json"#)
        .arg(BIN)
        .current_dir(dir)
        .env("SPHSPLINE_BACKEND", "cpu")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("in.json (an output) and standard input"),
        "{err}"
    );
    // Nothing was changed, no temporary file left; distinct files still run.
    assert_eq!(std::fs::read(dir.join("x.params.npy")).unwrap(), before);
    assert_eq!(std::fs::read_to_string(dir.join("in.json")).unwrap(), CURVE);
    assert!(!dir.join("A.npy").exists() && !dir.join("x.npy").exists());
    assert!(tmp_files(dir).is_empty(), "{:?}", tmp_files(dir));
    let r = run_in(
        &["eval", "--control-points", "C.npy", "-o", "y.npy"],
        "",
        dir,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
}

/// Starts `eval` of one curve with 400,000,000 samples to `out` in `dir`,
/// waits until its `files` temporary files exist (the run is under way:
/// two for an NPY output and its companion), sends `sig` (`kill -SIG`),
/// and returns the exit status.
fn interrupt(dir: &Path, out: &str, files: usize, sig: &str) -> std::process::ExitStatus {
    let mut child = Command::new(BIN)
        .env("SPHSPLINE_BACKEND", "cpu")
        .args(["eval", "-", "-o", out, "--samples", "400000000"])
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
    let start = std::time::Instant::now();
    while tmp_files(dir).len() < files {
        assert!(
            start.elapsed().as_secs() < 60,
            "no temporary files appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(200));
    let killed = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    child.wait().unwrap()
}

#[test]
fn every_signal_that_ends_the_run_removes_its_temporary_files() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // Was: .big.npy.XXXX.tmp files left on HUP, QUIT, USR1, ALRM.
    std::fs::write(dir.join("big.npy"), "old samples").unwrap();
    std::fs::write(dir.join("big.params.npy"), "old params").unwrap();
    for (sig, number) in [
        ("HUP", 1),
        ("INT", 2),
        ("QUIT", 3),
        ("USR1", 10),
        ("USR2", 12),
        ("ALRM", 14),
        ("TERM", 15),
    ] {
        let status = interrupt(dir, "big.npy", 2, sig);
        assert_eq!(status.code(), Some(128 + number), "SIG{sig}: {status:?}");
        assert!(tmp_files(dir).is_empty(), "SIG{sig}: {:?}", tmp_files(dir));
        assert_eq!(
            std::fs::read_to_string(dir.join("big.npy")).unwrap(),
            "old samples"
        );
        assert_eq!(
            std::fs::read_to_string(dir.join("big.params.npy")).unwrap(),
            "old params"
        );
    }
    // With no old files, none appear.
    let status = interrupt(dir, "new.npy", 2, "HUP");
    assert_eq!(status.code(), Some(129));
    assert!(!dir.join("new.npy").exists() && !dir.join("new.params.npy").exists());
    assert!(tmp_files(dir).is_empty(), "{:?}", tmp_files(dir));
}

#[test]
fn a_replaced_output_keeps_its_mode_and_a_new_one_gets_the_umask() {
    use std::os::unix::fs::PermissionsExt;
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let mode = |name: &str| {
        std::fs::metadata(dir.join(name))
            .unwrap()
            .permissions()
            .mode()
            & 0o777
    };
    let umask_run = |umask: &str, args: &str| {
        let out = Command::new("bash")
            .arg("-c")
            .arg(format!(r#"umask {umask}; exec "$0" {args}"#))
            .arg(BIN)
            .current_dir(dir)
            .env("SPHSPLINE_BACKEND", "cpu")
            .stdin(Stdio::null())
            .output()
            .unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    std::fs::write(dir.join("in.json"), CURVE).unwrap();
    // Was: m.json of mode 600 left 644, readable by everyone.
    for (m, out) in [(0o600, "m.json"), (0o640, "m.npy"), (0o755, "m.csv")] {
        std::fs::write(dir.join(out), "old").unwrap();
        std::fs::set_permissions(dir.join(out), std::fs::Permissions::from_mode(m)).unwrap();
        umask_run("022", &format!("eval in.json -o {out}"));
        assert_eq!(mode(out), m, "{out}");
        assert_ne!(std::fs::read(dir.join(out)).unwrap(), b"old");
    }
    // A new file (and the new companion beside the kept m.npy) gets the umask's.
    assert_eq!(mode("m.params.npy"), 0o644);
    umask_run("077", "eval in.json -o n.json");
    assert_eq!(mode("n.json"), 0o600);
    umask_run("002", "eval in.json -o o.json");
    assert_eq!(mode("o.json"), 0o664);
}

#[test]
fn an_output_its_user_may_not_write_is_not_replaced() {
    // As root every file is writable: the run is made as nobody, in a
    // folder nobody may write, replacing a file nobody may not.
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o777)).unwrap();
    std::fs::write(dir.join("in.json"), CURVE).unwrap();
    std::fs::write(dir.join("ro.json"), "old").unwrap();
    std::fs::set_permissions(dir.join("ro.json"), std::fs::Permissions::from_mode(0o444)).unwrap();
    let as_root = Command::new("id").arg("-u").output().unwrap();
    let root = String::from_utf8_lossy(&as_root.stdout).trim() == "0";
    let mut c = if root {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=65534", "--regid=65534", "--clear-groups", BIN]);
        c
    } else {
        Command::new(BIN)
    };
    let Ok(out) = c
        .args(["eval", "in.json", "-o", "ro.json"])
        .current_dir(dir)
        .env("SPHSPLINE_BACKEND", "cpu")
        .output()
    else {
        eprintln!("skipped: no setpriv to run as nobody");
        return;
    };
    let err = String::from_utf8_lossy(&out.stderr);
    if root && err.contains("Permission denied") && !err.contains("cannot replace") {
        // The binary or the folder is out of nobody's reach here.
        eprintln!("skipped: nobody cannot run the binary or read its input here ({err})");
        return;
    }
    // Was: replaced (renaming needs only the folder's permission).
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("ro.json: cannot replace the output file: it is not writable"),
        "{err}"
    );
    assert_eq!(std::fs::read_to_string(dir.join("ro.json")).unwrap(), "old");
    assert!(tmp_files(dir).is_empty(), "{:?}", tmp_files(dir));
}

#[test]
fn a_closed_standard_output_or_a_failed_write_is_exit_1_with_a_message() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    std::fs::write(dir.join("in.json"), CURVE).unwrap();
    let shell = |redirect: &str, args: &str| {
        let out = Command::new("bash")
            .arg("-c")
            .arg(format!(r#"exec "$0" {args} {redirect}"#))
            .arg(BIN)
            .current_dir(dir)
            .env("SPHSPLINE_BACKEND", "cpu")
            .stdin(Stdio::null())
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    // Was: exit 0 with nothing written.
    for args in [
        "eval in.json",
        "eval in.json --format csv",
        "info",
        "demo --quick --no-plot",
    ] {
        let (code, err) = shell(">&-", args);
        assert_eq!(code, Some(1), "{args}: {err}");
        assert!(err.contains("standard output is closed"), "{args}: {err}");
    }
    // Discarding the output on purpose is fine.
    let (code, err) = shell(">/dev/null", "eval in.json");
    assert_eq!(code, Some(0), "{err}");
    // A full device.
    let (code, err) = shell(">/dev/full", "eval in.json");
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("standard output: No space left on device"),
        "{err}"
    );
}

#[test]
fn messages_say_what_is_wrong_at_the_right_item() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let five = "[[1, 0, 0], [0.9, 0.4, 0], [0.6, 0.8, 0.1], [0.2, 0.9, 0.3], [0, 0.8, 0.6]]";
    // Was: "parameters must be finite and strictly increasing" (they are).
    let r = fails_in(
        &["interpolate", "-"],
        r#"{"curves": [{"points": [[1, 0, 0], [0, 1, 0], [0, 0.6, 0.8]], "params": [0, 1, 1e300]}]}"#,
        dir,
        2,
        "curve 0: invalid parameter: the parameters are too unevenly spaced to interpolate",
    );
    assert!(r.stderr.contains("they span 1e300"), "{}", r.stderr);
    assert!(!r.stderr.contains("strictly increasing"), "{}", r.stderr);
    // Was: "invalid knot vector: knot 1: not a finite number".
    fails_in(
        &["interpolate", "-"],
        r#"{"curves": [{"points": [[1, 0, 0], [0, 1, 0], [0, 0.6, 0.8]], "degree": 0}]}"#,
        dir,
        2,
        "curve 0: invalid parameter: interpolation needs degree 1 or more",
    );
    // Was: got "N".
    fails_in(
        &["fit", "-"],
        &format!(r#"{{"curves": [{{"points": {five}, "smoothing": NaN}}]}}"#),
        dir,
        2,
        "curve 0, \"smoothing\": expected \"auto\" or a finite number >= 0, got NaN",
    );
    // A string is still quoted as given.
    fails_in(
        &["fit", "-"],
        &format!(r#"{{"curves": [{{"points": {five}, "smoothing": "lots"}}]}}"#),
        dir,
        2,
        "got \"lots\"",
    );
    // Was: "no points were given".
    let r = fails_in(
        &["fit", "-"],
        &format!(r#"{{"curves": [{{"points": {five}, "control_points": 0}}]}}"#),
        dir,
        2,
        "curve 0, \"control_points\": 0 control points: a curve needs at least one",
    );
    assert!(!r.stderr.contains("no points"), "{}", r.stderr);
    // Was: "expected a non-negative integer, found 1000000000000.0".
    fails_in(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]]}], "samples": 1e12}"#,
        dir,
        2,
        "\"samples\": 1000000000000 samples is more than the limit of 4294967294 samples",
    );
    fails_in(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]]}], "samples": 1e30}"#,
        dir,
        2,
        "\"samples\": 1e+30 is more than any limit of the command",
    );
    fails_in(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]]}], "samples": 2.5}"#,
        dir,
        2,
        "\"samples\": expected a non-negative integer, found 2.5",
    );
    // A whole number written as a float is that number.
    let r = run_in(
        &["eval", "-"],
        r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]]}], "samples": 3e0}"#,
        dir,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(
        r.json()["curves"][0]["samples"].as_array().unwrap().len(),
        3
    );
    // Was: "expected value" at line 1 column 1.
    let r = run_in(
        &["average", "-"],
        "\u{feff}{\"points\": [[1, 0, 0], [0, 1, 0]]}",
        dir,
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let want = std::f64::consts::FRAC_1_SQRT_2;
    let avg = &r.json()["average"];
    assert!((avg[0].as_f64().unwrap() - want).abs() < 1e-15, "{avg}");
    assert!((avg[1].as_f64().unwrap() - want).abs() < 1e-15, "{avg}");
    // Was: errors in W.npy and T.npy named P.npy and Y.npy.
    f8(
        dir,
        "P.npy",
        &[1, 3, 3],
        &[1., 0., 0., 0., 1., 0., 0., 0., 1.],
    );
    f8(dir, "W.npy", &[1, 3], &[1., -1., 1.]);
    for extra in [&[][..], &["--keep-going"][..]] {
        let mut args = vec!["average", "--points", "P.npy", "--weights", "W.npy"];
        args.extend(extra);
        let code = if extra.is_empty() { 2 } else { 1 };
        fails_in(
            &args,
            "",
            dir,
            code,
            "W.npy: average 0, weight 1: negative (-1); weights must be >= 0",
        );
    }
    let ys: Vec<f64> = (0..8)
        .flat_map(|i| {
            let a = f64::from(i) * 0.2;
            [a.cos(), a.sin(), 0.1 * (3.0 * a).sin()]
        })
        .collect();
    f8(dir, "Y.npy", &[8, 3], &ys);
    f8(dir, "T.npy", &[8], &[0., 1., 2., 3., 2., 5., 6., 7.]);
    f8(dir, "FW.npy", &[8], &[1., 1., 1., -1., 1., 1., 1., 1.]);
    fails_in(
        &[
            "fit",
            "--points",
            "Y.npy",
            "--times",
            "T.npy",
            "--control-points",
            "4",
        ],
        "",
        dir,
        2,
        "T.npy: curve 0: time 4 (2) is less than time 3 (3)",
    );
    fails_in(
        &[
            "fit",
            "--points",
            "Y.npy",
            "--weights",
            "FW.npy",
            "--control-points",
            "4",
        ],
        "",
        dir,
        2,
        "FW.npy: curve 0, weight 3: negative (-1)",
    );
}

#[test]
fn average_without_keep_going_reports_the_first_failure_in_input_order() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    // Set 2 has no average (antipodal points); set 4, which the batch
    // refuses before evaluating anything, has a zero point.
    let ok = [1., 0., 0., 0., 1., 0.];
    let mut data = Vec::new();
    for set in [
        &ok[..],
        &ok,
        &[1., 0., 0., -1., 0., 0.],
        &ok,
        &[0., 0., 0., 0., 1., 0.],
    ] {
        data.extend_from_slice(set);
    }
    f8(dir, "P.npy", &[5, 2, 3], &data);
    // Was: "P.npy: average 4, point 0: zero-length vector".
    for out in [&[][..], &["-o", "A.npy"][..]] {
        let mut args = vec!["average", "--points", "P.npy"];
        args.extend(out);
        let r = fails_in(&args, "", dir, 2, "P.npy: average 2: points do not lie");
        assert!(!r.stderr.contains("average 4"), "{}", r.stderr);
    }
    let json = r#"{"batch": [{"points": [[1, 0, 0], [0, 1, 0]]}, {"points": [[1, 0, 0], [0, 1, 0]]},
        {"points": [[1, 0, 0], [-1, 0, 0]]}, {"points": [[1, 0, 0], [0, 1, 0]]},
        {"points": [[0, 0, 0], [0, 1, 0]]}]}"#;
    let r = fails_in(
        &["average", "-"],
        json,
        dir,
        2,
        "<stdin>: average 2: points do not lie",
    );
    assert!(!r.stderr.contains("average 4"), "{}", r.stderr);
}
