//! Atomic writes of the `sphspline` binary, tested by failures that happen
//! after the temporary file exists: the process runs with a file-size limit
//! (`ulimit -f`) and `SIGXFSZ` at its default action (which ends the
//! process): the binary ignores it itself (issue 24), so a write past the
//! limit fails with `EFBIG` part-way, as on a full disk, and is reported. Whatever fails (a streamed NPY file,
//! its companion, a JSON result, the picture), the old files stay as they
//! were, no new file appears, and no temporary file is left behind; with
//! room enough the same runs succeed (so the limit is what broke them).

#![cfg(unix)]

use std::path::Path;
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_sphspline");

/// Exit code and standard error of `sphspline args` run in `dir` with
/// `input` on standard input, files limited to `limit_kib` KiB (`None`: no
/// limit).
fn run(dir: &Path, args: &[&str], input: &str, limit_kib: Option<u64>) -> (i32, String) {
    let limit = limit_kib.map_or("unlimited".to_string(), |k| k.to_string());
    let mut child = Command::new("bash")
        .arg("-c")
        .arg(r#"trap - XFSZ; ulimit -f "$1" || exit 99; shift; exec "$@""#)
        .arg("bash")
        .arg(limit)
        .arg(BIN)
        .args(args)
        .current_dir(dir)
        .env("SPHSPLINE_BACKEND", "cpu")
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bash runs");
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(input.as_bytes()).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    let code = out.status.code().unwrap_or_else(|| {
        panic!(
            "{args:?}: killed by a signal ({:?}), SIGXFSZ not ignored?\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert_ne!(code, 99, "ulimit -f failed");
    (code, String::from_utf8_lossy(&out.stderr).into_owned())
}

/// The files in `dir` with their contents, sorted by name.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn names(snap: &[(String, Vec<u8>)]) -> Vec<&str> {
    snap.iter().map(|(n, _)| n.as_str()).collect()
}

/// A batch of `curves` curves on S^2 with `samples` samples each.
fn curves_input(curves: usize, samples: usize) -> String {
    let mut cs = Vec::new();
    for i in 0..curves {
        let a = i as f64 * 0.01;
        cs.push(format!(
            r#"{{"control_points": [[1, {a}, 0], [0.6, 0.8, 0.1], [0.1, 0.9, 0.5], [0, 0.5, 1]]}}"#
        ));
    }
    format!(r#"{{"curves": [{}], "samples": {samples}}}"#, cs.join(", "))
}

/// Runs `args` with the limit and checks that it failed with exit 1 naming
/// a write error and left `dir` exactly as it was; then runs it without
/// the limit and checks that it succeeded and changed the files.
fn assert_atomic(dir: &Path, args: &[&str], input: &str, limit_kib: u64) {
    let before = snapshot(dir);
    let (code, stderr) = run(dir, args, input, Some(limit_kib));
    assert_eq!(
        code, 1,
        "{args:?} under a {limit_kib} KiB limit: exit {code}\n{stderr}"
    );
    assert!(
        stderr.contains("File too large") || stderr.contains("cannot write"),
        "{args:?}: the message should name the write failure:\n{stderr}"
    );
    let after = snapshot(dir);
    assert_eq!(
        names(&after),
        names(&before),
        "{args:?}: files changed (temporary files left, or outputs created)\n{stderr}"
    );
    assert!(
        after == before,
        "{args:?}: an old file was changed\n{stderr}"
    );
    let (code, stderr) = run(dir, args, input, None);
    assert_eq!(code, 0, "{args:?} without a limit: exit {code}\n{stderr}");
    assert!(
        snapshot(dir) != before,
        "{args:?}: the successful run wrote nothing"
    );
}

#[test]
fn a_streamed_npy_output_failing_part_way_keeps_the_old_files() {
    // 80,000 samples, about 1.9 MB of points and 1.3 MB of parameters,
    // more than the 1 MiB write buffer: streamed out while the evaluation
    // runs, the write fails part-way, after the temporary files exist and
    // have grown to the limit.
    let dir = tempfile::tempdir().unwrap();
    let input = curves_input(20, 4000);
    std::fs::write(dir.path().join("in.json"), &input).unwrap();
    std::fs::write(dir.path().join("out.npy"), b"old samples").unwrap();
    std::fs::write(dir.path().join("out.params.npy"), b"old params").unwrap();
    assert_atomic(dir.path(), &["eval", "in.json", "-o", "out.npy"], "", 64);
    // With no old files at all, none appear.
    std::fs::remove_file(dir.path().join("out.npy")).unwrap();
    std::fs::remove_file(dir.path().join("out.params.npy")).unwrap();
    assert_atomic(dir.path(), &["eval", "in.json", "-o", "out.npy"], "", 64);
}

#[test]
fn a_json_or_csv_output_failing_part_way_keeps_the_old_file() {
    // The text (over 1 MiB) fails inside the write, after the temporary file exists.
    let dir = tempfile::tempdir().unwrap();
    let input = curves_input(20, 4000);
    std::fs::write(dir.path().join("in.json"), &input).unwrap();
    for out in ["out.json", "out.csv"] {
        std::fs::write(dir.path().join(out), b"old").unwrap();
        assert_atomic(dir.path(), &["eval", "in.json", "-o", out], "", 64);
    }
}

#[test]
fn a_picture_that_cannot_be_written_keeps_the_old_result_and_picture() {
    // A small result (well under the limit) and a picture over it: the
    // picture fails after its temporary file exists, and the result, whose
    // own write succeeded, must not appear either (all or nothing).
    let dir = tempfile::tempdir().unwrap();
    let input = curves_input(3, 5);
    std::fs::write(dir.path().join("in.json"), &input).unwrap();
    let (code, stderr) = run(
        dir.path(),
        &["eval", "in.json", "-o", "probe.json", "--plot", "probe.svg"],
        "",
        None,
    );
    assert_eq!(code, 0, "{stderr}");
    let result_len = std::fs::metadata(dir.path().join("probe.json"))
        .unwrap()
        .len();
    let svg_len = std::fs::metadata(dir.path().join("probe.svg"))
        .unwrap()
        .len();
    std::fs::remove_file(dir.path().join("probe.json")).unwrap();
    std::fs::remove_file(dir.path().join("probe.svg")).unwrap();
    let limit = 2 * result_len / 1024 + 2;
    assert!(
        svg_len > 1024 * (limit + 2),
        "test construction: picture {svg_len} B, result {result_len} B, limit {limit} KiB"
    );
    for old in [true, false] {
        if old {
            std::fs::write(dir.path().join("res.json"), b"old result").unwrap();
            std::fs::write(dir.path().join("pic.svg"), b"old picture").unwrap();
        } else {
            let _ = std::fs::remove_file(dir.path().join("res.json"));
            let _ = std::fs::remove_file(dir.path().join("pic.svg"));
        }
        assert_atomic(
            dir.path(),
            &["eval", "in.json", "-o", "res.json", "--plot", "pic.svg"],
            "",
            limit,
        );
    }
}

#[test]
fn standard_output_past_the_file_size_limit_is_a_reported_write_error() {
    // Standard output redirected to a file by the shell, under the limit:
    // was killed by SIGXFSZ (exit 153, nothing said).
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("in.json"), curves_input(20, 4000)).unwrap();
    let out = Command::new("bash")
        .arg("-c")
        .arg(r#"trap - XFSZ; ulimit -f 64 || exit 99; exec "$0" eval in.json > out.json"#)
        .arg(BIN)
        .current_dir(dir.path())
        .env("SPHSPLINE_BACKEND", "cpu")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{:?}: {stderr}", out.status);
    assert!(
        stderr.contains("standard output") && stderr.contains("File too large"),
        "{stderr}"
    );
}
