//! Integration tests of fitting spline curves on the sphere to noisy data
//! ([`sphspline::fit`]): against the true curve the data were drawn from,
//! against `interpolate`, against closed forms (geodesics, their degrees of
//! freedom), against the objective of the docs evaluated here independently
//! (its minimum and its value), and the invariances (rotations, zero
//! weights). Every bad input is a located error.

use crate::curve_support;
use crate::support;

use curve_support as cs;
use sphspline::fit::roughness;
use sphspline::{
    fit, interpolate, ControlPoints, Error, Fit, FitParams, InterpolationParams, Location,
    Smoothing, SphereBSpline,
};
use support::{angle, dot, mat_vec, norm, unit, Gen};

/// A smooth true curve on `S^(dim-1)`: `count` control points from a random
/// walk, clamped uniform knots on `[0, 1]`.
fn true_curve(g: &mut Gen, dim: usize, count: usize, step: f64) -> SphereBSpline {
    let pts = cs::walk(g, dim, count, step);
    SphereBSpline::new(&pts, 3, None).unwrap()
}

/// `n` noisy samples of `curve` at evenly spaced times on `[0, 1]`: each
/// point moved along a random tangent by `sigma` times a standard normal per
/// tangent coordinate (isotropic Gaussian noise of spread `sigma` radians
/// per direction).
fn noisy_samples(
    g: &mut Gen,
    curve: &SphereBSpline,
    n: usize,
    sigma: f64,
) -> (Vec<f64>, Vec<Vec<f64>>) {
    let t: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
    let y = t
        .iter()
        .map(|&ti| {
            let s = curve.eval(ti).unwrap();
            let mut v = g.gaussian(s.len());
            let k = dot(&v, &s);
            v.iter_mut()
                .zip(&s)
                .for_each(|(x, sk)| *x = sigma * (*x - k * sk));
            cs::exp_at(&s, &v)
        })
        .collect();
    (t, y)
}

/// RMS angle between two curves over 201 evenly spaced times of `[0, 1]`.
fn rms_distance(a: &SphereBSpline, b: &SphereBSpline) -> f64 {
    let n = 201;
    let s: f64 = (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            angle(&a.eval(t).unwrap(), &b.eval(t).unwrap()).powi(2)
        })
        .sum();
    (s / n as f64).sqrt()
}

/// Largest angle between two curves over 201 evenly spaced times of their
/// (common) domain.
fn max_distance(a: &SphereBSpline, b: &SphereBSpline) -> f64 {
    let (lo, hi) = a.domain();
    (0..=200)
        .map(|i| {
            let t = lo + (hi - lo) * i as f64 / 200.0;
            angle(&a.eval(t).unwrap(), &b.eval(t).unwrap())
        })
        .fold(0.0, f64::max)
}

fn params(m: usize, lambda: f64) -> FitParams {
    FitParams {
        control_points: ControlPoints::Count(m),
        smoothing: Smoothing::Fixed(lambda),
        ..FitParams::default()
    }
}

fn fit_at(y: &[Vec<f64>], t: &[f64], w: Option<&[f64]>, p: &FitParams) -> Fit {
    fit(y, Some(t), w, p).unwrap_or_else(|e| panic!("fit failed: {e}"))
}

/// The roughness of the docs, computed here from its formula: Greville
/// abscissae of the knots, second divided differences of the control points
/// by the log map.
fn roughness_ref(curve: &SphereBSpline) -> f64 {
    roughness_and_rounding(curve).0
}

/// [`roughness_ref`] and a bound on the rounding error of any evaluation of
/// it: each difference `D_j` cancels terms of size `S_j = |l_p| / gr + |l_m| / gl`
/// (over `h`), so it is known to about `4 eps S_j / h` (plus the effect of
/// the control points' own rounding) and `h |D_j|^2` to `h (2 |D_j| e + e^2)`
/// with `e` that error.
fn roughness_and_rounding(curve: &SphereBSpline) -> (f64, f64) {
    let k = curve.degree();
    let u = curve.knots().knots();
    let p: Vec<Vec<f64>> = curve.control_points().map(|p| p.to_vec()).collect();
    let m = p.len();
    let xi: Vec<f64> = (0..m)
        .map(|j| u[j + 1..=j + k].iter().sum::<f64>() / k as f64)
        .collect();
    let (mut r, mut err) = (0.0, 0.0);
    for j in 1..m - 1 {
        let (gl, gr) = (xi[j] - xi[j - 1], xi[j + 1] - xi[j]);
        if gl <= 0.0 || gr <= 0.0 {
            continue;
        }
        let h = (gl + gr) / 2.0;
        let (lp, lm) = (cs::log_at(&p[j], &p[j + 1]), cs::log_at(&p[j], &p[j - 1]));
        let d: Vec<f64> = lp
            .iter()
            .zip(&lm)
            .map(|(a, b)| (a / gr + b / gl) / h)
            .collect();
        let dd = dot(&d, &d);
        // The differences' own rounding, and that of the points (about
        // eps each: D_j moves by 1 / (h gr) + 1 / (h gl) per unit move).
        let e = 4.0 * f64::EPSILON * (norm(&lp) / gr + norm(&lm) / gl + 2.0 / gr + 2.0 / gl) / h;
        r += h * dd;
        err += h * (2.0 * dd.sqrt() * e + e * e);
    }
    (r, err)
}

/// The weights as the fit uses them: over their mean on the points of
/// positive weight.
fn normalised(w: &[f64]) -> Vec<f64> {
    let active = w.iter().filter(|&&x| x > 0.0).count() as f64;
    let mean = w.iter().sum::<f64>() / active;
    w.iter().map(|x| x / mean).collect()
}

/// The objective of the docs, from the curve's samples and [`roughness_ref`]
/// (with the weights normalised to mean 1).
fn objective_ref(curve: &SphereBSpline, y: &[Vec<f64>], t: &[f64], w: &[f64], lambda: f64) -> f64 {
    let data: f64 = y
        .iter()
        .zip(t)
        .zip(normalised(w))
        .map(|((yk, &tk), wk)| wk * angle(&curve.eval(tk).unwrap(), yk).powi(2))
        .sum();
    data + lambda * roughness_ref(curve)
}

#[test]
fn fit_error_against_true_curve_falls_with_n_and_is_below_noise() {
    let sigma = 0.02;
    let (mut e100, mut e1000) = (0.0, 0.0);
    for seed in 0..3 {
        let mut g = Gen::new(100 + seed);
        let truth = true_curve(&mut g, 3, 7, 0.5);
        for (n, acc) in [(100, &mut e100), (1000, &mut e1000)] {
            let (t, y) = noisy_samples(&mut g, &truth, n, sigma);
            let f = fit_at(&y, &t, None, &params(7, 0.0));
            let e = rms_distance(&f.curve, &truth);
            assert!(
                e < sigma,
                "seed {seed}, {n} points: error {e:e} not below the noise {sigma}"
            );
            *acc += e / 3.0;
        }
    }
    // Parametric regression: error ~ sigma sqrt(edf / n), so about sqrt(10).
    assert!(
        e100 >= 2.0 * e1000,
        "error 100 points {e100:e}, 1000 points {e1000:e}: not 2x"
    );
}

#[test]
fn fit_without_smoothing_on_interpolation_knots_is_interpolate() {
    let mut g = Gen::new(7);
    for (dim, count) in [(3, 12), (4, 9), (3, 30)] {
        let pts = cs::walk(&mut g, dim, count, 0.4);
        let interp = interpolate(&pts, None, &InterpolationParams::default()).unwrap();
        let p = FitParams {
            control_points: ControlPoints::Knots(interp.curve.knots().knots().to_vec()),
            degree: interp.curve.degree(),
            smoothing: Smoothing::Fixed(0.0),
            ..FitParams::default()
        };
        let f = fit_at(&pts, &interp.params, None, &p);
        let d = max_distance(&f.curve, &interp.curve);
        assert!(
            d <= 1e-12,
            "dim {dim}, {count} points: fit and interpolant differ by {d:e} rad"
        );
        assert!(f.report.max_residual <= 1e-12, "{}", f.report.max_residual);
        assert_eq!(f.report.effective_dof, (count * (dim - 1)) as f64);
    }
}

#[test]
fn fit_recovers_constant_speed_geodesic_exactly_at_any_lambda() {
    let mut g = Gen::new(11);
    for dim in [2, 3, 4, 6] {
        let a = g.unit(dim);
        let v = g.tangent(&a);
        let len = 1.7;
        // Random (sorted) times on [0, 1], both ends included.
        let mut t: Vec<f64> = (0..40).map(|_| g.uniform(0.0, 1.0)).collect();
        t.push(0.0);
        t.push(1.0);
        t.sort_by(f64::total_cmp);
        let on = |s: f64| cs::exp_at(&a, &v.iter().map(|x| s * len * x).collect::<Vec<_>>());
        let y: Vec<Vec<f64>> = t.iter().map(|&s| on(s)).collect();
        for lambda in [0.0, 1e-6, 1e-2, 1.0, 1e3, 1e8, 1e12, 1e100, 1e300] {
            let f = fit_at(&y, &t, None, &params(9, lambda));
            assert!(
                f.report.max_residual < 1e-12,
                "dim {dim} lambda {lambda}: {:e}",
                f.report.max_residual
            );
            for i in 0..=100 {
                let s = i as f64 / 100.0;
                let d = angle(&f.curve.eval(s).unwrap(), &on(s));
                assert!(d < 1e-12, "dim {dim} lambda {lambda} t {s}: {d:e}");
            }
            let r = roughness_ref(&f.curve);
            assert!(r < 1e-20, "dim {dim} lambda {lambda}: roughness {r:e}");
        }
    }
}

/// The great circle through the first and last samples of a curve, and the
/// largest distance of its samples from that circle's plane.
fn off_great_circle(c: &SphereBSpline) -> f64 {
    let (a, b) = (c.eval(0.0).unwrap(), c.eval(1.0).unwrap());
    let n = unit(&[
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]);
    (0..=100)
        .map(|i| dot(&n, &c.eval(i as f64 / 100.0).unwrap()).abs().asin())
        .fold(0.0, f64::max)
}

/// The data part of the objective, `sum_k w_k theta(g(t_k), y_k)^2`, of the
/// constant-speed geodesic `g(t) = exp_a(t l_a(b))` on `[0, 1]`, computed here
/// from its closed form.
fn geodesic_rss(a: &[f64], b: &[f64], y: &[Vec<f64>], t: &[f64], w: &[f64]) -> f64 {
    let v = cs::log_at(a, b);
    y.iter()
        .zip(t)
        .zip(w)
        .map(|((yk, &tk), wk)| {
            let g = cs::exp_at(a, &v.iter().map(|x| tk * x).collect::<Vec<_>>());
            wk * angle(&g, yk).powi(2)
        })
        .sum()
}

/// Asserts that `curve` (clamped knots on `[0, 1]`) is the constant-speed
/// geodesic between its end points and that this geodesic minimises the
/// data term among all constant-speed geodesics: along random tangent moves
/// of both ends the closed-form [`geodesic_rss`] is stationary and convex.
fn assert_best_geodesic(
    g: &mut Gen,
    curve: &SphereBSpline,
    y: &[Vec<f64>],
    t: &[f64],
    w: &[f64],
    ctx: &str,
) {
    let (a, b) = (curve.eval(0.0).unwrap(), curve.eval(1.0).unwrap());
    let v = cs::log_at(&a, &b);
    for i in 0..=100 {
        let s = i as f64 / 100.0;
        let want = cs::exp_at(&a, &v.iter().map(|x| s * x).collect::<Vec<_>>());
        let d = angle(&curve.eval(s).unwrap(), &want);
        assert!(d < 1e-12, "{ctx}: t {s} is {d:e} rad off the geodesic");
    }
    let f0 = geodesic_rss(&a, &b, y, t, w);
    for _ in 0..4 {
        let (da, db) = (g.tangent(&a), g.tangent(&b));
        let moved = |h: f64| {
            let a1 = cs::exp_at(&a, &da.iter().map(|x| h * x).collect::<Vec<_>>());
            let b1 = cs::exp_at(&b, &db.iter().map(|x| h * x).collect::<Vec<_>>());
            geodesic_rss(&a1, &b1, y, t, w)
        };
        let h = 1e-4;
        let (fp, fm) = (moved(h), moved(-h));
        let slope = (fp - fm) / (2.0 * h);
        let curv = (fp - 2.0 * f0 + fm) / (h * h);
        assert!(curv > 0.0, "{ctx}: not a minimum (curvature {curv:e})");
        assert!(
            slope.abs() < 1e-6 * curv,
            "{ctx}: not the best geodesic (slope {slope:e}, curvature {curv:e})"
        );
    }
}

#[test]
fn fit_roughness_falls_with_lambda_to_a_geodesic() {
    let mut g = Gen::new(21);
    let truth = true_curve(&mut g, 3, 8, 0.4);
    let (t, y) = noisy_samples(&mut g, &truth, 300, 0.03);
    let ones = vec![1.0; y.len()];
    let mut last_r = f64::INFINITY;
    let mut last_edf = f64::INFINITY;
    let decades: Vec<i32> = (-8..=14).chain([20, 50, 100, 200, 300]).collect();
    for e in decades {
        let lambda = 10f64.powi(e);
        let f = fit_at(&y, &t, None, &params(20, lambda));
        let (r, rounding) = roughness_and_rounding(&f.curve);
        // The report's roughness is the documented one, to rounding (two
        // evaluations of the same cancelling differences).
        assert!(
            (f.report.roughness - r).abs() <= 2.0 * rounding + 1e-14 * r,
            "lambda {lambda:e}: {} vs {r}",
            f.report.roughness
        );
        // Penalised least squares: R and edf cannot increase with lambda.
        assert!(
            r <= last_r * (1.0 + 1e-9) + rounding,
            "lambda {lambda:e}: roughness {r:e} after {last_r:e}"
        );
        // edf is computed in rounding of relative size cond(A) eps, and
        // cond(A) grows like lambda: up to 1e6 that is far below the change.
        if e <= 6 {
            assert!(
                f.report.effective_dof <= last_edf + 1e-9,
                "lambda {lambda:e}: edf {} after {last_edf}",
                f.report.effective_dof
            );
        }
        last_r = r;
        last_edf = f.report.effective_dof;
        if e >= 10 {
            // The geodesic: no roughness beyond the rounding of its formula,
            // on a great circle, and the best of all constant-speed geodesics.
            assert!(r <= rounding, "lambda {lambda:e}: roughness {r:e}");
            let off = off_great_circle(&f.curve);
            assert!(
                off < 1e-12,
                "fit at lambda {lambda:e} is {off:e} rad off a great circle"
            );
            assert_best_geodesic(
                &mut g,
                &f.curve,
                &y,
                &t,
                &ones,
                &format!("lambda {lambda:e}"),
            );
            // A constant-speed geodesic on S^2 has 4 degrees of freedom.
            assert_eq!(f.report.effective_dof, 4.0, "lambda {lambda:e}");
            // The limit's objective is its data term: R is 0 on the null space.
            assert_eq!(f.report.objective, f.report.rss, "lambda {lambda:e}");
        }
    }
}

#[test]
fn fit_with_large_smoothing_is_continuous_into_the_geodesic_limit() {
    // Below the limit (10^LIMIT_DECADES times the balance) the fit is solved
    // as it stands; above, as its limit. The two agree to O(1 / lambda).
    let mut g = Gen::new(22);
    let truth = true_curve(&mut g, 3, 8, 0.4);
    let (t, y) = noisy_samples(&mut g, &truth, 200, 0.03);
    let limit = fit_at(&y, &t, None, &params(12, 1e300));
    let mut last = f64::INFINITY;
    for e in [0, 2, 4, 6] {
        let f = fit_at(&y, &t, None, &params(12, 10f64.powi(e)));
        let d = max_distance(&f.curve, &limit.curve);
        assert!(
            d < last / 10.0,
            "lambda 1e{e}: {d:e} rad from the limit, not below {last:e} / 10"
        );
        last = d;
    }
    assert!(last < 1e-6, "{last:e}");
}

#[test]
fn fit_minimises_the_documented_objective() {
    let mut g = Gen::new(31);
    let truth = true_curve(&mut g, 3, 6, 0.5);
    let (t, y) = noisy_samples(&mut g, &truth, 120, 0.05);
    let w = g.weights(y.len());
    for lambda in [0.0, 1e-3, 1e-1] {
        let f = fit_at(&y, &t, Some(&w), &params(8, lambda));
        let f0 = objective_ref(&f.curve, &y, &t, &w, lambda);
        assert!(
            (f.report.objective - f0).abs() <= 1e-10 * f0,
            "{} vs {f0}",
            f.report.objective
        );
        let ctrl: Vec<Vec<f64>> = f.curve.control_points().map(|p| p.to_vec()).collect();
        let knots = f.curve.knots().knots().to_vec();
        // Along random tangent directions of all control points, the
        // objective is stationary (central difference ~ 0) and minimal.
        for _ in 0..6 {
            let dirs: Vec<Vec<f64>> = ctrl.iter().map(|p| g.tangent(p)).collect();
            let moved = |h: f64| {
                let pts: Vec<Vec<f64>> = ctrl
                    .iter()
                    .zip(&dirs)
                    .map(|(p, v)| cs::exp_at(p, &v.iter().map(|x| h * x).collect::<Vec<_>>()))
                    .collect();
                let c = SphereBSpline::new(&pts, 3, Some(knots.clone())).unwrap();
                objective_ref(&c, &y, &t, &w, lambda)
            };
            let h = 1e-4;
            let (fp, fm) = (moved(h), moved(-h));
            let slope = (fp - fm) / (2.0 * h);
            let curv = (fp - 2.0 * f0 + fm) / (h * h);
            assert!(
                curv > 0.0,
                "lambda {lambda}: not a minimum (curvature {curv:e})"
            );
            // At a stationary point the slope is O(h^2) of the third derivative.
            assert!(
                slope.abs() < 1e-6 * curv,
                "lambda {lambda}: slope {slope:e}, curvature {curv:e}"
            );
        }
    }
}

#[test]
fn fit_is_rotation_invariant() {
    let mut g = Gen::new(41);
    for dim in [3, 4] {
        let truth = true_curve(&mut g, dim, 6, 0.5);
        let (t, y) = noisy_samples(&mut g, &truth, 150, 0.03);
        let r = g.rotation(dim);
        let yr: Vec<Vec<f64>> = y.iter().map(|p| mat_vec(&r, p)).collect();
        for smoothing in [Smoothing::Fixed(1e-4), Smoothing::Gcv] {
            let p = FitParams {
                control_points: ControlPoints::Count(12),
                smoothing,
                ..FitParams::default()
            };
            let (a, b) = (fit_at(&y, &t, None, &p), fit_at(&yr, &t, None, &p));
            let rel = (a.report.lambda - b.report.lambda).abs() / a.report.lambda;
            assert!(
                rel < 1e-6,
                "dim {dim}: lambda {} vs {}",
                a.report.lambda,
                b.report.lambda
            );
            for i in 0..=100 {
                let s = i as f64 / 100.0;
                let d = angle(
                    &mat_vec(&r, &a.curve.eval(s).unwrap()),
                    &b.curve.eval(s).unwrap(),
                );
                assert!(
                    d < 1e-9,
                    "dim {dim} {smoothing:?} t {s}: rotated fits differ by {d:e}"
                );
            }
        }
    }
}

#[test]
fn fit_zero_weights_equal_dropped_points() {
    let mut g = Gen::new(51);
    let truth = true_curve(&mut g, 3, 6, 0.5);
    let (t, y) = noisy_samples(&mut g, &truth, 200, 0.03);
    let mut w = g.weights(y.len());
    let drop: Vec<bool> = (0..y.len())
        .map(|i| i > 0 && i + 1 < y.len() && g.uniform(0.0, 1.0) < 0.3)
        .collect();
    for (wi, &d) in w.iter_mut().zip(&drop) {
        if d {
            *wi = 0.0;
        }
    }
    let keep = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .zip(&drop)
            .filter(|&(_, &d)| !d)
            .map(|(x, _)| *x)
            .collect()
    };
    let yk: Vec<Vec<f64>> = y
        .iter()
        .zip(&drop)
        .filter(|&(_, &d)| !d)
        .map(|(p, _)| p.clone())
        .collect();
    for smoothing in [
        Smoothing::Fixed(0.0),
        Smoothing::Fixed(1e-3),
        Smoothing::Gcv,
    ] {
        let p = FitParams {
            control_points: ControlPoints::Count(15),
            smoothing,
            ..FitParams::default()
        };
        let a = fit_at(&y, &t, Some(&w), &p);
        let b = fit_at(&yk, &keep(&t), Some(&keep(&w)), &p);
        let d = max_distance(&a.curve, &b.curve);
        assert!(d < 1e-10, "{smoothing:?}: {d:e}");
        assert!((a.report.lambda - b.report.lambda).abs() <= 1e-9 * a.report.lambda.max(1e-300));
        // The dropped points still get their residuals.
        for (i, &dropped) in drop.iter().enumerate() {
            if dropped {
                let want = angle(&a.curve.eval(t[i]).unwrap(), &y[i]);
                assert!((a.residuals[i] - want).abs() < 1e-14);
            }
        }
    }
}

#[test]
fn fit_gcv_lambda_is_within_10x_of_the_best_against_the_truth() {
    for seed in 0..2 {
        let mut g = Gen::new(61 + seed);
        let truth = true_curve(&mut g, 3, 9, 0.5);
        let (t, y) = noisy_samples(&mut g, &truth, 400, 0.04);
        let m = 30;
        let auto = FitParams {
            control_points: ControlPoints::Count(m),
            smoothing: Smoothing::Gcv,
            ..FitParams::default()
        };
        let chosen = fit_at(&y, &t, None, &auto).report.lambda;
        // The oracle: error against the true curve on a fine log grid.
        let mut best = (f64::INFINITY, 0.0);
        for i in 0..=60 {
            let lambda = 10f64.powf(-9.0 + i as f64 * 0.15);
            let f = fit_at(&y, &t, None, &params(m, lambda));
            let e = rms_distance(&f.curve, &truth);
            if e < best.0 {
                best = (e, lambda);
            }
        }
        let ratio = chosen / best.1;
        assert!(
            (0.1..=10.0).contains(&ratio),
            "seed {seed}: GCV chose {chosen:e}, best against the truth {:e} (error {:e})",
            best.1,
            best.0
        );
    }
}

#[test]
fn fit_report_residuals_match_the_curve() {
    let mut g = Gen::new(71);
    let truth = true_curve(&mut g, 3, 6, 0.5);
    let (t, y) = noisy_samples(&mut g, &truth, 90, 0.02);
    let w = g.weights(y.len());
    let f = fit_at(&y, &t, Some(&w), &params(10, 1e-4));
    let res: Vec<f64> = y
        .iter()
        .zip(&t)
        .map(|(p, &s)| angle(&f.curve.eval(s).unwrap(), p))
        .collect();
    for (a, b) in f.residuals.iter().zip(&res) {
        assert!((a - b).abs() < 1e-14);
    }
    let wsum: f64 = w.iter().sum();
    let rms = (res.iter().zip(&w).map(|(r, w)| w * r * r).sum::<f64>() / wsum).sqrt();
    assert!((f.report.rms_residual - rms).abs() < 1e-14 * rms.max(1.0) + 1e-15);
    let max = res.iter().copied().fold(0.0, f64::max);
    assert!(
        (f.report.max_residual - max).abs() < 1e-15,
        "{} vs {max}",
        f.report.max_residual
    );
    assert!(
        (roughness(&f.curve) - roughness_ref(&f.curve)).abs() < 1e-12 * roughness_ref(&f.curve)
    );
    assert!(f.report.effective_dof > 4.0 && f.report.effective_dof < 20.0);
}

#[test]
fn fit_times_from_chord_length_are_normalised_cumulative_angles() {
    let mut g = Gen::new(81);
    let pts = cs::walk(&mut g, 3, 25, 0.2);
    let f = fit(&pts, None, None, &params(6, 1e-3)).unwrap();
    let mut acc = vec![0.0];
    for i in 1..pts.len() {
        acc.push(acc[i - 1] + angle(&pts[i - 1], &pts[i]));
    }
    let total = acc[pts.len() - 1];
    for (a, b) in f.times.iter().zip(&acc) {
        assert!((a - b / total).abs() < 1e-15);
    }
    assert_eq!(f.curve.domain(), (0.0, 1.0));
}

#[test]
fn fit_bad_input_is_a_located_error() {
    let mut g = Gen::new(91);
    let truth = true_curve(&mut g, 3, 6, 0.5);
    let (t, y) = noisy_samples(&mut g, &truth, 40, 0.02);
    let p = params(8, 0.0);
    let err = |y: &[Vec<f64>], t: Option<&[f64]>, w: Option<&[f64]>, p: &FitParams| {
        fit(y, t, w, p).unwrap_err()
    };

    // Fewer points than control points at lambda = 0.
    let e = err(&y[..5], Some(&t[..5]), None, &p);
    assert!(
        matches!(e.root(), Error::TooFewPoints { needed: 8, .. }),
        "{e}"
    );
    // Data only in the first half: control points beyond it have none.
    let e = err(
        &y[..20],
        Some(&t[..20].iter().map(|x| x / 2.0).collect::<Vec<_>>()),
        None,
        &FitParams {
            control_points: ControlPoints::Knots(cs::clamped_uniform(8, 3, 0.0, 1.0)),
            ..p.clone()
        },
    );
    assert!(e.to_string().contains("control point"), "{e}");
    assert!(matches!(e.root(), Error::TooFewPoints { .. }), "{e}");
    // One distinct time, even with smoothing.
    let e = err(&y[..3], Some(&[0.5, 0.5, 0.5]), None, &params(4, 1.0));
    assert!(
        matches!(
            e,
            Error::TooFewPoints {
                needed: 2,
                found: 1
            }
        ),
        "{e}"
    );
    // Times decreasing, or not finite.
    let mut tb = t.clone();
    tb[17] = tb[15];
    let e = err(&y, Some(&tb), None, &p);
    assert!(matches!(e, Error::DecreasingTime { index: 17, .. }), "{e}");
    tb[17] = f64::NAN;
    assert!(matches!(
        err(&y, Some(&tb), None, &p),
        Error::InvalidParams { index: 17 }
    ));
    assert!(matches!(
        err(&y, Some(&t[1..]), None, &p),
        Error::TimesMismatch {
            points: 40,
            times: 39,
            closed: false
        }
    ));
    // Weights: all zero, negative, not finite, wrong length.
    let mut w = vec![1.0; y.len()];
    assert!(matches!(
        err(&y, Some(&t), Some(&vec![0.0; y.len()]), &p),
        Error::ZeroTotalWeight
    ));
    w[3] = -1.0;
    assert!(matches!(
        err(&y, Some(&t), Some(&w), &p),
        Error::NegativeWeight { index: 3, .. }
    ));
    w[3] = f64::INFINITY;
    assert!(matches!(
        err(&y, Some(&t), Some(&w), &p),
        Error::NonFiniteWeight { index: 3 }
    ));
    assert!(matches!(
        err(&y, Some(&t), Some(&w[1..]), &p),
        Error::LengthMismatch { .. }
    ));
    // Points: not finite, zero.
    let mut yb = y.clone();
    yb[9][1] = f64::NAN;
    assert!(matches!(
        err(&yb, Some(&t), None, &p),
        Error::NonFinitePoint { index: 9 }
    ));
    yb[9] = vec![0.0; 3];
    assert!(matches!(
        err(&yb, Some(&t), None, &p),
        Error::ZeroVector { index: 9 }
    ));
    // Data round a great circle: no open hemisphere.
    let ring: Vec<Vec<f64>> = (0..30)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 30.0;
            vec![a.cos(), a.sin(), 0.0]
        })
        .collect();
    let e = err(&ring, None, None, &params(6, 1.0));
    assert!(matches!(e.root(), Error::IllPosed { .. }), "{e}");
    assert!(e.to_string().contains("positive weight"), "{e}");
    // A time outside the knots given.
    let e = err(
        &y,
        Some(&t),
        None,
        &FitParams {
            control_points: ControlPoints::Knots(cs::clamped_uniform(8, 3, 0.0, 0.9)),
            ..p.clone()
        },
    );
    assert!(
        matches!(e.root(), Error::OutOfDomain { .. })
            && matches!(e.locations()[..], [Location::DataPoint { index: 36, .. }]),
        "{e}"
    );
    // Too few knots for the degree.
    let e = err(
        &y,
        Some(&t),
        None,
        &FitParams {
            control_points: ControlPoints::Knots(vec![0.0, 0.0, 1.0, 1.0]),
            ..p.clone()
        },
    );
    assert!(matches!(e, Error::InvalidKnots(_)), "{e}");
    // Knobs.
    assert!(matches!(
        err(&y, Some(&t), None, &params(8, -1.0)),
        Error::InvalidParameter(_)
    ));
    assert!(matches!(
        err(&y, Some(&t), None, &params(8, f64::NAN)),
        Error::InvalidParameter(_)
    ));
    assert!(matches!(
        err(
            &y,
            Some(&t),
            None,
            &FitParams {
                degree: 0,
                ..p.clone()
            }
        ),
        Error::InvalidParameter(_)
    ));
    assert!(matches!(
        err(&y, Some(&t), None, &params(3, 0.0)),
        Error::InvalidParameter(_)
    ));
    assert!(matches!(
        err(&[] as &[Vec<f64>], None, None, &p),
        Error::Empty
    ));
    // Not one of these left a NaN behind: a good fit still works.
    assert!(fit(&y, Some(&t), None, &p).is_ok());
}

#[test]
fn fit_does_not_depend_on_the_scale_of_the_weights() {
    let mut g = Gen::new(24);
    let truth = true_curve(&mut g, 3, 6, 0.5);
    let (t, y) = noisy_samples(&mut g, &truth, 30, 0.03);
    let even = g.weights(y.len());
    // One weight 1e12 times the others: the fit is then pinned to that
    // point, and the other points hardly count (so little that the smallest
    // smoothings of the GCV grid do not converge: GCV skips them).
    let mut heavy = even.clone();
    heavy[11] *= 1e12;
    let cases = [
        ("even", &even, Smoothing::Fixed(0.0)),
        ("even", &even, Smoothing::Fixed(1e-3)),
        ("even", &even, Smoothing::Fixed(1e12)),
        ("even", &even, Smoothing::Gcv),
        ("one 1e12", &heavy, Smoothing::Gcv),
    ];
    for (name, w, smoothing) in cases {
        let p = FitParams {
            control_points: ControlPoints::Count(8),
            smoothing,
            ..FitParams::default()
        };
        let base =
            fit(&y, Some(&t), Some(w), &p).unwrap_or_else(|e| panic!("{name}, {smoothing:?}: {e}"));
        for c in [1e-12, 1e15, 1e-300, 1e290] {
            let ctx = format!("{name} weights times {c:e}, {smoothing:?}");
            let wc: Vec<f64> = w.iter().map(|x| c * x).collect();
            let f = fit(&y, Some(&t), Some(&wc), &p).unwrap_or_else(|e| panic!("{ctx}: {e}"));
            let d = max_distance(&f.curve, &base.curve);
            assert!(d < 1e-12, "{ctx}: {d:e} rad from the fit at scale 1");
            let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
            assert!(rel(f.report.lambda, base.report.lambda) < 1e-12, "{ctx}");
            assert!(rel(f.report.rss, base.report.rss) < 1e-10, "{ctx}");
            // edf (and so the GCV score) carries rounding of relative size
            // cond(A) eps, large with one weight 1e12 times the others.
            let edf_tol = if name == "even" { 1e-8 } else { 1e-4 };
            assert!(
                rel(f.report.effective_dof, base.report.effective_dof) < edf_tol,
                "{ctx}"
            );
            assert!(rel(f.report.gcv, base.report.gcv) < edf_tol, "{ctx}");
        }
        if name == "one 1e12" {
            // Pinned: the curve passes through the heavy point.
            assert!(base.residuals[11] < 1e-9, "{}", base.residuals[11]);
        }
    }
}

/// The GCV score of the docs, `V = n RSS / (n - edf)^2`, computed here:
/// `n = d` times the number of points of positive weight (`d + 1`
/// coordinates each), `RSS = sum_k w_k theta(s(t_k), y_k)^2` from the
/// returned curve and the data, the weights normalised to mean 1 over the
/// points of positive weight. Returns `(V, RSS)`.
fn gcv_ref(f: &Fit, y: &[Vec<f64>], t: &[f64], w: &[f64], edf: f64) -> (f64, f64) {
    let rss: f64 = y
        .iter()
        .zip(t)
        .zip(normalised(w))
        .map(|((yk, &tk), wk)| wk * angle(&f.curve.eval(tk).unwrap(), yk).powi(2))
        .sum();
    let d = (y[0].len() - 1) as f64;
    let n = d * w.iter().filter(|&&x| x > 0.0).count() as f64;
    (n * rss / ((n - edf) * (n - edf)), rss)
}

/// Issue 24: the report's GCV score and RSS are the formula of the docs
/// ([`gcv_ref`]), recomputed from the returned curve and the data, at fixed
/// smoothings across the range (least squares, between, the geodesic limit)
/// and at the one GCV chooses; and the chosen one scores, by that formula,
/// no worse than fits half a decade and a decade either side.
///
/// Tolerance: the RSS here comes from fresh `f64` evaluations of the curve,
/// each angle `theta_k` (of size 0.03) accurate to a few `eps`, so its
/// square to about `1e-14` relative; the score inherits that.
#[test]
fn fit_gcv_score_is_its_formula_at_every_lambda() {
    for dim in [3usize, 4] {
        let mut g = Gen::new(2404 + dim as u64);
        let truth = true_curve(&mut g, dim, 7, 0.4);
        let (t, y) = noisy_samples(&mut g, &truth, 60, 0.03);
        let mut w = g.weights(y.len());
        for i in [5, 17, 40] {
            w[i] = 0.0;
        }
        let fixed = [0.0, 1e-7, 1e-5, 1e-3, 1e-1, 1e14];
        let smoothings = fixed
            .iter()
            .map(|&l| Smoothing::Fixed(l))
            .chain([Smoothing::Gcv]);
        for smoothing in smoothings {
            let p = FitParams {
                control_points: ControlPoints::Count(12),
                smoothing,
                ..FitParams::default()
            };
            let f = fit_at(&y, &t, Some(&w), &p);
            let ctx = format!("S^{}, {smoothing:?}, lambda {:e}", dim - 1, f.report.lambda);
            let (v, rss) = gcv_ref(&f, &y, &t, &w, f.report.effective_dof);
            assert!(
                (f.report.rss - rss).abs() <= 1e-12 * rss,
                "{ctx}: rss {:e}, here {rss:e}",
                f.report.rss
            );
            assert!(
                (f.report.gcv - v).abs() <= 1e-12 * v,
                "{ctx}: gcv {:e}, here {v:e}",
                f.report.gcv
            );
            if smoothing == Smoothing::Gcv {
                for e in [-1.0, -0.5, 0.5, 1.0] {
                    let lambda = f.report.lambda * 10f64.powf(e);
                    let other = fit_at(&y, &t, Some(&w), &{
                        let mut q = p.clone();
                        q.smoothing = Smoothing::Fixed(lambda);
                        q
                    });
                    let (vo, _) = gcv_ref(&other, &y, &t, &w, other.report.effective_dof);
                    assert!(
                        v <= vo,
                        "{ctx}: lambda {lambda:e} scores {vo:e}, better than the chosen {v:e}"
                    );
                }
            }
        }
    }
}

/// The trace of the hat matrix by central differences of step `h`: each
/// data point `y_k` moved by `+-h` along each vector `e` of `bases[k]` (an
/// orthonormal basis of its tangent plane), the data refitted with `p`,
/// and `e . (s+(t_k) - s-(t_k)) / 2h` (the fitted point's response along
/// the same direction) summed over all points and directions.
fn hat_trace(
    y: &[Vec<f64>],
    t: &[f64],
    w: &[f64],
    p: &FitParams,
    bases: &[Vec<Vec<f64>>],
    h: f64,
) -> f64 {
    let mut sum = 0.0;
    for (k, basis) in bases.iter().enumerate() {
        for e in basis {
            let moved = |sign: f64| {
                let mut yk = y.to_vec();
                let step: Vec<f64> = e.iter().map(|x| sign * h * x).collect();
                yk[k] = cs::exp_at(&y[k], &step);
                fit_at(&yk, t, Some(w), p).curve.eval(t[k]).unwrap()
            };
            let (plus, minus) = (moved(1.0), moved(-1.0));
            let along: f64 = plus
                .iter()
                .zip(&minus)
                .zip(e)
                .map(|((a, b), ek)| ek * (a - b))
                .sum();
            sum += along / (2.0 * h);
        }
    }
    sum
}

/// A random orthonormal basis of the tangent plane at each point.
fn tangent_bases(g: &mut Gen, y: &[Vec<f64>]) -> Vec<Vec<Vec<f64>>> {
    y.iter()
        .map(|yk| {
            let mut basis: Vec<Vec<f64>> = Vec::new();
            for _ in 0..yk.len() - 1 {
                let mut e = g.tangent(yk);
                for b in &basis {
                    let c = dot(&e, b);
                    e.iter_mut().zip(b).for_each(|(x, bk)| *x -= c * bk);
                }
                basis.push(unit(&e));
            }
            basis
        })
        .collect()
}

/// Issue 24: the effective degrees of freedom are the trace of the hat
/// matrix, measured by finite differences ([`hat_trace`]), at smoothings
/// from least squares (`m d`) through the range where edf falls to the
/// geodesic limit (`2 d`, solved directly), on `S^2` and `S^3`, 15
/// weighted points.
///
/// The data lie on a constant-speed geodesic, which every `lambda` fits
/// exactly (module docs of `sphspline::fit`): there the residuals and the
/// penalty's residuals vanish, so the Gauss-Newton matrix `A` of the edf
/// is the Hessian of the objective and the linearised hat matrix the exact
/// derivative of the fit; the finite-difference trace `T(h)` differs from
/// edf only by the differences' error. That is `c h^2` of truncation,
/// estimated by `(T(2h) - T(h)) / 3` (allowed three times over), plus the
/// refits' own error, at most their step tolerance `1e-14` rad per fit,
/// over `2h` per entry.
#[test]
fn fit_effective_dof_is_a_finite_difference_trace_of_the_hat_matrix() {
    let mut g = Gen::new(2405);
    let h = 1e-4;
    let mut worst: f64 = 0.0;
    for dim in [3usize, 4] {
        let a = g.unit(dim);
        let v = g.tangent(&a);
        let mut t: Vec<f64> = (0..13).map(|_| g.uniform(0.0, 1.0)).collect();
        t.extend([0.0, 1.0]);
        t.sort_by(f64::total_cmp);
        let y: Vec<Vec<f64>> = t
            .iter()
            .map(|&s| cs::exp_at(&a, &v.iter().map(|x| s * 1.2 * x).collect::<Vec<_>>()))
            .collect();
        let w = g.weights(y.len());
        let bases = tangent_bases(&mut g, &y);
        let entries = (y.len() * (dim - 1)) as f64;
        let mut seen = Vec::new();
        for lambda in [0.0, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 1e12] {
            let p = FitParams {
                step_tolerance: 1e-14,
                ..params(6, lambda)
            };
            let edf = fit_at(&y, &t, Some(&w), &p).report.effective_dof;
            let (t1, t2) = (
                hat_trace(&y, &t, &w, &p, &bases, h),
                hat_trace(&y, &t, &w, &p, &bases, 2.0 * h),
            );
            let tol = (t2 - t1).abs() + entries * 2.0 * 1e-14 / (2.0 * h);
            let err = (t1 - edf).abs();
            assert!(
                err <= tol,
                "S^{}, lambda {lambda:e}: edf {edf}, trace {t1} (step 2h: {t2}), \
                 difference {err:e}, tolerance {tol:e}",
                dim - 1
            );
            worst = worst.max(err / tol);
            seen.push(edf);
        }
        // The range is covered: from m d down to the geodesic's 2 d.
        let d = (dim - 1) as f64;
        assert_eq!(seen[0], 6.0 * d);
        assert_eq!(*seen.last().unwrap(), 2.0 * d);
        assert!(seen.windows(2).all(|p| p[1] < p[0]), "{seen:?}");
    }
    println!("edf against the trace of the hat matrix: worst difference/tolerance {worst:.3}");
}
