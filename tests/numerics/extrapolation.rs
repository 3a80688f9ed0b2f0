//! Extrapolation (`SphereBSpline::with_extrapolation`, issue 21 item 3):
//! samples outside the domain continue the end span's basis polynomials.
//!
//! The references are independent of the crate: the end span's weights
//! are the polynomial through the values of the Cox-de Boor recursion
//! (`curve_support`, written out there) at `k + 1` points inside the span, continued by
//! Lagrange's formula; the averages are the 192-bit ones of
//! `support::reference`; on `S^1` the average of angles is their weighted
//! mean in closed form.

use crate::curve_support::cox_de_boor;
use crate::support::reference::Reference;
use crate::support::{angle, norm, Gen};
use proptest::prelude::*;
use sphspline::{interpolate, Error, InterpolationParams, Iteration, SphereBSpline};

/// The weights `N_(s-k..=s)` of span `s`'s polynomial piece at any `t`:
/// each is a polynomial of degree `k` on the span, so its values at the
/// `k + 1` Chebyshev points of the open span determine it (Lagrange).
fn piece_weights(knots: &[f64], k: usize, s: usize, t: f64) -> Vec<f64> {
    let (a, b) = (knots[s], knots[s + 1]);
    let nodes: Vec<f64> = (0..=k)
        .map(|j| {
            let c = ((2 * j + 1) as f64 * std::f64::consts::PI / (2 * k + 2) as f64).cos();
            0.5 * (a + b) + 0.5 * (b - a) * c
        })
        .collect();
    (s - k..=s)
        .map(|i| {
            nodes
                .iter()
                .enumerate()
                .map(|(j, &x)| {
                    let l: f64 = nodes
                        .iter()
                        .enumerate()
                        .filter(|&(m, _)| m != j)
                        .map(|(_, &y)| (t - y) / (x - y))
                        .product();
                    cox_de_boor(knots, i, k, k, x) * l
                })
                .sum()
        })
        .collect()
}

/// The first and last non-empty spans.
fn end_spans(c: &SphereBSpline) -> (usize, usize) {
    let u = c.knots().knots();
    let k = c.degree();
    let spans: Vec<usize> = (k..c.len()).filter(|&s| u[s] < u[s + 1]).collect();
    (spans[0], *spans.last().unwrap())
}

/// The 192-bit reference at `t` outside the domain: the average with the
/// continued weights, Newton started from the reference's own value at
/// the end (then at points a tenth of the way, so that it follows the
/// branch from the end, not another critical point).
fn reference_outside(c: &SphereBSpline, t: f64) -> Vec<f64> {
    let (lo, hi) = c.domain();
    let (first, last) = end_spans(c);
    let (s, end) = if t < lo { (first, lo) } else { (last, hi) };
    let k = c.degree();
    let u = c.knots().knots();
    let pts: Vec<Vec<f64>> = (s - k..=s).map(|j| c.control_point(j).to_vec()).collect();
    let mut r = Reference::new();
    let mut q: Option<Vec<f64>> = None;
    for j in 0..=10 {
        let tj = end + (t - end) * j as f64 / 10.0;
        let w = piece_weights(u, k, s, tj);
        q = Some(r.average_from(&pts, &w, q.as_deref()).0);
    }
    q.unwrap()
}

/// Ten keys on `S^3` (a gentle orientation path, about 12 degrees of
/// rotation a step) interpolated at times `0..=9`.
fn keys_curve(seed: u64) -> SphereBSpline {
    let mut g = Gen::new(seed);
    let mut p = g.unit(4);
    let mut pts = vec![p.clone()];
    for _ in 1..10 {
        p = g.near(&p, 0.1);
        pts.push(p.clone());
    }
    let times: Vec<f64> = (0..10).map(f64::from).collect();
    interpolate(&pts, Some(&times), &InterpolationParams::default())
        .unwrap()
        .curve
}

#[test]
fn outside_the_domain_is_an_error_unless_extrapolating() {
    let c = keys_curve(1);
    for t in [-1.0, -1e-8, 9.0 + 1e-8, 11.0] {
        match c.eval(t) {
            Err(Error::OutOfDomain { lo, hi, .. }) => assert_eq!((lo, hi), (0.0, 9.0)),
            other => panic!("t = {t}: {other:?}"),
        }
    }
    // Within the rounding slack of an end: that end (never refused).
    for (t, end) in [(-8.0 * f64::EPSILON, 0.0), (9.0 + 8.0 * f64::EPSILON, 9.0)] {
        let got = c.eval(t).unwrap();
        let want = c.eval(end).unwrap();
        assert!(angle(&got, &want) <= 1e-15, "t = {t}");
    }
    assert!(!c.extrapolates());
    assert!(c.clone().with_extrapolation(true).extrapolates());
}

/// scipy's own test times: `t0 - 1e-8`, `-1` and `t_end + 2`, against the
/// 192-bit average of the continued weights.
#[test]
fn extrapolated_samples_match_the_reference() {
    for seed in 0..4 {
        let c = keys_curve(10 + seed).with_extrapolation(true);
        for t in [-1e-8, -1.0, -0.25, 9.5, 11.0] {
            let got = c.eval(t).unwrap();
            let want = reference_outside(&c, t);
            let err = angle(&got, &want);
            assert!(err <= 1e-14, "seed {seed}, t = {t}: off by {err:e} rad");
        }
        // eval_many (one sweep, in and out of the domain) gives the same
        // samples as eval one at a time.
        let ts = [-1.0, -0.5, 0.0, 4.5, 9.0, 10.0, 11.0];
        let many = c.eval_many(&ts, &Iteration::default()).unwrap();
        for (t, p) in ts.iter().zip(&many) {
            assert!(
                angle(p, &c.eval(*t).unwrap()) <= 1e-15,
                "seed {seed}, t = {t}"
            );
        }
    }
}

/// The value and the velocity from inside and from outside agree at both
/// ends; outside, the velocity is the derivative of the extrapolated
/// samples (central differences).
#[test]
fn extrapolation_is_continuous_at_the_ends() {
    for seed in 0..4 {
        let c = keys_curve(20 + seed).with_extrapolation(true);
        for (end, out) in [(0.0, -1.0), (9.0, 1.0)] {
            let h = 1e-10;
            let inside = c.derivatives(end).unwrap();
            let outside = c.derivatives(end + out * h).unwrap();
            let dv: Vec<f64> = inside
                .velocity
                .iter()
                .zip(&outside.velocity)
                .map(|(a, b)| a - b)
                .collect();
            assert!(
                angle(&inside.point, &outside.point) <= 1e-9,
                "seed {seed}, end {end}"
            );
            assert!(
                norm(&dv) <= 1e-9 * norm(&inside.velocity).max(1.0),
                "seed {seed}, end {end}: velocities differ by {:e}",
                norm(&dv)
            );
            let t = end + out * 0.7;
            let d = 1e-5;
            let (a, b) = (c.eval(t - d).unwrap(), c.eval(t + d).unwrap());
            let fd: Vec<f64> = a.iter().zip(&b).map(|(x, y)| (y - x) / (2.0 * d)).collect();
            let v = c.velocity(t).unwrap();
            let diff: Vec<f64> = v.iter().zip(&fd).map(|(x, y)| x - y).collect();
            assert!(
                norm(&diff) <= 1e-8 * norm(&v).max(1.0),
                "seed {seed}, t = {t}"
            );
        }
    }
}

/// Far out the negative weights leave no average: a clear error naming
/// where the continuation failed, never a NaN; past the step cap too.
#[test]
fn no_extrapolated_average_is_a_clear_error() {
    let c = keys_curve(30).with_extrapolation(true);
    let mut failed = None;
    for i in 1..200 {
        let t = 9.0 + i as f64;
        match c.eval(t) {
            Ok(p) => assert!(p.iter().all(|x| x.is_finite()) && (norm(&p) - 1.0).abs() < 1e-14),
            Err(e) => {
                failed = Some((t, e));
                break;
            }
        }
    }
    let (t, e) = failed.expect("a cubic's continued weights fail within 200 widths");
    match e.root() {
        Error::NoExtrapolation { t: at, end, near } => {
            assert_eq!((*at, *end), (t, 9.0));
            assert!(*near > 9.0 && *near <= t, "near = {near}");
        }
        other => panic!("t = {t}: {other:?}"),
    }
    assert!(e.to_string().contains("too far outside"), "{e}");
    let far = 9.0 + 1e6;
    assert!(matches!(
        c.eval(far).unwrap_err().root(),
        Error::NoExtrapolation { .. }
    ));
    assert!(matches!(
        c.eval(f64::NAN).unwrap_err().root(),
        Error::OutOfDomain { .. }
    ));
}

/// A closed curve's period has no end: outside it stays out of domain.
#[test]
fn closed_curves_do_not_extrapolate() {
    let pts = [
        [1.0, 0.0, 2.0],
        [0.0, 1.0, 2.0],
        [-1.0, 0.0, 2.0],
        [0.0, -1.0, 2.0],
    ];
    let c = SphereBSpline::closed(&pts, 3, None)
        .unwrap()
        .with_extrapolation(true);
    assert!(matches!(
        c.eval(1.5).unwrap_err().root(),
        Error::OutOfDomain { .. }
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// On `S^1` the average of points at angles `a_i` is the point at
    /// `sum w_i a_i` (the critical point of `sum w_i (x - a_i)^2 / 2`, with
    /// Hessian `sum w_i = 1`), negative weights included, while every
    /// `|x - a_i| < pi`: random cubic curves on a random great circle of
    /// `S^1`, random knots, `t` up to two spans outside.
    #[test]
    fn extrapolation_on_a_circle_is_the_continued_mean_angle(
        angles in prop::collection::vec(-0.4f64..0.4, 4..9),
        gaps in prop::collection::vec(0.2f64..1.0, 16),
        out in -2.0f64..2.0,
    ) {
        let k = 3;
        let n = angles.len();
        let mut a = vec![0.0];
        for d in &angles[1..] {
            let last = *a.last().unwrap();
            a.push(last + d);
        }
        let mut knots = vec![0.0; k + 1];
        for g in &gaps[..n - k - 1] {
            let last = *knots.last().unwrap();
            knots.push(last + g);
        }
        let end = *knots.last().unwrap() + gaps[15];
        knots.extend(std::iter::repeat_n(end, k + 1));
        let pts: Vec<[f64; 2]> = a.iter().map(|x| [x.cos(), x.sin()]).collect();
        let c = SphereBSpline::new(&pts, k, Some(knots.clone())).unwrap().with_extrapolation(true);
        let (first, last) = end_spans(&c);
        let (s, from) = if out < 0.0 { (first, 0.0) } else { (last, end) };
        let width = knots[s + 1] - knots[s];
        let t = from + out * width;
        prop_assume!(t < 0.0 || t > end);
        let mean = |t: f64| -> f64 {
            piece_weights(&knots, k, s, t).iter().zip(&a[s - k..=s]).map(|(w, x)| w * x).sum()
        };
        // The branch followed from the end stays where the closed form holds.
        let ok = (0..=64).all(|j| {
            let tj = from + (t - from) * j as f64 / 64.0;
            let x = mean(tj);
            a[s - k..=s].iter().all(|ai| (x - ai).abs() < 3.0)
        });
        prop_assume!(ok);
        let x = mean(t);
        let p = c.eval(t).unwrap();
        let err = angle(&p, &[x.cos(), x.sin()]);
        let scale = piece_weights(&knots, k, s, t).iter().map(|w| w.abs()).sum::<f64>();
        prop_assert!(err <= 1e-14 * scale, "t = {}: off by {:e} (weights' scale {})", t, err, scale);
    }
}
