//! Lists of curves of any dimension and degree through the library
//! (`Engine::evaluate_splines`): routed between the batch and the per-curve
//! CPU path, merged in curve order, per-curve errors located at their curve,
//! against the per-curve evaluation `SphereBSpline::eval` (each sample on
//! its own, cold-started). GPU tests skip locally without an adapter
//! (saying so) and fail when `CI` is set to anything non-empty.

use crate::support;

use proptest::prelude::*;
use sphspline::batch::CurveBatch;
use sphspline::random::{path_around, rng};
use sphspline::{
    Backend, CurveRequest, Engine, Error, Iteration, Location, Policy, Samples, SphereBSpline,
    UsedBackend, MAX_GPU_DEGREE,
};
use support::angle;

/// What one curve asks for, owned: the curve and its samples.
struct Owned {
    curve: SphereBSpline,
    even: Option<usize>,
    at: Vec<f64>,
}

impl Owned {
    fn request(&self) -> CurveRequest<'_> {
        CurveRequest {
            curve: &self.curve,
            samples: match self.even {
                Some(n) => Samples::Even(n),
                None => Samples::At(&self.at),
            },
        }
    }

    /// The parameters asked for.
    fn params(&self) -> Vec<f64> {
        match self.even {
            Some(n) => self.curve.even_params(n),
            None => self.at.clone(),
        }
    }
}

/// A curve on `S^(dim-1)` of `degree` along a path within 60 degrees,
/// with `samples` evenly spaced samples, or as many at random parameters
/// in its domain (and, with `bad_at`, one outside it at that index).
fn curve(
    seed: u64,
    dim: usize,
    degree: usize,
    samples: usize,
    even: bool,
    bad_at: Option<usize>,
) -> Owned {
    let mut r = rng(seed);
    let n = degree + 1 + (seed % 3) as usize;
    let pts = path_around(&mut r, dim, n, 60f64.to_radians());
    let curve = SphereBSpline::new(&pts, degree, None).unwrap();
    let (lo, hi) = curve.domain();
    let mut at: Vec<f64> = (0..samples)
        .map(|_| lo + (hi - lo) * rand::Rng::random::<f64>(&mut r))
        .collect();
    if let Some(b) = bad_at {
        at.insert(b.min(at.len()), hi + 0.25);
    }
    Owned {
        curve,
        even: (even && bad_at.is_none()).then_some(samples),
        at,
    }
}

/// Checks `engine`'s evaluation of `list` against `eval` at every sample
/// (`tol` rad on the batch, 1e-12 on the per-curve path), and the streamed
/// order: curve after curve, each curve's samples 0, 1, 2, ... up to its
/// first failure, which is last. Returns which curves were batched.
fn check_list(engine: &Engine, list: &[Owned], tol: f64) -> Vec<bool> {
    let reqs: Vec<CurveRequest> = list.iter().map(Owned::request).collect();
    let out = engine
        .evaluate_splines(&reqs, &Iteration::default())
        .unwrap();
    assert_eq!(out.curves.len(), list.len());
    for (c, (o, r)) in list.iter().zip(&out.curves).enumerate() {
        let ts = o.params();
        let bad = ts.iter().position(|&t| {
            let (lo, hi) = o.curve.domain();
            !(t >= lo && t <= hi)
        });
        match (bad, r) {
            (None, Ok(s)) => {
                assert_eq!(s.dim, o.curve.dim());
                assert_eq!(s.params, ts, "curve {c}: its parameters, in order");
                let tol = if out.batched[c] { tol } else { 1e-12 };
                for (k, &t) in ts.iter().enumerate() {
                    let want = o.curve.eval(t).unwrap();
                    let a = angle(s.point(k), &want);
                    assert!(a <= tol, "curve {c}, sample {k}: {a:e} rad (tol {tol:e})");
                }
            }
            (Some(b), Err(e)) => {
                assert!(!out.batched[c], "curve {c}: a bad parameter is not batched");
                assert_eq!(
                    e.locations(),
                    [
                        &Location::Curve { index: c },
                        &Location::Sample {
                            index: b,
                            t: Some(ts[b])
                        }
                    ],
                    "curve {c}"
                );
                assert!(matches!(e.root(), Error::OutOfDomain { .. }), "{e}");
            }
            (bad, r) => panic!("curve {c}: bad parameter {bad:?}, result {r:?}"),
        }
    }
    // The same through the streaming form, in order.
    let mut seen: Vec<(usize, usize, bool)> = Vec::new();
    let run = engine
        .evaluate_splines_streaming(&reqs, &Iteration::default(), &mut |s| {
            assert_eq!(s.backend, out.backend);
            assert_eq!(s.batched, out.batched[s.curve], "curve {}", s.curve);
            seen.push((s.curve, s.index, s.point.is_ok()));
            Ok(())
        })
        .unwrap();
    assert_eq!(run.backend, out.backend);
    let mut want = Vec::new();
    for (c, o) in list.iter().enumerate() {
        let ts = o.params();
        for (k, &t) in ts.iter().enumerate() {
            let (lo, hi) = o.curve.domain();
            let ok = t >= lo && t <= hi;
            want.push((c, k, ok));
            if !ok {
                break;
            }
        }
    }
    assert_eq!(
        seen, want,
        "samples in curve order, up to each curve's failure"
    );
    out.batched
}

/// The mixed list of the GPU test: degrees the GPU has (up to its maximum)
/// and lacks, S^2, S^3 and S^4, evenly spaced samples or, with `explicit`,
/// some explicit parameters (one outside its domain).
fn mixed(explicit: bool) -> Vec<Owned> {
    let top = MAX_GPU_DEGREE as usize;
    vec![
        curve(1, 3, 3, 40, true, None),
        curve(2, 4, 2, 33, true, None),
        curve(3, 3, top + 1, 25, true, None),
        curve(4, 5, 2, 17, true, None),
        curve(5, 4, top, 21, true, None),
        curve(6, 3, 1, 12, !explicit, None),
        curve(7, 4, 3, 9, !explicit, explicit.then_some(4)),
        curve(8, 3, top + 3, 0, true, None),
        curve(9, 3, 2, 15, true, None),
    ]
}

#[test]
fn mixed_list_on_the_cpu_matches_per_curve_eval() {
    let engine = Engine::new(Backend::Cpu).unwrap();
    for explicit in [false, true] {
        let list = mixed(explicit);
        let batched = check_list(&engine, &list, 1e-12);
        // On the CPU every curve on S^2 or S^3 is batched, whatever its
        // degree; S^4 and a bad parameter are not.
        let want: Vec<bool> = list
            .iter()
            .enumerate()
            .map(|(c, o)| matches!(o.curve.dim(), 3 | 4) && !(explicit && c == 6))
            .collect();
        assert_eq!(batched, want);
    }
}

#[test]
fn failed_samples_are_located_at_their_curve() {
    // An iteration cap of 1: the wide curves' samples away from the control
    // points do not converge, on the batch and on the per-curve path.
    let engine = Engine::new(Backend::Cpu).unwrap();
    let capped = Iteration {
        max_iterations: 1,
        ..Iteration::default()
    };
    let list = [
        curve(11, 3, 3, 30, true, None),
        curve(12, 5, 3, 30, true, None),
        curve(13, 4, 2, 30, true, None),
    ];
    let reqs: Vec<CurveRequest> = list.iter().map(Owned::request).collect();
    let mut seen = Vec::new();
    engine
        .evaluate_splines_streaming(&reqs, &capped, &mut |s| {
            seen.push((
                s.curve,
                s.index,
                s.t,
                s.point.map(<[f64]>::to_vec).map_err(Clone::clone),
                s.batched,
            ));
            Ok(())
        })
        .unwrap();
    for (c, want) in [true, false, true].into_iter().enumerate() {
        let mine: Vec<bool> = seen.iter().filter(|s| s.0 == c).map(|s| s.4).collect();
        assert!(
            !mine.is_empty() && mine.iter().all(|&b| b == want),
            "curve {c}: {mine:?}"
        );
    }
    for (c, o) in list.iter().enumerate() {
        let ts = o.params();
        let mine: Vec<_> = seen.iter().filter(|s| s.0 == c).collect();
        let (last, before) = mine.split_last().expect("some sample");
        let e = last
            .3
            .as_ref()
            .expect_err("a sample fails under a cap of 1");
        let k = last.1;
        assert_eq!(
            e.locations(),
            [
                &Location::Curve { index: c },
                &Location::Sample {
                    index: k,
                    t: Some(ts[k])
                }
            ]
        );
        assert!(
            matches!(e.root(), Error::NoConvergence { iterations: 1, .. }),
            "{e}"
        );
        // Everything before it converged within the cap: the point is the
        // curve's.
        for (j, s) in before.iter().enumerate() {
            assert_eq!((s.1, s.2), (j, ts[j]));
            let p = s.3.as_ref().unwrap();
            let a = angle(p, &o.curve.eval(ts[j]).unwrap());
            assert!(a <= 1e-12, "curve {c}, sample {j}: {a:e}");
        }
    }
    // The collected form keeps the same first failure per curve.
    let out = engine.evaluate_splines(&reqs, &capped).unwrap();
    for (c, r) in out.curves.iter().enumerate() {
        let last = seen.iter().rfind(|s| s.0 == c).unwrap();
        assert_eq!(r.as_ref().unwrap_err(), last.3.as_ref().unwrap_err());
    }
}

fn gpu_engine(settings: Policy) -> Option<Engine> {
    match Engine::new(settings) {
        Ok(e) => Some(e),
        Err(e) if matches!(e.root(), Error::NoAdapter(_)) => {
            sphspline::gpu::skip_gpu_test(&e.to_string());
            None
        }
        Err(e) => panic!("creating the GPU engine failed: {e}"),
    }
}

/// The batch the old command built of the curves the GPU supports: evenly
/// spaced samples when all of them want those, else explicit parameters.
fn supported_batch(list: &[&Owned]) -> CurveBatch {
    let all_even = list.iter().all(|o| o.even.is_some());
    let mut b = CurveBatch::new();
    for o in list {
        b.push_spline(&o.curve, if all_even { o.even.unwrap() } else { 0 })
            .unwrap();
    }
    if !all_even {
        for (c, o) in list.iter().enumerate() {
            for t in o.params() {
                b.push_sample(c as u32, t).unwrap();
            }
        }
    }
    b
}

#[test]
fn mixed_list_on_the_gpu_keeps_the_supported_curves_on_the_gpu() {
    for backend in [Backend::Gpu, Backend::Auto] {
        let settings = Policy {
            backend,
            auto_gpu_min_work: 0,
        };
        let Some(engine) = gpu_engine(settings) else {
            return;
        };
        if engine.gpu_adapter_info().is_none() {
            // Auto without an adapter (the skip above covers Gpu).
            return;
        }
        for explicit in [false, true] {
            let list = mixed(explicit);
            let batched = check_list(&engine, &list, 1e-6);
            let want: Vec<bool> = list
                .iter()
                .enumerate()
                .map(|(c, o)| {
                    matches!(o.curve.dim(), 3 | 4)
                        && o.curve.degree() <= sphspline::MAX_GPU_DEGREE as usize
                        && !(explicit && c == 6)
                })
                .collect();
            assert_eq!(batched, want, "{backend:?}, explicit {explicit}");
            // The GPU's f32 answers for the supported curves are those of a
            // batch of them alone: one unsupported curve does not send the
            // others to the CPU.
            let reqs: Vec<CurveRequest> = list.iter().map(Owned::request).collect();
            let out = engine
                .evaluate_splines(&reqs, &Iteration::default())
                .unwrap();
            assert_eq!(out.backend, UsedBackend::Gpu);
            let supported: Vec<&Owned> = list
                .iter()
                .zip(&want)
                .filter(|(_, b)| **b)
                .map(|(o, _)| o)
                .collect();
            let alone = engine
                .evaluate_curves(&supported_batch(&supported), &Iteration::default())
                .unwrap();
            assert_eq!(alone.backend(), UsedBackend::Gpu);
            let mut i = 0;
            for (c, r) in out.curves.iter().enumerate() {
                if !want[c] {
                    continue;
                }
                let s = r.as_ref().unwrap();
                for k in 0..s.len() {
                    assert_eq!(s.point(k), alone.point(i), "curve {c}, sample {k}");
                    i += 1;
                }
            }
            assert_eq!(i, alone.len());
        }
    }
}

#[test]
fn curves_off_the_batch_only_run_on_the_cpu() {
    // No curve on S^2 or S^3: nothing goes to the engine, and the CPU is
    // what ran, whatever was asked.
    let list = [
        curve(21, 5, 2, 7, true, None),
        curve(22, 6, 3, 5, true, None),
    ];
    let engine = Engine::new(Backend::Auto).unwrap();
    let batched = check_list(&engine, &list, 1e-12);
    assert_eq!(batched, [false, false]);
    let reqs: Vec<CurveRequest> = list.iter().map(Owned::request).collect();
    assert_eq!(
        engine
            .evaluate_splines(&reqs, &Iteration::default())
            .unwrap()
            .backend,
        UsedBackend::Cpu
    );
    assert!(engine
        .evaluate_splines(&[], &Iteration::default())
        .unwrap()
        .curves
        .is_empty());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random lists (S^2 to S^5, degrees 1 to 17, evenly spaced or
    /// explicit samples, some parameters outside the domain) on the CPU:
    /// every sample is the curve's own, in order, each bad curve located.
    #[test]
    fn random_lists_match_per_curve_eval(
        curves in prop::collection::vec(
            (any::<u64>(), 3usize..7, 1usize..18, 0usize..12, any::<bool>(), prop::option::weighted(0.2, 0usize..12)),
            0..7,
        )
    ) {
        let list: Vec<Owned> = curves
            .iter()
            .map(|&(seed, dim, degree, samples, even, bad)| curve(seed, dim, degree, samples, even, bad))
            .collect();
        let engine = Engine::new(Backend::Cpu).unwrap();
        check_list(&engine, &list, 1e-12);
    }
}
