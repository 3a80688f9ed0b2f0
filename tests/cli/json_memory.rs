//! Peak memory of `average` and `eval` reading large JSON inputs (issue 14
//! item 2, issue 24 item 5): the budget is the input's size plus 512 MiB,
//! for inputs of any size, so each run is made on two inputs, one a tenth
//! of the other, and the peak may grow at most a byte a byte of input
//! ([`cli_support::check_growth`]). `SPHSPLINE_JSON_MB` sets the larger
//! input's size (default 20 MB: seconds; docs/cli.md's figure: 400).
//!
//! Ignored: both commands hold several bytes a byte of JSON input today
//! (the parsed tree, the sets, the batch and the results at once), so the
//! check fails; run with
//! `cargo test --release --test cli json_memory:: -- --ignored --nocapture`.

use std::io::Write;
use std::path::Path;

use rand::Rng;
use sphspline::random::rng;

use crate::cli_support;
use cli_support::{check_growth as check, Cli};

fn target_bytes() -> u64 {
    cli_support::knob("SPHSPLINE_JSON_MB", 20) * 1_000_000
}

/// A unit vector within about 30 degrees of the north pole, each coordinate
/// written with all its digits (as `json.dump` of NumPy data would).
fn point(r: &mut impl Rng) -> String {
    let (x, y): (f64, f64) = (r.random_range(-0.5..0.5), r.random_range(-0.5..0.5));
    let n = (x * x + y * y + 1.0).sqrt();
    format!("[{:?}, {:?}, {:?}]", x / n, y / n, 1.0 / n)
}

/// Runs `args` in `dir` on the CPU backend under `/usr/bin/time -v`,
/// standard input from the file `stdin` when given; the peak RSS in kB.
fn peak_kb(dir: &Path, args: &[&str], stdin: Option<&Path>) -> u64 {
    Cli::cpu().dir(dir).peak_rss_kb(args, stdin)
}

/// One average of as many points as fill `bytes` of input:
/// `{"points": [...]}`, written to `path`; returns the input's size.
fn points_input(path: &Path, bytes: u64) -> u64 {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut r = rng(11);
    let mut written = 0u64;
    f.write_all(b"{\"points\": [").unwrap();
    while written < bytes {
        let p = point(&mut r);
        let sep = if written == 0 { "" } else { ", " };
        write!(f, "{sep}{p}").unwrap();
        written += (sep.len() + p.len()) as u64;
    }
    f.write_all(b"]}\n").unwrap();
    drop(f);
    std::fs::metadata(path).unwrap().len()
}

#[test]
#[ignore = "fails today: average holds several bytes a byte of JSON input"]
fn average_json_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("P.json");
    let mut runs = Vec::new();
    for bytes in [target_bytes() / 10, target_bytes()] {
        let input = points_input(&path, bytes);
        let kb = peak_kb(d.path(), &["average", "P.json", "-o", "A.json"], None);
        // The same input on standard input, redirected from the file.
        let stdin = peak_kb(d.path(), &["average", "-", "-o", "A.json"], Some(&path));
        runs.push(((input, kb), (input, stdin)));
    }
    check("average", runs[0].0, runs[1].0);
    check("average (standard input)", runs[0].1, runs[1].1);
}

/// Curves of 4 control points, 4 samples each, to NPY:
/// `{"curves": [{"control_points": [...]}, ...]}`.
#[test]
#[ignore = "fails today: eval holds more than a byte a byte of JSON input"]
fn eval_json_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("C.json");
    let mut runs = Vec::new();
    for bytes in [target_bytes() / 10, target_bytes()] {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut r = rng(12);
        let mut written = 0u64;
        let mut curves = 0u64;
        f.write_all(b"{\"curves\": [").unwrap();
        while written < bytes {
            let pts: Vec<String> = (0..4).map(|_| point(&mut r)).collect();
            let sep = if curves == 0 { "" } else { ",\n" };
            let c = format!("{sep}{{\"control_points\": [{}]}}", pts.join(", "));
            f.write_all(c.as_bytes()).unwrap();
            written += c.len() as u64;
            curves += 1;
        }
        f.write_all(b"]}\n").unwrap();
        drop(f);
        let input = std::fs::metadata(&path).unwrap().len();
        let kb = peak_kb(
            d.path(),
            &["eval", "C.json", "--samples", "4", "-o", "S.npy"],
            None,
        );
        let samples = std::fs::metadata(d.path().join("S.npy")).unwrap().len();
        assert_eq!(samples, 128 + curves * 4 * 3 * 8, "every sample written");
        runs.push((input, kb));
    }
    check("eval (curves as JSON, to NPY)", runs[0], runs[1]);
}
