//! Property tests of the classes of issue 14 (seeded, in `cargo test`):
//! NPY headers with any shape, JSON counts of any size, and the library's
//! flat-array constructors with any shapes never panic, and refuse what
//! they cannot hold. The command line's readers are reached through the
//! library's hidden `sphspline::cli` (the `cli` feature), as the fuzz
//! targets reach them.

use proptest::prelude::*;
use sphspline::batch::{AverageBatch, CurveBatch};
use sphspline::cli::{averages, curves, json::Doc, limits, npy};
use sphspline::{InterpolationParams, Iteration, Parametrization};

use crate::cli_support;

/// An NPY v1 `<f8` file claiming `shape`, holding `data` bytes after the header.
fn npy_bytes(shape: &[u64], data: usize) -> Vec<u8> {
    let mut b = cli_support::npy_head(shape);
    b.extend(std::iter::repeat_n(0u8, data));
    b
}

fn settings() -> curves::Settings {
    curves::Settings {
        samples: None,
        degree: None,
        latlon: false,
        parametrization: Parametrization::Chordal,
        interpolation: InterpolationParams::default(),
        average: Iteration::default(),
        closed: false,
        extrapolate: false,
        derivs: curves::Derivs::default(),
        keep_going: false,
    }
}

fn axis() -> impl Strategy<Value = u64> {
    prop_oneof![0u64..6, any::<u64>(), (0u32..64).prop_map(|k| 1u64 << k)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Any claimed shape: read, or refused, never a panic or an allocation
    /// beyond what the file holds.
    #[test]
    fn npy_any_shape(shape in prop::collection::vec(axis(), 1..4), extra in 0usize..64) {
        let b = npy_bytes(&shape, extra);
        match npy::read_from("p.npy", &b[..], b.len() as u64) {
            Ok(a) => {
                let n: u64 = shape.iter().product();
                prop_assert_eq!(a.data.len() as u64, n);
                prop_assert!(n * 8 <= b.len() as u64);
                drop(a);
                let mut open = || npy::rows_from("p.npy", &b[..], b.len() as u64);
                if let Ok(mut chunks) = averages::NpyChunks::from_rows("p.npy", &mut open, None, false) {
                    while let Ok(Some(_)) = chunks.next_data() {}
                }
            }
            Err(e) => prop_assert!(e.message.starts_with("p.npy: "), "{}", e.message),
        }
    }

    /// Any "samples" and "degree" in the JSON: within the limits they are
    /// taken, beyond them refused naming the limit.
    #[test]
    fn json_counts_any_size(samples in any::<u64>(), degree in any::<u64>()) {
        let text = format!(
            r#"{{"curves": [{{"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                "samples": {samples}, "degree": {degree}}}]}}"#
        );
        let doc = Doc::parse("c.json", text).unwrap();
        let r = curves::parse_eval(&doc, &settings());
        if degree > limits::MAX_DEGREE {
            let e = r.unwrap_err();
            prop_assert!(e.message.contains("more than the limit of degree"), "{}", e.message);
        } else if samples > limits::MAX_SAMPLES {
            let e = r.unwrap_err();
            prop_assert!(e.message.contains("more than the limit of"), "{}", e.message);
        } else if let Ok(jobs) = r {
            prop_assert_eq!(curves::check_total_samples(&jobs).unwrap() as u64, samples);
        }
    }

    /// Any shapes and degree against short arrays: an error, never a panic.
    #[test]
    fn curve_batch_any_shape(
        m in axis(), n in axis(), dim in 0usize..6, degree in axis(),
        len in 0usize..40, knots in prop::option::of(0usize..40), even in 0usize..5,
    ) {
        let (m, n, degree) = (m as usize, n as usize, degree as usize);
        let values: Vec<f64> = (0..len).map(|i| (i as f64 * 0.7).sin()).collect();
        let kv: Option<Vec<f64>> = knots.map(|k| (0..k).map(|i| i as f64).collect());
        let r = CurveBatch::from_arrays(
            &values, m, n, dim, degree, kv.as_deref(), sphspline::Samples::Even(even),
        );
        if let Ok(b) = r {
            prop_assert_eq!(b.len(), m * even);
        }
        let _ = AverageBatch::from_arrays(&values, None, m, n, dim);
    }
}

/// Regression (found by `curve_batch_any_shape` in a CI run): with `n = 0`
/// the shape `m * n * dim = 0` matches an empty array for any `m`, and the
/// batch reserved room for `m` curves (2^33 of them: an abort) before the
/// first empty curve was refused.
#[test]
fn curve_batch_with_no_control_points_and_huge_m_is_an_error() {
    let r = CurveBatch::from_arrays(&[], 1 << 33, 0, 3, 3, None, sphspline::Samples::Even(2));
    let e = r.expect_err("an empty curve must be refused");
    assert!(e.to_string().contains("curve 0"), "{e}");
    assert!(matches!(e.root(), sphspline::Error::Empty), "{e:?}");
}

/// Regression (found by `curve_batch_any_shape` in CI on 2026-12-17): with
/// `m = 0` the shape `m * n * dim = 0` matches an empty array for any `n`,
/// and the row buffer reserved `n` slices (an abort for a huge `n`) before
/// the empty batch came back.
#[test]
fn curve_batch_with_no_curves_and_huge_n_is_empty() {
    let n = 1usize << 60;
    let b = CurveBatch::from_arrays(&[], 0, n, 3, 3, None, sphspline::Samples::Even(2))
        .expect("no curves is an empty batch");
    assert_eq!(b.len(), 0);
    let b = CurveBatch::from_arrays(&[], 0, n, 4, 1, None, sphspline::Samples::At(&[]))
        .expect("no curves is an empty batch");
    assert_eq!(b.len(), 0);
}

/// Regression (found by `npy_any_shape` in CI on 2026-12-17): shapes
/// `[m, 0, d]` and `[m, n, 0]` hold no numbers for any `m`, and splitting
/// them made `m` empty sets (2^30 of them would reserve 24 GiB: an abort or the
/// OOM killer). They are refused, naming the shape.
#[test]
fn npy_sets_of_nothing_are_refused_before_any_set_is_made() {
    for (shape, want) in [
        ([1u64 << 20, 0, 3], "sets of no points"),
        ([1u64 << 20, 1 << 10, 0], "points of no coordinates"),
    ] {
        let b = npy_bytes(&shape, 0);
        npy::read_from("p.npy", &b[..], b.len() as u64).expect("a valid empty array");
        let mut open = || npy::rows_from("p.npy", &b[..], b.len() as u64);
        let e = averages::NpyChunks::from_rows("p.npy", &mut open, None, false)
            .err()
            .expect("no data is no sets");
        assert!(e.message.starts_with("p.npy: "), "{}", e.message);
        assert!(e.message.contains(want), "{}", e.message);
    }
}
