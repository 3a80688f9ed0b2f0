//! The front door: batches from flat arrays against the per-item path,
//! `interpolate_each` of specs from one flat array against per-curve
//! `interpolate`, located failures from
//! `BatchOutput::check`, and the engine's routing (lazy GPU, `from_device`).
//! GPU tests skip locally without an adapter (saying so) and fail when `CI` is
//! set to anything non-empty.

use sphspline::batch::{AverageBatch, CurveBatch, Status};
use sphspline::random::{points_around, rng, unit, weights};
use sphspline::{
    interpolate, interpolate_each, Algorithm, Backend, Engine, Error, InterpolationParams,
    InterpolationSpec, Iteration, Location, Parametrization, Policy, Samples, SphereBSpline,
    UsedBackend,
};

fn cpu() -> Engine {
    Engine::new(Backend::Cpu).unwrap()
}

/// `m` seeded sets of `n` points within 60 degrees of a random centre, flat.
fn flat_sets(seed: u64, m: usize, n: usize, dim: usize) -> (Vec<f64>, Vec<f64>) {
    let mut r = rng(seed);
    let (mut p, mut w) = (Vec::new(), Vec::new());
    for _ in 0..m {
        let c = unit(&mut r, dim);
        for q in points_around(&mut r, &c, n, 60f64.to_radians()) {
            // Not unit length: the batch normalises.
            p.extend(q.iter().map(|x| 2.5 * x));
        }
        w.extend(weights(&mut r, n));
    }
    (p, w)
}

#[test]
fn average_batch_from_arrays_equals_per_set_push() {
    for dim in [3, 4] {
        let (m, n) = (37, 5);
        let (p, w) = flat_sets(10 + dim as u64, m, n, dim);
        for weighted in [false, true] {
            let flat =
                AverageBatch::from_arrays(&p, weighted.then_some(&w[..]), m, n, dim).unwrap();
            let mut pushed = AverageBatch::new();
            for i in 0..m {
                let pts: Vec<&[f64]> = p[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
                let ws = if weighted {
                    w[i * n..(i + 1) * n].to_vec()
                } else {
                    vec![1.0; n]
                };
                pushed.push(&pts, &ws).unwrap();
            }
            assert_eq!(flat, pushed, "dim {dim}, weighted {weighted}");
            let out = cpu()
                .evaluate_averages(&flat, &Iteration::default())
                .unwrap();
            out.check().unwrap();
            assert_eq!(out.coords().len(), m * dim);
            for i in 0..m {
                assert_eq!(&out.coords()[i * dim..(i + 1) * dim], out.point(i));
            }
        }
    }
}

#[test]
fn average_batch_outputs_match_weighted_average_and_residuals_are_small() {
    let (m, n, dim) = (50, 4, 4);
    let (p, w) = flat_sets(77, m, n, dim);
    let batch = AverageBatch::from_arrays(&p, Some(&w), m, n, dim).unwrap();
    let out = cpu()
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    assert_eq!(out.backend(), UsedBackend::Cpu);
    let res = out.residuals().expect("averages carry residuals");
    for i in 0..m {
        let pts: Vec<&[f64]> = p[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
        let one =
            sphspline::weighted_average(&pts, &w[i * n..(i + 1) * n], &Default::default()).unwrap();
        let d: f64 = one
            .point
            .iter()
            .zip(out.point(i))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-14, "set {i}: {:?} vs {:?}", one.point, out.point(i));
        assert!(res[i] < 1e-14, "set {i}: residual {:e}", res[i]);
        assert_eq!(out.status()[i], Status::Converged);
    }
}

#[test]
fn average_batch_from_arrays_errors_are_located() {
    let (mut p, w) = flat_sets(5, 4, 3, 3);
    p[(2 * 3 + 1) * 3 + 2] = f64::NAN;
    let e = AverageBatch::from_arrays(&p, Some(&w), 4, 3, 3).unwrap_err();
    assert_eq!(e.locations(), [&Location::Average { index: 2 }]);
    assert_eq!(e.root(), &Error::NonFinitePoint { index: 1 });
    assert_eq!(e.to_string(), "average 2: point 1: not a finite number");

    let (p, mut w) = flat_sets(6, 4, 3, 3);
    w[3 * 3 + 2] = -1.0;
    let e = AverageBatch::from_arrays(&p, Some(&w), 4, 3, 3).unwrap_err();
    assert_eq!(e.locations(), [&Location::Average { index: 3 }]);
    assert!(matches!(e.root(), Error::NegativeWeight { index: 2, .. }));

    for (len, m, n, dim) in [(35, 4, 3, 3), (36, 4, 3, 2), (36, 4, 3, 4)] {
        let e = AverageBatch::from_arrays(&p[..len], None, m, n, dim).unwrap_err();
        assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    }
    let e = AverageBatch::from_arrays(&p, Some(&w[1..]), 4, 3, 3).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e = AverageBatch::from_arrays(&p, None, usize::MAX, 2, 3).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
}

fn flat_curves(seed: u64, m: usize, n: usize, dim: usize) -> Vec<f64> {
    let mut r = rng(seed);
    let mut out = Vec::new();
    for _ in 0..m {
        let c = unit(&mut r, dim);
        for q in points_around(&mut r, &c, n, 50f64.to_radians()) {
            out.extend(q);
        }
    }
    out
}

#[test]
fn curve_batch_from_arrays_equals_per_curve_push() {
    for dim in [3, 4] {
        let (m, n, k) = (6, 7, 3);
        let cps = flat_curves(20 + dim as u64, m, n, dim);
        // Non-uniform clamped knots, a different vector per curve.
        let mut knots = Vec::new();
        for i in 0..m {
            let inner: Vec<f64> = (1..n - k)
                .map(|j| j as f64 + 0.3 * (i as f64 / m as f64))
                .collect();
            let hi = (n - k) as f64;
            knots.extend(std::iter::repeat_n(0.0, k + 1));
            knots.extend(&inner);
            knots.extend(std::iter::repeat_n(hi, k + 1));
        }
        let even =
            CurveBatch::from_arrays(&cps, m, n, dim, k, Some(&knots), Samples::Even(9)).unwrap();
        let ts: Vec<f64> = (0..m)
            .flat_map(|i| [0.0, 0.25 * i as f64, 1.0, 4.0])
            .collect();
        let at =
            CurveBatch::from_arrays(&cps, m, n, dim, k, Some(&knots), Samples::At(&ts)).unwrap();
        let (mut pe, mut pa) = (CurveBatch::new(), CurveBatch::new());
        let per = n + k + 1;
        for i in 0..m {
            let rows: Vec<&[f64]> = cps[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
            let kv = Some(knots[i * per..(i + 1) * per].to_vec());
            pe.push_curve(&rows, k, kv.clone(), 9).unwrap();
            pa.push_curve(&rows, k, kv, 0).unwrap();
        }
        for i in 0..m {
            for &t in &ts[i * 4..(i + 1) * 4] {
                pa.push_sample(i as u32, t).unwrap();
            }
        }
        assert_eq!(even, pe, "dim {dim}");
        assert_eq!(at, pa, "dim {dim}");
        // Against the per-curve path: SphereBSpline::eval of each curve.
        let out = cpu().evaluate_curves(&at, &Iteration::default()).unwrap();
        out.check().unwrap();
        assert_eq!(out.coords().len(), m * 4 * dim);
        for i in 0..m {
            let rows: Vec<&[f64]> = cps[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
            let kv =
                sphspline::KnotVector::new(knots[i * per..(i + 1) * per].to_vec(), k, n).unwrap();
            let curve = SphereBSpline::with_knots(&rows, kv).unwrap();
            for (s, &t) in ts[i * 4..(i + 1) * 4].iter().enumerate() {
                let want = curve.eval(t).unwrap();
                let got = out.point(i * 4 + s);
                let d = want
                    .iter()
                    .zip(got)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                assert!(d < 1e-13, "curve {i}, t = {t}: {want:?} vs {got:?}");
            }
        }
    }
}

#[test]
fn curve_batch_from_arrays_rejects_bad_shapes_and_locates_bad_curves() {
    let cps = flat_curves(3, 3, 4, 3);
    let e = CurveBatch::from_arrays(&cps[1..], 3, 4, 3, 2, None, Samples::Even(4)).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e =
        CurveBatch::from_arrays(&cps, 3, 4, 3, 2, Some(&[0.0; 5]), Samples::Even(4)).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e = CurveBatch::from_arrays(&cps, 3, 4, 3, 2, None, Samples::At(&[0.5; 4])).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e =
        CurveBatch::from_arrays(&cps, 3, 4, 3, 2, None, Samples::At(&[0.5, 0.5, 7.0])).unwrap_err();
    assert_eq!(e.locations()[0], &Location::Curve { index: 2 });
    assert!(matches!(e.root(), Error::OutOfDomain { .. }), "{e:?}");
    let mut bad = cps.clone();
    bad[4 * 3 + 3..4 * 3 + 6].copy_from_slice(&[0.0, 0.0, 0.0]);
    let e = CurveBatch::from_arrays(&bad, 3, 4, 3, 2, None, Samples::Even(4)).unwrap_err();
    assert_eq!(e.locations(), [&Location::Curve { index: 1 }]);
    assert_eq!(e.root(), &Error::ZeroVector { index: 1 });
}

#[test]
fn push_spline_samples_match_the_curve() {
    let cps = flat_curves(8, 1, 6, 4);
    let rows: Vec<&[f64]> = cps.chunks(4).collect();
    let curve = SphereBSpline::new(
        &rows,
        3,
        Some(vec![0., 0., 0., 0., 0.3, 1.1, 2., 2., 2., 2.]),
    )
    .unwrap();
    let mut batch = CurveBatch::new();
    assert_eq!(batch.push_spline(&curve, 17).unwrap(), 0);
    let out = cpu()
        .evaluate_curves(&batch, &Iteration::default())
        .unwrap();
    out.check().unwrap();
    for (j, t) in curve.even_params(17).into_iter().enumerate() {
        let want = curve.eval(t).unwrap();
        let d = want
            .iter()
            .zip(out.point(j))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(d < 1e-13, "sample {j}, t = {t}");
    }
}

#[test]
fn interpolate_each_from_arrays_matches_per_curve_interpolate_and_keeps_good_curves() {
    let (m, n, dim) = (9, 6, 4);
    let mut r = rng(31);
    let mut pts: Vec<f64> = (0..m)
        .flat_map(|_| sphspline::random::path_around(&mut r, dim, n, 60f64.to_radians()))
        .flatten()
        .collect();
    // Curve 4 repeats a point: it fails alone.
    let (a, b) = ((4 * n + 2) * dim, (4 * n + 3) * dim);
    let copy: Vec<f64> = pts[a..a + dim].to_vec();
    pts[b..b + dim].copy_from_slice(&copy);
    let opts = InterpolationParams::default();
    for spec in [Parametrization::Uniform, Parametrization::Centripetal] {
        let rule = InterpolationParams {
            parametrization: spec,
            ..opts.clone()
        };
        let all = interpolate_each(
            &InterpolationSpec::from_arrays(&pts, m, n, dim, None, &rule).unwrap(),
        );
        assert_eq!(all.len(), m);
        for (i, r) in all.iter().enumerate() {
            let rows: Vec<&[f64]> = pts[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
            let one = interpolate(&rows, None, &rule);
            match (r, one) {
                (Ok(x), Ok(y)) => assert_eq!(x, &y, "curve {i}"),
                (Err(e), Err(f)) => {
                    assert_eq!(i, 4, "{e}");
                    assert_eq!(e.locations(), [&Location::Curve { index: 4 }]);
                    assert_eq!(e.root(), f.root());
                }
                (x, y) => panic!("curve {i}: {:?} vs {:?}", x.as_ref().err(), y.err()),
            }
        }
    }
    // Keyframe times.
    let times: Vec<f64> = (0..m * n)
        .map(|j| (j % n) as f64 * 0.5 + (j % 3) as f64 * 0.01 * ((j % n) > 0) as u8 as f64)
        .collect();
    let all = interpolate_each(
        &InterpolationSpec::from_arrays(&pts, m, n, dim, Some(&times), &opts).unwrap(),
    );
    for (i, r) in all.iter().enumerate().filter(|(i, _)| *i != 4) {
        let rows: Vec<&[f64]> = pts[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
        let y = interpolate(&rows, Some(&times[i * n..(i + 1) * n]), &opts).unwrap();
        assert_eq!(r.as_ref().unwrap(), &y, "curve {i}");
    }
    // A shape that does not match is an error naming the array.
    let e = InterpolationSpec::from_arrays(&pts[1..], m, n, dim, None, &opts).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!(
            "invalid parameter: points (m * n * dim): {} numbers, expected {}",
            m * n * dim - 1,
            m * n * dim
        )
    );
    let e = InterpolationSpec::from_arrays(&pts, m, n, dim, Some(&times[1..]), &opts).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("invalid parameter: times (m * n): "),
        "{e}"
    );
    let e = InterpolationSpec::from_arrays(&pts, usize::MAX, 2, dim, None, &opts).unwrap_err();
    assert!(e.to_string().contains("overflows"), "{e}");
}

#[test]
fn check_locates_the_first_failed_average() {
    let h = 0.5f64.sqrt();
    // Set 0 spread (A1 needs many iterations), set 1 antipodal, set 2 fine.
    let p = [
        1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, //
        1.0, 0.0, 0.0, h, h, 0.0, 0.0, 1.0, 0.0,
    ];
    let w = [1.0, 2.0, 3.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0];
    let batch = AverageBatch::from_arrays(&p, Some(&w), 3, 3, 3).unwrap();
    let capped = Iteration {
        algorithm: Algorithm::A1,
        max_iterations: 1,
        ..Iteration::default()
    };
    let out = cpu().evaluate_averages(&batch, &capped).unwrap();
    assert_eq!(out.status()[0], Status::NotConverged);
    let e = out.check().unwrap_err();
    assert_eq!(e.locations(), [&Location::Average { index: 0 }]);
    match e.root() {
        Error::NoConvergence {
            iterations,
            residual,
        } => {
            assert_eq!(*iterations, 1);
            assert!(residual.is_finite() && *residual > 1e-3, "{residual:e}");
        }
        other => panic!("{other:?}"),
    }
    let out = cpu()
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    assert_eq!(
        out.status(),
        [Status::Converged, Status::IllPosed, Status::Converged]
    );
    let e = out.check().unwrap_err();
    assert_eq!(e.locations(), [&Location::Average { index: 1 }]);
    match e.root() {
        Error::IllPosed { margin } => assert!(*margin <= 1e-12, "{margin:e}"),
        other => panic!("{other:?}"),
    }
    assert!(e
        .to_string()
        .starts_with("average 1: points do not lie in an open hemisphere"));
}

#[test]
fn check_locates_the_first_failed_curve_sample() {
    // Curve 1's middle span blends two antipodal points: samples inside it
    // have no average.
    let cps = [
        1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
    ];
    let ts = [0.0, 0.5, 1.0, 0.0, 0.25, 1.0];
    let batch = CurveBatch::from_arrays(&cps, 2, 3, 3, 1, None, Samples::At(&ts)).unwrap();
    let out = cpu()
        .evaluate_curves(&batch, &Iteration::default())
        .unwrap();
    let e = out.check().unwrap_err();
    assert_eq!(
        e.locations(),
        [
            &Location::Curve { index: 1 },
            &Location::Sample {
                index: 1,
                t: Some(0.25)
            }
        ]
    );
    match e.root() {
        Error::IllPosed { margin } => assert!(*margin <= 1e-12, "{margin:e}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(out.status()[4], Status::IllPosed);
    assert_eq!(out.point(4), &[0.0; 3][..]);
}

#[test]
fn engine_for_small_auto_work_stays_on_the_cpu_without_opening_a_device() {
    if std::env::var_os(sphspline::BACKEND_ENV).is_some() {
        eprintln!("skipping: {} is set", sphspline::BACKEND_ENV);
        return;
    }
    let engine = Engine::new(Backend::Auto).unwrap();
    // The device is the process's: another test may have opened it, but
    // this small call must not.
    let before = engine.adapter();
    let (p, w) = flat_sets(1, 10, 3, 3);
    let batch = AverageBatch::from_arrays(&p, Some(&w), 10, 3, 3).unwrap();
    let out = engine
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    assert_eq!(out.backend(), UsedBackend::Cpu);
    assert_eq!(
        engine.backend_for(10, &Iteration::default()),
        UsedBackend::Cpu
    );
    assert_eq!(engine.adapter(), before, "a small call opened a device");
    assert_eq!(Policy::default().for_work(10).backend, Backend::Cpu);
    let bad = Iteration {
        tolerance: -1.0,
        ..Iteration::default()
    };
    assert!(matches!(
        engine.evaluate_averages(&batch, &bad),
        Err(Error::InvalidParameter(_))
    ));
}

/// A wgpu device of the test's own, as an application would hold it.
fn own_device() -> Option<(sphspline::wgpu::Device, sphspline::wgpu::Queue)> {
    use sphspline::wgpu;
    let instance = sphspline::gpu::compute_instance();
    let mut options = wgpu::RequestAdapterOptions::default();
    let adapter = pollster::block_on(instance.request_adapter(&options)).or_else(|_| {
        options.force_fallback_adapter = true;
        pollster::block_on(instance.request_adapter(&options))
    });
    let adapter = match adapter {
        Ok(a) => a,
        Err(e) => {
            sphspline::gpu::skip_gpu_test(&e.to_string());
            return None;
        }
    };
    Some(
        pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .expect("a device on the adapter"),
    )
}

#[test]
fn engine_from_device_runs_on_the_applications_device_and_matches_the_cpu() {
    let Some((device, queue)) = own_device() else {
        return;
    };
    let gpu = Engine::from_device(device, queue, Backend::Gpu).unwrap();
    let (m, n, dim) = (500, 4, 4);
    let (p, w) = flat_sets(44, m, n, dim);
    let batch = AverageBatch::from_arrays(&p, Some(&w), m, n, dim).unwrap();
    let g = gpu
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    assert_eq!(g.backend(), UsedBackend::Gpu);
    g.check().unwrap();
    let c = cpu()
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    for i in 0..m {
        let d = g
            .point(i)
            .iter()
            .zip(c.point(i))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // f32 kernels: a few ulps of f32 on unit vectors.
        assert!(d < 2e-6, "set {i}: {:?} vs {:?}", g.point(i), c.point(i));
    }
    let cps = flat_curves(45, 4, 6, 3);
    let curves = CurveBatch::from_arrays(&cps, 4, 6, 3, 3, None, Samples::Even(33)).unwrap();
    let g = gpu.evaluate_curves(&curves, &Iteration::default()).unwrap();
    let c = cpu()
        .evaluate_curves(&curves, &Iteration::default())
        .unwrap();
    assert_eq!(g.backend(), UsedBackend::Gpu);
    assert_eq!(g.coords().len(), c.coords().len());
    let d = g
        .coords()
        .iter()
        .zip(c.coords())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(d < 2e-6, "max coordinate difference {d:e}");
    // The CPU backend on the same engine type never uses the device.
    let Some((device, queue)) = own_device() else {
        return;
    };
    let on_cpu = Engine::from_device(device, queue, Backend::Cpu).unwrap();
    assert_eq!(
        on_cpu
            .evaluate_curves(&curves, &Iteration::default())
            .unwrap()
            .backend(),
        UsedBackend::Cpu
    );
}

#[test]
fn auto_opens_the_gpu_lazily_for_big_work() {
    if std::env::var_os(sphspline::BACKEND_ENV).is_some() {
        eprintln!("skipping: {} is set", sphspline::BACKEND_ENV);
        return;
    }
    let engine = Engine::new(Policy {
        auto_gpu_min_work: 100,
        ..Policy::default()
    })
    .unwrap();
    let (p, w) = flat_sets(2, 200, 3, 3);
    let batch = AverageBatch::from_arrays(&p, Some(&w), 200, 3, 3).unwrap();
    let out = engine
        .evaluate_averages(&batch, &Iteration::default())
        .unwrap();
    match engine.fallback_reason() {
        None => assert_eq!(out.backend(), UsedBackend::Gpu),
        Some(why) => {
            assert!(
                !sphspline::gpu::gpu_required_for_tests(),
                "CI is set but Auto fell back: {why}"
            );
            assert_eq!(out.backend(), UsedBackend::Cpu);
        }
    }
    out.check().unwrap();
}

/// The public list builders from flat arrays, in every dimension: each
/// request borrows its rows, and the engine's list (the batch on `S^2` and
/// `S^3`, the per-set path elsewhere) agrees with `weighted_average` set by
/// set; a bad set is its own error, at its index, and loses nothing of the
/// others.
#[test]
fn average_requests_from_arrays_match_weighted_average_in_every_dimension() {
    use sphspline::AverageRequest;
    for dim in 2..=6 {
        let (m, n) = (23, 5);
        let (mut p, w) = flat_sets(300 + dim as u64, m, n, dim);
        p[(7 * n + 2) * dim] = f64::INFINITY;
        for weighted in [false, true] {
            let ws = weighted.then_some(&w[..]);
            let sets = AverageRequest::from_arrays(&p, ws, m, n, dim).unwrap();
            assert_eq!(sets.len(), m);
            let out = cpu()
                .evaluate_average_list(&sets, &Iteration::default())
                .unwrap();
            for (i, (r, got)) in sets.iter().zip(&out.averages).enumerate() {
                assert_eq!(r.points, &p[i * n * dim..(i + 1) * n * dim]);
                let pts: Vec<&[f64]> = r.points.chunks(dim).collect();
                let equal = vec![1.0; n];
                let wi = if weighted {
                    &w[i * n..(i + 1) * n]
                } else {
                    &equal[..]
                };
                if i == 7 {
                    let e = got.as_ref().unwrap_err();
                    assert_eq!(e.to_string(), "average 7: point 2: not a finite number");
                    continue;
                }
                let one = sphspline::weighted_average(&pts, wi, &Iteration::default()).unwrap();
                let a = &got.as_ref().unwrap().point;
                let d = a
                    .iter()
                    .zip(&one.point)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
                assert!(
                    d < 1e-14,
                    "dim {dim}, set {i}: {a:?} against {:?}",
                    one.point
                );
            }
            // The bad set never enters the batch.
            let batched: Vec<bool> = (0..m).map(|i| i != 7 && matches!(dim, 3 | 4)).collect();
            assert_eq!(out.batched, batched, "dim {dim}");
        }
    }
}

#[test]
fn average_requests_from_arrays_refuse_bad_shapes() {
    use sphspline::AverageRequest;
    let (p, w) = flat_sets(8, 4, 3, 3);
    for (len, m, n, dim) in [(35, 4, 3, 3), (36, 4, 3, 2), (36, 4, 3, 4)] {
        let e = AverageRequest::from_arrays(&p[..len], None, m, n, dim).unwrap_err();
        assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    }
    let e = AverageRequest::from_arrays(&p, Some(&w[1..]), 4, 3, 3).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid parameter: weights: 11 numbers, expected 12 (m * n)"
    );
    let e = AverageRequest::from_arrays(&p, None, usize::MAX, 2, 3).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    // dim 0 makes any m * n hold no numbers: the weights' count still must fit.
    let e = AverageRequest::from_arrays(&[], Some(&[]), usize::MAX, 4, 0).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e = AverageRequest::from_arrays(&p[..4], None, 4, 1, 1).unwrap_err();
    assert_eq!(e, Error::DimensionTooSmall { found: 1 });
    let e = AverageRequest::from_arrays(&[], None, 3, 0, 3).unwrap_err();
    assert_eq!(e.to_string(), "average 0: no points were given");
    assert!(AverageRequest::from_arrays(&[], None, 0, 5, 3)
        .unwrap()
        .is_empty());
}

/// `SphereBSpline::from_arrays` builds what `SphereBSpline::new` builds row
/// by row, in every dimension; the engine's list samples them as `eval`
/// does; a bad curve is named.
#[test]
fn splines_from_arrays_sample_as_each_curve_evaluates() {
    use sphspline::CurveRequest;
    for dim in 2..=5 {
        let (m, n, k) = (6, 5, 3);
        let cps = flat_curves(400 + dim as u64, m, n, dim);
        let curves = SphereBSpline::from_arrays(&cps, m, n, dim, k, None).unwrap();
        let ts = [0.0, 0.1, 0.37, 0.5, 0.9, 1.0];
        let requests: Vec<CurveRequest> = curves
            .iter()
            .map(|c| CurveRequest {
                curve: c,
                samples: Samples::At(&ts),
            })
            .collect();
        let out = cpu()
            .evaluate_splines(&requests, &Iteration::default())
            .unwrap();
        for (i, c) in curves.iter().enumerate() {
            let rows: Vec<&[f64]> = cps[i * n * dim..(i + 1) * n * dim].chunks(dim).collect();
            let by_hand = SphereBSpline::new(&rows, k, None).unwrap();
            assert_eq!(c, &by_hand);
            let got = out.curves[i].as_ref().unwrap();
            for (j, &t) in ts.iter().enumerate() {
                let want = by_hand.eval(t).unwrap();
                let d = got
                    .point(j)
                    .iter()
                    .zip(&want)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max);
                assert!(d < 1e-14, "dim {dim}, curve {i}, t {t}: {d:e}");
            }
        }
    }
    let mut cps = flat_curves(9, 3, 4, 3);
    cps[(2 * 4 + 1) * 3] = f64::NAN;
    let e = SphereBSpline::from_arrays(&cps, 3, 4, 3, 2, None).unwrap_err();
    assert_eq!(e.locations(), [&Location::Curve { index: 2 }]);
    let e = SphereBSpline::from_arrays(&cps[1..], 3, 4, 3, 2, None).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e = SphereBSpline::from_arrays(&cps, 3, 4, 3, 2, Some(&[0.0; 5])).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
    let e = SphereBSpline::from_arrays(&cps, 3, 4, 3, usize::MAX, None).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e:?}");
}
