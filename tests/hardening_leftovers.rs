//! Issue 14 leftovers: flags that would be ignored beside a JSON input
//! (`fit --times`, `fit --weights`), and sizes computed from a library
//! caller's degree and control-point count (`n + k + 1` and `k + 1`, which
//! wrapped for huge degrees and gave wrong messages or an index panic).

use std::io::Write;
use std::process::{Command, Stdio};

use proptest::prelude::*;
use sphspline::{Error, KnotVector};

const BIN: &str = env!("CARGO_BIN_EXE_sphspline");

/// Exit code and standard error of `sphspline args` with `stdin`, in `dir`.
fn run_in(args: &[&str], stdin: &str, dir: &std::path::Path) -> (i32, String) {
    let mut child = Command::new(BIN)
        .env("SPHSPLINE_BACKEND", "cpu")
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn sphspline");
    let mut input = child.stdin.take().unwrap();
    let text = stdin.to_string();
    let w = std::thread::spawn(move || {
        let _ = input.write_all(text.as_bytes());
    });
    let out = child.wait_with_output().unwrap();
    w.join().unwrap();
    let code = out.status.code().expect("exited normally");
    (code, String::from_utf8_lossy(&out.stderr).into_owned())
}

const FIT: &str = r#"{"curves": [{"points": [[1, 0, 0], [0.8, 0.6, 0.05], [0.3, 0.95, -0.02],
    [0, 1, 0.1], [-0.4, 0.9, 0.2]], "control_points": 4}]}"#;

#[test]
fn fit_times_and_weights_beside_a_json_input_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("in.json"), FIT).unwrap();
    // The files need not exist: the flags are refused before anything is read.
    for (flag, file) in [("--times", "T.npy"), ("--weights", "W.npy")] {
        for input in ["in.json", "-"] {
            let (code, err) = run_in(
                &["fit", input, flag, file, "--samples", "3", "-o", "out.json"],
                FIT,
                d,
            );
            assert_eq!(code, 2, "{flag} beside {input}: {err}");
            assert!(
                err.contains(&format!("{flag} {file} goes with --points Y.npy"))
                    && err.contains("would be ignored"),
                "{flag}: {err}"
            );
            assert!(!d.join("out.json").exists());
        }
    }
    // Without them the same run succeeds (so the flag is what was refused).
    let (code, err) = run_in(
        &["fit", "in.json", "--samples", "3", "-o", "out.json"],
        "",
        d,
    );
    assert_eq!(code, 0, "{err}");
}

/// Regression: `KnotVector::new(_, usize::MAX, 5)` said "at most degree + 1
/// = 0 allowed" (the count wrapped), and `KnotVector::new(_, 1, usize::MAX)`
/// indexed past its knots (the count `n + k + 1` wrapped to 1).
#[test]
fn huge_degrees_and_counts_are_errors_with_the_true_figures() {
    let e = KnotVector::new(vec![0.0, 0.0, 0.5, 1.0, 1.0], usize::MAX, 5).unwrap_err();
    assert_eq!(
        e.to_string(),
        Error::InvalidParameter(format!(
            "degree {} needs at least 18446744073709551616 control points, got 5",
            usize::MAX
        ))
        .to_string()
    );
    let e = KnotVector::new(vec![0.0], 1, usize::MAX).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e}");
    let m = e.to_string();
    assert!(m.contains("18446744073709551617 knots"), "{m}");
    let e = KnotVector::clamped_uniform(3, usize::MAX).unwrap_err();
    assert!(e.to_string().contains("18446744073709551616"), "{e}");
    let e = KnotVector::periodic(&[0.0, 0.5, 1.0], usize::MAX).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e}");
    assert!(KnotVector::periodic_uniform(4, usize::MAX).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Any degree and control-point count, near `usize::MAX` included: an
    /// error or a valid knot vector, never a panic or a huge allocation,
    /// and "needs at least" figures that are `degree + 1` exactly.
    #[test]
    fn knot_vectors_of_any_size_are_checked_without_overflow(
        degree in prop_oneof![0usize..8, (usize::MAX - 4)..=usize::MAX, any::<usize>()],
        count in prop_oneof![0usize..12, (usize::MAX - 4)..=usize::MAX, any::<usize>()],
        len in 0usize..24,
    ) {
        let knots: Vec<f64> = (0..len).map(|i| i as f64).collect();
        match KnotVector::new(knots, degree, count) {
            Ok(kv) => {
                prop_assert_eq!(kv.knots().len(), len);
                prop_assert_eq!(kv.knots().len() as u128, count as u128 + degree as u128 + 1);
            }
            Err(e) => {
                let m = e.to_string();
                if count > 0 && degree >= count {
                    let want = format!("needs at least {} control points", degree as u128 + 1);
                    prop_assert!(m.contains(&want), "{}", m);
                }
                prop_assert!(!m.contains("degree + 1 = 0"), "{}", m);
            }
        }
        // clamped_uniform allocates count + degree + 1 knots: only for
        // counts a test can hold.
        if count <= 64 {
            match KnotVector::clamped_uniform(count, degree) {
                Ok(kv) => prop_assert_eq!(kv.knots().len(), count + degree + 1),
                Err(e) => prop_assert!(count == 0 || degree >= count, "{}", e),
            }
        }
    }
}
