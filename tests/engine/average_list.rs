//! Lists of point sets of any dimension through the library
//! (`Engine::evaluate_average_list`): the sets on `S^2` and `S^3` through
//! the batch, the others on the CPU, every set its own `Result` located at
//! its index in the list. Checked against the 192-bit reference average of
//! `tests/support/reference.rs` (not against the library), and the errors
//! against what `weighted_average` says of each set alone. GPU tests skip
//! locally without an adapter (saying so) and fail when `CI` is set.

use crate::support;

use proptest::prelude::*;
use sphspline::batch::AverageBatch;
use sphspline::{
    weighted_average, AverageRequest, Backend, Engine, Error, Iteration, Location, Policy,
    UsedBackend,
};
use support::{angle, reference::Reference, Gen};

/// One set, owned: flat points, dimension, weights.
struct Set {
    points: Vec<f64>,
    dim: usize,
    weights: Option<Vec<f64>>,
}

impl Set {
    fn request(&self) -> AverageRequest<'_> {
        AverageRequest {
            points: &self.points,
            dim: self.dim,
            weights: self.weights.as_deref(),
        }
    }

    fn rows(&self) -> Vec<Vec<f64>> {
        self.points.chunks(self.dim).map(<[f64]>::to_vec).collect()
    }

    fn weights_or_equal(&self) -> Vec<f64> {
        self.weights
            .clone()
            .unwrap_or_else(|| vec![1.0; self.points.len() / self.dim])
    }
}

/// `count` points within `spread` rad of a random centre on `S^(dim-1)`,
/// with random positive weights on odd seeds (equal ones on even seeds).
fn set(g: &mut Gen, dim: usize, count: usize, spread: f64, seed: u64) -> Set {
    let (_, pts) = g.cap(dim, count, spread);
    Set {
        points: pts.concat(),
        dim,
        weights: (seed % 2 == 1).then(|| g.weights(count)),
    }
}

/// A list of every kind: sets on `S^1` to `S^5` (the batch holds `S^2`
/// and `S^3`), antipodal points (no average), a zero point, a weight count
/// that does not match, a ragged flat array, and a negative weight.
fn mixed() -> Vec<Set> {
    let mut g = Gen::new(4411);
    let mut list: Vec<Set> = Vec::new();
    for (i, dim) in [3usize, 2, 4, 6, 3, 5, 4, 3].into_iter().enumerate() {
        list.push(set(&mut g, dim, 3 + i % 4, 1.0, i as u64));
    }
    list.push(Set {
        points: vec![1.0, 0.0, 0.0, -1.0, 0.0, 0.0],
        dim: 3,
        weights: None,
    });
    list.push(Set {
        points: vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dim: 3,
        weights: None,
    });
    list.push(Set {
        points: vec![0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        dim: 4,
        weights: Some(vec![1.0]),
    });
    list.push(Set {
        points: vec![1.0, 0.0, 0.0, 0.0, 1.0],
        dim: 5,
        weights: None,
    });
    list.push(Set {
        points: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        dim: 3,
        weights: Some(vec![1.0, -2.0]),
    });
    list.push(set(&mut g, 4, 12, 1.4, 7));
    list
}

/// Checks `engine`'s results for `list`: each average within `tol` rad of
/// the 192-bit reference (the CPU's `f64` path within `1e-15`), each
/// failure the error `weighted_average` gives for that set alone, located
/// at the set's index. Returns which sets went through the batch.
fn check(engine: &Engine, list: &[Set], tol: f64) -> Vec<bool> {
    let reqs: Vec<AverageRequest> = list.iter().map(Set::request).collect();
    let out = engine
        .evaluate_average_list(&reqs, &Iteration::default())
        .unwrap();
    assert_eq!(out.averages.len(), list.len());
    assert_eq!(out.batched.len(), list.len());
    let mut reference = Reference::new();
    let params = Iteration::default();
    for (i, (s, r)) in list.iter().zip(&out.averages).enumerate() {
        let whole_points = s.points.len() % s.dim == 0;
        let alone = if whole_points {
            weighted_average(&s.rows(), &s.weights_or_equal(), &params)
        } else {
            Err(Error::InvalidParameter(String::new()))
        };
        match (r, alone) {
            (Ok(a), Ok(_)) => {
                let (want, _) = reference.average(&s.rows(), &s.weights_or_equal());
                let tol = if out.batched[i] { tol } else { 1e-15 };
                let e = angle(&a.point, &want);
                assert!(
                    e <= tol,
                    "set {i}: {e:e} rad from the reference (tol {tol:e})"
                );
                // The residual is the f64 one at the returned point.
                let rtol = if out.batched[i] {
                    tol.max(1e-12)
                } else {
                    1e-12
                };
                assert!(a.residual < rtol, "set {i}: residual {:e}", a.residual);
            }
            (Err(e), alone) => {
                assert_eq!(
                    e.locations().first().copied(),
                    Some(&Location::Average { index: i }),
                    "set {i}: {e}"
                );
                match alone {
                    Err(Error::InvalidParameter(_)) if !whole_points => {
                        assert!(
                            matches!(e.root(), Error::InvalidParameter(_)),
                            "set {i}: {e}"
                        )
                    }
                    Err(want) => assert_eq!(
                        std::mem::discriminant(e.root()),
                        std::mem::discriminant(want.root()),
                        "set {i}: {e}, alone {want}"
                    ),
                    Ok(_) => panic!("set {i} failed in the list but not alone: {e}"),
                }
            }
            (Ok(_), Err(want)) => {
                panic!("set {i} has an average in the list but not alone: {want}")
            }
        }
        if out.batched[i] {
            assert!(
                matches!(s.dim, 3 | 4),
                "set {i}: batched on S^{}",
                s.dim - 1
            );
        }
    }
    out.batched
}

#[test]
fn mixed_list_on_the_cpu_matches_the_reference_and_locates_failures() {
    let engine = Engine::new(Backend::Cpu).unwrap();
    let list = mixed();
    let batched = check(&engine, &list, 1e-15);
    // On S^2 and S^3 through the batch, unless the batch refused the input
    // (zero point, weights that do not match, negative weight).
    let refused = [9usize, 10, 12];
    for (i, s) in list.iter().enumerate() {
        let want = matches!(s.dim, 3 | 4) && !refused.contains(&i);
        assert_eq!(batched[i], want, "set {i} (dim {})", s.dim);
    }
    let reqs: Vec<AverageRequest> = list.iter().map(Set::request).collect();
    let out = engine
        .evaluate_average_list(&reqs, &Iteration::default())
        .unwrap();
    assert_eq!(out.backend, UsedBackend::Cpu);
    assert!(matches!(
        out.averages[8].as_ref().unwrap_err().root(),
        Error::IllPosed { .. }
    ));
}

#[test]
fn a_list_without_a_set_on_s2_or_s3_runs_on_the_cpu_alone() {
    let mut g = Gen::new(9);
    let list: Vec<Set> = (0..5u64)
        .map(|i| set(&mut g, 2 + 4 * (i as usize % 2), 4, 0.8, i))
        .collect();
    let settings = Policy {
        backend: Backend::Auto,
        auto_gpu_min_work: 0,
    };
    let engine = Engine::new(settings).unwrap();
    let batched = check(&engine, &list, 1e-15);
    assert!(batched.iter().all(|b| !b));
    let reqs: Vec<AverageRequest> = list.iter().map(Set::request).collect();
    assert_eq!(
        engine
            .evaluate_average_list(&reqs, &Iteration::default())
            .unwrap()
            .backend,
        UsedBackend::Cpu
    );
    assert!(engine
        .evaluate_average_list(&[], &Iteration::default())
        .unwrap()
        .averages
        .is_empty());
}

#[test]
fn mixed_list_on_the_gpu_keeps_s2_and_s3_on_the_gpu() {
    let settings = Policy {
        backend: Backend::Gpu,
        auto_gpu_min_work: 0,
    };
    let engine = match Engine::new(settings) {
        Ok(e) => e,
        Err(e) if matches!(e.root(), Error::NoAdapter(_)) => {
            sphspline::gpu::skip_gpu_test(&e.to_string());
            return;
        }
        Err(e) => panic!("creating the GPU engine failed: {e}"),
    };
    let list = mixed();
    // f32 on the GPU: the default tolerance lands within a few 1e-7 rad.
    let batched = check(&engine, &list, 2e-6);
    let reqs: Vec<AverageRequest> = list.iter().map(Set::request).collect();
    let out = engine
        .evaluate_average_list(&reqs, &Iteration::default())
        .unwrap();
    assert_eq!(out.backend, UsedBackend::Gpu);
    assert!(batched.iter().filter(|&&b| b).count() >= 6);
}

/// `AverageBatch::push_request` adds a set as `push` adds its rows and its
/// weights (equal ones where it has none), refusals included, with the
/// same reason at the same index; coordinates that are not whole points
/// are its own refusal.
#[test]
fn push_request_is_push_of_the_rows_and_weights() {
    let mut list = mixed();
    list.push(Set {
        points: Vec::new(),
        dim: 3,
        weights: None,
    });
    list.push(Set {
        points: vec![1.0, 0.5, 0.25],
        dim: 1,
        weights: None,
    });
    let mut by_request = AverageBatch::new();
    let mut by_rows = AverageBatch::new();
    for (i, s) in list.iter().enumerate() {
        let got = by_request.push_request(&s.request());
        let want = by_rows.push(&s.rows(), &s.weights_or_equal());
        assert_eq!(got, want, "set {i} (dim {})", s.dim);
    }
    assert_eq!(by_request, by_rows);
    assert!(by_request.len() >= 6, "{} sets taken", by_request.len());
    // No points in no dimension: `push`'s own reason.
    let none = AverageRequest {
        points: &[],
        dim: 0,
        weights: None,
    };
    let e = by_request.push_request(&none).unwrap_err();
    assert_eq!(e.root(), &Error::Empty);
    // Seven coordinates are not points of three.
    let ragged = AverageRequest {
        points: &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        dim: 3,
        weights: None,
    };
    let e = by_request.push_request(&ragged).unwrap_err();
    assert_eq!(
        e.locations().first().copied(),
        Some(&Location::Average {
            index: by_rows.len()
        })
    );
    assert!(
        matches!(e.root(), Error::InvalidParameter(m) if m.contains("not a whole number")),
        "{e}"
    );
    assert_eq!(
        by_request, by_rows,
        "a refused set leaves the batch as it was"
    );
}

/// `evaluate_average_list_until_error` gives what `evaluate_average_list`
/// gives up to and including the first set without an average, on every
/// suffix of the mixed list (refusals, sets without an average, sets off
/// the batch, first or later), and stops at a refused set before the many
/// sets after it.
#[test]
fn until_error_is_the_full_list_up_to_its_first_failure() {
    let engine = Engine::new(Backend::Cpu).unwrap();
    let list = mixed();
    for start in 0..list.len() {
        let reqs: Vec<AverageRequest> = list[start..].iter().map(Set::request).collect();
        let full = engine
            .evaluate_average_list(&reqs, &Iteration::default())
            .unwrap();
        let end = full
            .averages
            .iter()
            .position(Result::is_err)
            .map_or(reqs.len(), |k| k + 1);
        let until = engine
            .evaluate_average_list_until_error(&reqs, &Iteration::default())
            .unwrap();
        assert_eq!(until.averages, full.averages[..end], "from set {start}");
        assert_eq!(until.batched, full.batched[..end], "from set {start}");
    }
    // A zero point first, then many good sets: one set evaluated.
    let mut g = Gen::new(77);
    let zero = Set {
        points: vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        dim: 3,
        weights: None,
    };
    let many: Vec<Set> = (0..2000).map(|i| set(&mut g, 3, 5, 0.5, i)).collect();
    let reqs: Vec<AverageRequest> = std::iter::once(&zero)
        .chain(&many)
        .map(Set::request)
        .collect();
    let until = engine
        .evaluate_average_list_until_error(&reqs, &Iteration::default())
        .unwrap();
    assert_eq!(until.averages.len(), 1);
    let alone = weighted_average(
        &zero.rows(),
        &zero.weights_or_equal(),
        &Iteration::default(),
    )
    .unwrap_err();
    let e = until.averages[0].as_ref().unwrap_err();
    assert_eq!(
        e.locations().first().copied(),
        Some(&Location::Average { index: 0 })
    );
    assert_eq!(
        std::mem::discriminant(e.root()),
        std::mem::discriminant(alone.root()),
        "{e}, alone {alone}"
    );
    // No failure: every set, as the full list.
    let reqs: Vec<AverageRequest> = many.iter().map(Set::request).collect();
    let until = engine
        .evaluate_average_list_until_error(&reqs, &Iteration::default())
        .unwrap();
    assert_eq!(
        until,
        engine
            .evaluate_average_list(&reqs, &Iteration::default())
            .unwrap()
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random lists of sets in random dimensions, spreads up to 80 degrees
    /// (some beyond the hemisphere: antipodal pairs mixed in): every
    /// average matches the reference and every failure is the set's own.
    #[test]
    fn random_lists_match_the_reference(seed in any::<u64>(), len in 0usize..12) {
        let mut g = Gen::new(seed);
        let list: Vec<Set> = (0..len)
            .map(|i| {
                let dim = g.int(2, 7);
                if g.uniform(0.0, 1.0) < 0.15 {
                    let p = g.unit(dim);
                    let q: Vec<f64> = p.iter().map(|x| -x).collect();
                    Set { points: [p, q].concat(), dim, weights: None }
                } else {
                    let count = g.int(1, 9);
                    let spread = g.uniform(1e-6, 80f64.to_radians());
                    set(&mut g, dim, count, spread, i as u64)
                }
            })
            .collect();
        let engine = Engine::new(Backend::Cpu).unwrap();
        check(&engine, &list, 1e-15);
    }
}
