//! Peak memory of `average` and `eval` reading large JSON inputs (issue 14
//! item 2, issue 24 item 5): the budget is the input's size plus 512 MiB,
//! for inputs of any size, so each run is made on two inputs, one a tenth
//! of the other, and the peak may grow at most a byte a byte of input
//! ([`cli_support::check_growth`]). `SPHSPLINE_JSON_MB` sets the larger
//! input's size (default 20 MB: seconds; docs/cli.md's figure: 400), with
//! `cargo test --release --test cli json_memory:: -- --nocapture`.
//!
//! `average` reads its JSON in passes, a chunk of sets at a time: checked
//! here in CI for a batch of many small sets, to JSON and to NPY, from a
//! file and from standard input (a file and a pipe). One large set stays
//! ignored (the engine's own working copies, see the test). `eval` reads
//! its JSON in passes too, its curves handed on a chunk at a time: checked
//! here in CI.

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

/// A batch of sets of 2 points, `{"batch": [{"points": [...]}, ...]}`, of
/// about `bytes` bytes, written to `path`; returns the input's size (issue
/// 24 measured 1.97 GB for 281 MB of these, to JSON).
fn batch_input(path: &Path, bytes: u64) -> u64 {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut r = rng(13);
    let mut written = 0u64;
    f.write_all(b"{\"batch\": [").unwrap();
    while written < bytes {
        let sep = if written == 0 { "" } else { ",\n" };
        let set = format!(
            "{sep}{{\"points\": [{}, {}]}}",
            point(&mut r),
            point(&mut r)
        );
        f.write_all(set.as_bytes()).unwrap();
        written += set.len() as u64;
    }
    f.write_all(b"]}\n").unwrap();
    drop(f);
    std::fs::metadata(path).unwrap().len()
}

/// Peak RSS of `average` on the input in `path` piped through `cat`
/// (standard input that is not a file: read through a temporary copy).
fn peak_kb_piped(dir: &Path, path: &Path, out: &str) -> u64 {
    let bin = env!("CARGO_BIN_EXE_sphspline");
    let script = format!(
        "cat '{}' | /usr/bin/time -v '{bin}' average - -o {out} 2>&1 >/dev/null",
        path.display()
    );
    let o = std::process::Command::new("sh")
        .arg("-c")
        .arg(&script)
        .current_dir(dir)
        .env("SPHSPLINE_BACKEND", "cpu")
        .env_remove("SPHSPLINE_CHUNK_SETS")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{script}: {err}");
    err.lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("Maximum resident set size (kbytes): ")
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or_else(|| panic!("no peak in {err}"))
}

/// Runs `average` on inputs from `write` of a tenth of the target size
/// and of the target size, from a file, from standard input redirected
/// from it, and piped, to JSON and to NPY, and checks the growth.
fn check_average(what: &str, write: fn(&Path, u64) -> u64) {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("P.json");
    for out in ["A.json", "A.npy"] {
        let mut runs = Vec::new();
        for bytes in [target_bytes() / 10, target_bytes()] {
            let input = write(&path, bytes);
            let kb = peak_kb(d.path(), &["average", "P.json", "-o", out], None);
            let stdin = peak_kb(d.path(), &["average", "-", "-o", out], Some(&path));
            let piped = peak_kb_piped(d.path(), &path, out);
            runs.push([(input, kb), (input, stdin), (input, piped)]);
        }
        for (k, how) in ["a file", "standard input", "a pipe"].iter().enumerate() {
            check(
                &format!("average ({what}, from {how}, to {out})"),
                runs[0][k],
                runs[1][k],
            );
        }
    }
}

/// A batch of many small sets (the case): read in passes, a chunk
/// of sets at a time, so the peak does not grow with the input.
#[test]
fn average_json_batch_memory_is_bounded() {
    check_average("a batch of sets of 2 points", batch_input);
}

/// One set of many points. Measured with valgrind's massif at the peak
/// of `average` on one set of 300,000 points (19.3 MB of JSON, 64 bytes a
/// point; 2026-12-25): the parsed tree holds the points flat (24 bytes a
/// point, `json::Value`), the batch copies them
/// (`AverageBatch::push_request`, `src/average_list.rs`: 32 bytes a padded
/// point and 8 a weight), the CPU engine copies the set flat again
/// (`cpu::evaluate_average_set`: 24 bytes a point, 28 with the `Vec`'s
/// growth) and the solver keeps two angles a point (`average::solve_with`:
/// 48 bytes a point): 140 bytes a point, about 2.2 bytes a byte of input.
/// The solver's angles alone outgrow a byte a byte of this text with the
/// points held once, so the bound needs `src/average.rs` to average one
/// large set without a per-point cache (and the batch to take the set
/// without a copy). Ignored until then.
#[test]
#[ignore = "one large set costs about 140 bytes a point (64 of JSON): tree, batch copy, engine copy and the solver's per-point angles"]
fn average_json_one_set_memory_is_bounded() {
    check_average("one set", points_input);
}

/// Curves of 4 control points, 4 samples each, to NPY:
/// `{"curves": [{"control_points": [...]}, ...]}`, read in passes and
/// built a chunk at a time (issue 24 item 2; it was parsed whole, about
/// 4 bytes of peak a byte of input). In chunks of 8,192 curves (a chunk
/// costs about a kilobyte a curve, held while it is built and sampled, and
/// the next read ahead), so that the inputs here span several chunks;
/// `SPHSPLINE_CHUNK_CURVES` sets it (the default, 65,536, with
/// `SPHSPLINE_JSON_MB=400`: docs/cli.md's figure).
#[test]
fn eval_json_memory_is_bounded() {
    let chunk = std::env::var("SPHSPLINE_CHUNK_CURVES").unwrap_or_else(|_| "8192".into());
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
        let kb = Cli::cpu()
            .dir(d.path())
            .env("SPHSPLINE_CHUNK_CURVES", &chunk)
            .peak_rss_kb(&["eval", "C.json", "--samples", "4", "-o", "S.npy"], None);
        let samples = std::fs::metadata(d.path().join("S.npy")).unwrap().len();
        assert_eq!(samples, 128 + curves * 4 * 3 * 8, "every sample written");
        runs.push((input, kb));
    }
    check("eval (curves as JSON, to NPY)", runs[0], runs[1]);
}
