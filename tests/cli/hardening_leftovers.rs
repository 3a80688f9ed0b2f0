//! Issue 14 leftovers: flags that would be ignored beside a JSON input
//! (`fit --times`, `fit --weights`), and sizes computed from a library
//! caller's degree and control-point count (`n + k + 1` and `k + 1`, which
//! wrapped for huge degrees and gave wrong messages or an index panic).

use proptest::prelude::*;
use sphspline::{Error, Iteration, KnotVector, Policy};

use crate::cli_support;
use cli_support::Cli;

/// Exit code and standard error of `sphspline args` with `stdin`, in `dir`,
/// on the CPU backend.
fn run_in(args: &[&str], stdin: &str, dir: &std::path::Path) -> (i32, String) {
    let r = Cli::cpu().dir(dir).run(args, stdin);
    (r.code, r.stderr)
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

/// `--precision` beside `--backend cpu` would be ignored (the CPU computes
/// in f64 whatever it says): refused on every command that takes it, before
/// anything is read or written; with `--backend auto` it is taken.
#[test]
fn precision_beside_backend_cpu_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let avg = r#"{"points": [[1, 0, 0], [0, 1, 0]]}"#;
    let curve = r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0]]}]}"#;
    let interp = r#"{"curves": [{"points": [[1, 0, 0], [0.6, 0.8, 0], [0, 1, 0]]}]}"#;
    for (cmd, input) in [
        ("average", avg),
        ("eval", curve),
        ("interpolate", interp),
        ("fit", FIT),
    ] {
        for p in ["f32", "f64"] {
            let args = [
                cmd,
                "-",
                "--backend",
                "cpu",
                "--precision",
                p,
                "-o",
                "out.json",
            ];
            let (code, err) = run_in(&args, input, d);
            assert_eq!(code, 2, "{cmd} --precision {p}: {err}");
            assert!(
                err.contains("--precision") && err.contains("would be ignored"),
                "{cmd}: {err}"
            );
            assert!(!d.join("out.json").exists(), "{cmd}");
        }
        // The same run without the flag, or with the backend left to auto
        // (this machine may have no GPU: then auto runs on the CPU), succeeds.
        let (code, err) = run_in(&[cmd, "-", "--backend", "cpu", "-o", "out.json"], input, d);
        assert_eq!(code, 0, "{cmd}: {err}");
        let (code, err) = run_in(
            &[cmd, "-", "--precision", "f64", "-o", "out.json"],
            input,
            d,
        );
        assert_eq!(code, 0, "{cmd} --precision f64 (auto): {err}");
        std::fs::remove_file(d.join("out.json")).unwrap();
    }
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

/// The limit of one storage buffer binding of the adapter `--backend auto`
/// would use, from `sphspline info --format json`; `None` (after saying
/// so, or failing under CI) without an adapter.
fn binding_limit() -> Option<u64> {
    let v = Cli::default_backend()
        .run(&["info", "--format", "json"], "")
        .ok()
        .json();
    let used = v["adapters"]
        .as_array()
        .and_then(|a| a.iter().find(|ad| ad["used"] == "yes"));
    match used {
        Some(ad) => ad["limits"]["max_storage_buffer_binding_size"].as_u64(),
        None => {
            sphspline::gpu::skip_gpu_test("`sphspline info` lists no adapter in use");
            None
        }
    }
}

/// Issue 14 item 3, after issue 24 item 5: an input whose points are beyond
/// the GPU's limit for one storage buffer binding (128 MiB on lavapipe:
/// 65,536 sets of 129 points, 16 bytes each on the GPU) was one batch,
/// which `--backend auto` handed to the CPU and `--backend gpu` refused.
/// The command now reads NPY sets a chunk of 2^20 points at a time, so
/// each batch fits one binding: `--backend gpu` and `--backend auto` (at
/// its threshold, 65,536 sets) average it on the GPU without a note, every
/// average within the documented 1e-6 rad of `--backend cpu`'s. (The
/// hand-over of a batch beyond the limits is the library's, tested below.)
#[test]
fn a_batch_beyond_the_gpu_binding_limit_runs_on_the_gpu_in_chunks() {
    let Some(limit) = binding_limit() else {
        return;
    };
    let m = 65_536u64; // --backend auto's threshold for the GPU
    let n = limit / (m * 16) + 1;
    let bytes = m * n * 3 * 4;
    if bytes > 512 << 20 {
        eprintln!(
            "SKIPPED: this adapter's binding limit ({limit} bytes) needs a {bytes}-byte input"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // P.npy: f4, [m, n, 3], each set within 0.1 rad of its own centre.
    let mut b = cli_support::npy_header("<f4", &format!("({m}, {n}, 3)"));
    b.reserve(bytes as usize);
    for i in 0..m {
        let (ci, si) = ((i as f64 * 1e-4).cos(), (i as f64 * 1e-4).sin());
        for j in 0..n {
            let a = 0.1 * ((j * 7 % 13) as f64 / 13.0);
            let phi = j as f64 * 2.4;
            let p = [a.sin() * phi.cos(), a.sin() * phi.sin(), a.cos()];
            // Rotated about the y axis by i * 1e-4 rad.
            let q = [ci * p[0] + si * p[2], p[1], -si * p[0] + ci * p[2]];
            for x in q {
                b.extend((x as f32).to_le_bytes());
            }
        }
    }
    std::fs::write(d.join("P.npy"), b).unwrap();
    let run = |backend: &str, out: &str| {
        let r = Cli::default_backend().dir(d).run(
            &[
                "average",
                "--points",
                "P.npy",
                "-o",
                out,
                "--backend",
                backend,
            ],
            "",
        );
        (r.code, r.stderr)
    };
    let (code, err) = run("cpu", "cpu.npy");
    assert_eq!(code, 0, "{err}");
    assert!(err.is_empty(), "{err}");
    let (_, cpu) = cli_support::npy_read(&d.join("cpu.npy"));
    assert_eq!(cpu.len() as u64, m * 3);
    for backend in ["auto", "gpu"] {
        let out = format!("{backend}.npy");
        let (code, err) = run(backend, &out);
        assert_eq!(code, 0, "{backend}: {err}");
        assert!(!err.contains("note: "), "{backend}: {err}");
        let (shape, got) = cli_support::npy_read(&d.join(&out));
        assert_eq!(shape, [m as usize, 3]);
        let worst = got
            .chunks_exact(3)
            .zip(cpu.chunks_exact(3))
            .map(|(g, c)| sphspline::sphere::angle_between(g, c))
            .fold(0.0f64, f64::max);
        assert!(worst <= 1e-6, "{backend}: {worst:e} rad from the CPU");
    }
}

/// The same at the library level: an [`sphspline::Engine`] with
/// `Backend::Auto` computes on the CPU an average batch whose points array
/// is beyond one storage binding, exactly as `Backend::Cpu` does, and says
/// why in `cpu_handoff_reason`; `Backend::Gpu` fails with
/// `Error::BatchTooLarge` naming the limit.
#[test]
fn library_auto_computes_a_batch_beyond_the_gpu_limits_on_the_cpu() {
    use sphspline::batch::AverageBatch;
    use sphspline::{Backend, Engine, UsedBackend};
    let Some(gpu) = sphspline::gpu::engine_for_tests() else {
        return;
    };
    let l = gpu.limits();
    let limit = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
    drop(gpu);
    let (m, n) = (2usize, (limit / 16 / 2 + 1) as usize);
    if m * n * 32 > 1 << 30 {
        eprintln!("SKIPPED: this adapter's binding limit ({limit} bytes) needs too large a batch");
        return;
    }
    let mut points = Vec::with_capacity(m * n * 3);
    for i in 0..m {
        for j in 0..n {
            let a = 0.2 * ((j * 7 % 13) as f64 / 13.0) + 0.01 * i as f64;
            let phi = j as f64 * 2.4;
            points.extend([a.sin() * phi.cos(), a.sin() * phi.sin(), a.cos()]);
        }
    }
    let batch = AverageBatch::from_arrays(&points, None, m, n, 3).unwrap();
    drop(points);
    let auto = Engine::new(Policy {
        auto_gpu_min_work: 0,
        ..Policy::default()
    })
    .unwrap();
    assert_eq!(
        auto.backend_for(m, &Iteration::default()),
        UsedBackend::Gpu,
        "meant for the GPU"
    );
    let out = auto
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    out.check().unwrap();
    assert_eq!(out.backend(), UsedBackend::Cpu);
    let why = out.handoff().expect("a reason");
    assert!(why.contains(&format!("limit of {limit} bytes")), "{why}");
    let cpu = Engine::new(Backend::Cpu).unwrap();
    let want = cpu
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    assert_eq!(out.points, want.points);
    assert_eq!(out.iterations, want.iterations);
    let gpu = Engine::new(Backend::Gpu).unwrap();
    let e = gpu
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap_err();
    assert!(matches!(e.root(), Error::BatchTooLarge(_)), "{e}");
    assert!(
        e.to_string().contains(&format!("limit of {limit} bytes")),
        "{e}"
    );
}
