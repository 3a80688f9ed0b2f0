//! Peak memory of `average` and `eval` reading large JSON inputs (issue 14
//! item 2): the budget is the input's size plus 512 MiB. Measurements, not
//! timed tests: run with
//! `cargo test --release --test cli_json_memory -- --ignored --nocapture`
//! (`SPHSPLINE_JSON_MB` sets the input's size, default 100 MB).

use std::io::Write;
use std::path::Path;

use rand::Rng;
use sphspline::random::rng;

mod cli_support;
use cli_support::{check_peak_rss as check, Cli};

fn target_bytes() -> u64 {
    std::env::var("SPHSPLINE_JSON_MB")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(100)
        * 1_000_000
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

/// One average of as many points as fill the input: `{"points": [...]}`.
#[test]
#[ignore]
fn average_json_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("P.json");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut r = rng(11);
    let mut written = 0u64;
    f.write_all(b"{\"points\": [").unwrap();
    while written < target_bytes() {
        let p = point(&mut r);
        let sep = if written == 0 { "" } else { ", " };
        write!(f, "{sep}{p}").unwrap();
        written += (sep.len() + p.len()) as u64;
    }
    f.write_all(b"]}\n").unwrap();
    drop(f);
    let input = std::fs::metadata(&path).unwrap().len();
    let kb = peak_kb(d.path(), &["average", "P.json", "-o", "A.json"], None);
    check("average", input, kb);
    // The same input on standard input, redirected from the file.
    let kb = peak_kb(d.path(), &["average", "-", "-o", "A.json"], Some(&path));
    check("average (standard input)", input, kb);
}

/// Curves of 4 control points, 4 samples each, to NPY:
/// `{"curves": [{"control_points": [...]}, ...]}`.
#[test]
#[ignore]
fn eval_json_memory_is_bounded() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("C.json");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut r = rng(12);
    let mut written = 0u64;
    let mut curves = 0u64;
    f.write_all(b"{\"curves\": [").unwrap();
    while written < target_bytes() {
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
    check(&format!("eval ({curves} curves)"), input, kb);
}
