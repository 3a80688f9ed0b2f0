//! Integration tests of spherical spline interpolation
//! ([`sphspline::interpolate`], by rule or at given times): the curve
//! passes through its points (measured by evaluating it independently),
//! both solvers find the same curve, the parameters and averaged knots
//! follow their formulas (computed here from the angles), the flat limit is
//! the Euclidean interpolant (solved here with an own collocation matrix),
//! and every bad input is an error naming what went wrong.

use crate::curve_support;
use crate::support;

use curve_support as cs;
use sphspline::interpolate::{averaged_knots, parameters};
use sphspline::{
    interpolate, interpolate_each, Construction, Error, Interpolant, InterpolationParams,
    InterpolationSpec, Parametrization, Refine, Solver, SphereBSpline,
};
use support::{angle, unit, Gen};

const PARAMETRIZATIONS: [Parametrization; 3] = [
    Parametrization::Uniform,
    Parametrization::Chordal,
    Parametrization::Centripetal,
];

const SOLVERS: [Solver; 3] = [Solver::FixedPoint, Solver::Collocation, Solver::Newton];

/// The classic interpolant by `solver` (`refine = never`: most tests here
/// are of the classic solvers; those of refinement say `refine`).
fn params(solver: Solver, parametrization: Parametrization) -> InterpolationParams {
    InterpolationParams {
        solver,
        parametrization,
        refine: Refine::Never,
        ..InterpolationParams::default()
    }
}

/// Largest error seen, with its case.
#[derive(Default)]
struct Worst {
    err: f64,
    at: String,
}

impl Worst {
    fn see(&mut self, err: f64, at: impl FnOnce() -> String) {
        if err > self.err || self.at.is_empty() {
            self.err = self.err.max(err);
            self.at = at();
        }
    }
}

/// The largest miss `max_i angle(curve.eval(t_i), c_i)`, evaluating the
/// curve afresh (not the solver's own samples).
fn miss(r: &Interpolant, points: &[Vec<f64>], times: &[f64]) -> f64 {
    times
        .iter()
        .zip(points)
        .map(|(&t, c)| angle(&r.curve.eval(t).unwrap(), c))
        .fold(0.0, f64::max)
}

/// The largest angle between corresponding control points of two curves.
fn control_gap(a: &SphereBSpline, b: &SphereBSpline) -> f64 {
    assert_eq!(a.len(), b.len());
    a.control_points()
        .zip(b.control_points())
        .map(|(p, q)| angle(p, q))
        .fold(0.0, f64::max)
}

/// Parameters from the angles between consecutive points, computed here.
fn own_parameters(points: &[Vec<f64>], kind: Parametrization) -> Vec<f64> {
    let mut t = vec![0.0];
    for w in points.windows(2) {
        let d = angle(&w[0], &w[1]);
        let step = match kind {
            Parametrization::Uniform => 1.0,
            Parametrization::Chordal => d,
            Parametrization::Centripetal => d.sqrt(),
        };
        t.push(t.last().unwrap() + step);
    }
    let total = *t.last().unwrap();
    t.iter().map(|x| x / total).collect()
}

/// Knots by averaging (Piegl & Tiller eq. 9.8), written out here.
fn own_averaged_knots(t: &[f64], k: usize) -> Vec<f64> {
    let n = t.len() - 1;
    let mut u = vec![t[0]; k + 1];
    for j in 1..=n - k {
        let mut s = 0.0;
        for ti in &t[j..j + k] {
            s += ti;
        }
        u.push(s / k as f64);
    }
    u.extend(vec![t[n]; k + 1]);
    u
}

/// Interpolation points: a random walk with steps of 10 to 40 degrees.
fn walk_points(g: &mut Gen, dim: usize, count: usize) -> Vec<Vec<f64>> {
    cs::walk(g, dim, count, 40f64.to_radians())
}

#[test]
fn interpolants_pass_through_their_points_with_both_solvers() {
    let mut g = Gen::new(41);
    let (mut wmiss, mut wgap, mut wpar) = (Worst::default(), Worst::default(), Worst::default());
    let mut iters = [(0usize, 0usize); SOLVERS.len()];
    for &dim in &[3, 4, 6] {
        for count in 2..=30 {
            // S^3 and S^5: every third count, to keep the run short.
            if dim != 3 && count % 3 != 2 && count != 30 {
                continue;
            }
            let pts = walk_points(&mut g, dim, count);
            for kind in PARAMETRIZATIONS {
                let ctx = format!("S^{} {count} points {kind:?}", dim - 1);
                let want_t = own_parameters(&pts, kind);
                let want_u = own_averaged_knots(&want_t, 3.min(count - 1));
                let mut curves = Vec::new();
                for (s, solver) in SOLVERS.into_iter().enumerate() {
                    let r = interpolate(&pts, None, &params(solver, kind))
                        .unwrap_or_else(|e| panic!("{ctx} {solver:?}: {e}"));
                    assert_eq!(r.curve.degree(), 3.min(count - 1), "{ctx}");
                    assert_eq!(r.curve.domain(), (0.0, 1.0), "{ctx}");
                    let e = miss(&r, &pts, &r.params);
                    let tol = 1e-14 + 1e-15;
                    assert!(e <= tol, "{ctx} {solver:?}: misses a point by {e:e} rad");
                    assert!(
                        r.residual <= 1e-14,
                        "{ctx} {solver:?}: residual {:e}",
                        r.residual
                    );
                    wmiss.see(e, || format!("{ctx} {solver:?}"));
                    for (a, b) in r.params.iter().zip(&want_t) {
                        let d = (a - b).abs();
                        assert!(d <= 4e-16, "{ctx}: parameters {:?} vs {want_t:?}", r.params);
                        wpar.see(d, || ctx.clone());
                    }
                    for (a, b) in r.curve.knots().knots().iter().zip(&want_u) {
                        assert!(
                            (a - b).abs() <= 4e-16,
                            "{ctx}: knots {:?} vs {want_u:?}",
                            r.curve.knots().knots()
                        );
                    }
                    for (p, c) in r.points.iter().zip(&pts) {
                        assert!(
                            angle(p, c) <= 3e-16,
                            "{ctx}: points are returned normalised"
                        );
                    }
                    iters[s].0 += r.iterations;
                    iters[s].1 += 1;
                    curves.push(r.curve);
                }
                let gap = curves[1..]
                    .iter()
                    .map(|c| control_gap(&curves[0], c))
                    .fold(0.0, f64::max);
                assert!(
                    gap <= 1e-13,
                    "{ctx}: the solvers' control points differ by {gap:e} rad"
                );
                wgap.see(gap, || ctx.clone());
            }
        }
    }
    println!(
        "through the points: worst miss {:e} rad ({})",
        wmiss.err, wmiss.at
    );
    println!(
        "solvers agree: worst control point gap {:e} rad ({})",
        wgap.err, wgap.at
    );
    println!("parameters: worst difference {:e} ({})", wpar.err, wpar.at);
    for (s, (n, c)) in SOLVERS.iter().zip(iters) {
        println!(
            "{s:?}: mean iterations {:.1} over {c} interpolations",
            n as f64 / c as f64
        );
    }
}

#[test]
fn interpolate_at_keyframe_times() {
    let mut g = Gen::new(42);
    let (mut wmiss, mut wgap) = (Worst::default(), Worst::default());
    for &dim in &[3, 4, 6] {
        for count in [2, 3, 4, 5, 8, 13, 21, 30] {
            let pts = walk_points(&mut g, dim, count);
            // Keyframes from a random start, the time between two keys
            // proportional to their distance times a random factor: the
            // speed changes by up to 2.5 times from one key to the next.
            let mut times = vec![g.uniform(-5.0, 5.0)];
            while times.len() < count {
                let i = times.len();
                let gap = angle(&pts[i - 1], &pts[i]) * g.uniform(0.6, 1.5);
                times.push(times.last().unwrap() + gap);
            }
            let ctx = format!("S^{} {count} points at {times:?}", dim - 1);
            let mut curves = Vec::new();
            for solver in SOLVERS {
                let p = params(solver, Parametrization::Uniform);
                let r = interpolate(&pts, Some(&times), &p)
                    .unwrap_or_else(|e| panic!("{ctx} {solver:?}: {e}"));
                assert_eq!(
                    r.params, times,
                    "{ctx}: the keyframe times are the parameters"
                );
                assert_eq!(r.curve.domain(), (times[0], times[count - 1]), "{ctx}");
                let want_u = own_averaged_knots(&times, 3.min(count - 1));
                for (a, b) in r.curve.knots().knots().iter().zip(&want_u) {
                    assert!((a - b).abs() <= 1e-15 * (1.0 + b.abs()), "{ctx}: knots");
                }
                let e = miss(&r, &pts, &times);
                assert!(
                    e <= 1.1e-14,
                    "{ctx} {solver:?}: misses a point by {e:e} rad"
                );
                wmiss.see(e, || format!("{ctx} {solver:?}"));
                curves.push(r.curve);
            }
            let gap = curves[1..]
                .iter()
                .map(|c| control_gap(&curves[0], c))
                .fold(0.0, f64::max);
            assert!(
                gap <= 1e-13,
                "{ctx}: the solvers' control points differ by {gap:e} rad"
            );
            wgap.see(gap, || ctx.clone());
        }
    }
    println!("keyframes: worst miss {:e} rad ({})", wmiss.err, wmiss.at);
    println!(
        "keyframes: worst control point gap {:e} rad ({})",
        wgap.err, wgap.at
    );
}

#[test]
fn parameters_follow_the_angles() {
    let mut g = Gen::new(43);
    let mut worst = Worst::default();
    for &dim in &[2, 3, 4, 6] {
        for count in [2, 3, 5, 10, 30] {
            // Uneven steps, from 0.1 to 120 degrees.
            let mut pts = vec![g.unit(dim)];
            while pts.len() < count {
                let p = pts.last().unwrap().clone();
                let a = g.uniform(0.1, 120.0).to_radians();
                let v: Vec<f64> = g.tangent(&p).iter().map(|x| a * x).collect();
                pts.push(cs::exp_at(&p, &v));
            }
            let flat: Vec<f64> = pts.iter().flatten().copied().collect();
            for kind in PARAMETRIZATIONS {
                let got = parameters(&flat, dim, kind).unwrap();
                let want = own_parameters(&pts, kind);
                assert_eq!(got.len(), count);
                assert_eq!(got[0], 0.0);
                assert_eq!(got[count - 1], 1.0);
                assert!(got.windows(2).all(|w| w[1] > w[0]), "{kind:?}: {got:?}");
                for (a, b) in got.iter().zip(&want) {
                    let d = (a - b).abs();
                    assert!(d <= 4e-16, "S^{} {kind:?}: {got:?} vs {want:?}", dim - 1);
                    worst.see(d, || format!("S^{} {count} {kind:?}", dim - 1));
                }
                if kind == Parametrization::Uniform {
                    for (i, x) in got.iter().enumerate() {
                        assert!((x - i as f64 / (count - 1) as f64).abs() <= 2e-16);
                    }
                }
            }
        }
    }
    println!(
        "parameters: worst difference {:e} ({})",
        worst.err, worst.at
    );
}

#[test]
fn averaged_knots_follow_piegl_tiller() {
    let mut g = Gen::new(44);
    for k in 1..=5 {
        for count in k + 1..=k + 12 {
            let mut t = vec![g.uniform(-3.0, 3.0)];
            while t.len() < count {
                t.push(t.last().unwrap() + g.uniform(0.01, 1.0));
            }
            let u = averaged_knots(&t, k);
            let want = own_averaged_knots(&t, k);
            assert_eq!(u.len(), count + k + 1, "k = {k}, {count} parameters");
            for (a, b) in u.iter().zip(&want) {
                assert!(
                    (a - b).abs() <= 1e-15 * (1.0 + b.abs()),
                    "k = {k}: {u:?} vs {want:?}"
                );
            }
            // Clamped ends, and Schoenberg-Whitney: every t_i lies where its
            // basis function N_i is positive (by the Cox-de Boor recursion).
            assert!(
                u[..=k].iter().all(|&x| x == t[0]) && u[count..].iter().all(|&x| x == t[count - 1])
            );
            for (i, &ti) in t.iter().enumerate() {
                let n = cs::cox_de_boor(&u, i, k, k, ti);
                assert!(
                    n > 0.0,
                    "k = {k}: N_{i}(t_{i}) = {n} for knots {u:?}, t = {t:?}"
                );
            }
        }
    }
}

/// `sin((1 - tau) theta) / sin(theta) a + sin(tau theta) / sin(theta) b`.
fn slerp_closed_form(a: &[f64], b: &[f64], tau: f64) -> Vec<f64> {
    let th = angle(a, b);
    let (fa, fb) = (
        ((1.0 - tau) * th).sin() / th.sin(),
        (tau * th).sin() / th.sin(),
    );
    a.iter().zip(b).map(|(x, y)| fa * x + fb * y).collect()
}

#[test]
fn few_points_lower_the_degree() {
    let mut g = Gen::new(45);
    for &dim in &[3, 4, 6] {
        for (count, requested, degree) in [
            (2, 3, 1),
            (3, 3, 2),
            (4, 3, 3),
            (5, 3, 3),
            (4, 5, 3),
            (2, 1, 1),
            (3, 2, 2),
        ] {
            let pts = walk_points(&mut g, dim, count);
            let p = InterpolationParams {
                degree: requested,
                ..InterpolationParams::default()
            };
            let r = interpolate(&pts, None, &p).unwrap();
            let ctx = format!("S^{} {count} points, degree {requested} asked", dim - 1);
            assert_eq!(r.curve.degree(), degree, "{ctx}");
            assert_eq!(r.requested_degree, requested, "{ctx}");
            assert_eq!(r.degree_lowered(), degree < requested, "{ctx}");
            assert!(miss(&r, &pts, &r.params) <= 1.1e-14, "{ctx}");
            if count == 2 {
                // Two points: the geodesic arc between them.
                for j in 0..=10 {
                    let tau = j as f64 / 10.0;
                    let e = angle(
                        &r.curve.eval(tau).unwrap(),
                        &slerp_closed_form(&pts[0], &pts[1], tau),
                    );
                    assert!(e <= 1e-15, "{ctx} tau = {tau}: {e:e} rad from slerp");
                }
            }
        }
        // Degree 1 through many points: the control points are the points.
        let pts = walk_points(&mut g, dim, 9);
        let r = interpolate(
            &pts,
            None,
            &InterpolationParams {
                degree: 1,
                ..InterpolationParams::default()
            },
        )
        .unwrap();
        assert!(!r.degree_lowered());
        for (p, c) in r.curve.control_points().zip(&pts) {
            assert!(
                angle(p, c) <= 1e-15,
                "S^{}: degree-1 control points",
                dim - 1
            );
        }
    }
}

/// A point of `S^2` at latitude and longitude in degrees.
fn lat_lon(lat: f64, lon: f64) -> Vec<f64> {
    let (la, lo) = (lat.to_radians(), lon.to_radians());
    vec![la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin()]
}

/// The talk's Figures 2 and 3: four and ten points on `S^2`, interpolated
/// with equally spaced and with chord-length knots. The ten points circle
/// the sphere, some on the back side.
#[test]
fn seed_talk_examples_converge() {
    let four = vec![
        lat_lon(0.0, 0.0),
        lat_lon(50.0, 40.0),
        lat_lon(10.0, 110.0),
        lat_lon(-40.0, 150.0),
    ];
    // Ten points 34 to 46 degrees apart, waving around the equator through
    // 342 degrees of longitude.
    let ten: Vec<Vec<f64>> = (0..10)
        .map(|i| lat_lon(30.0 * (0.9 * i as f64).sin(), 38.0 * i as f64))
        .collect();
    for (name, pts) in [("four", &four), ("ten", &ten)] {
        for kind in [Parametrization::Uniform, Parametrization::Chordal] {
            let mut curves = Vec::new();
            for solver in SOLVERS {
                let r = interpolate(pts, None, &params(solver, kind))
                    .unwrap_or_else(|e| panic!("{name} points {kind:?} {solver:?}: {e}"));
                let e = miss(&r, pts, &r.params);
                println!(
                    "{name} points, {:>8} knots, {solver:?}: {} iterations, residual {:e}, measured miss {e:e} rad",
                    kind.name(),
                    r.iterations,
                    r.residual
                );
                assert!(e <= 1.1e-14, "{name} {kind:?} {solver:?}: miss {e:e}");
                assert!(r.iterations < 500);
                curves.push(r.curve);
            }
            assert!(
                curves[1..]
                    .iter()
                    .all(|c| control_gap(&curves[0], c) <= 1e-13),
                "{name} {kind:?}"
            );
        }
    }
}

/// In the flat limit the interpolant is the Euclidean one: control points
/// `A^(-1) c` (collocation matrix `A_ij = N_j(t_i)` from the Cox-de Boor
/// recursion, solved by Gaussian elimination), normalised. The spherical
/// curve differs from the normalised Euclidean B-spline by `O(eps^3)`, and so
/// do the control points (times the conditioning of `A`).
#[test]
fn flat_limit_is_the_euclidean_interpolant() {
    let mut g = Gen::new(46);
    let mut ratios = Vec::new();
    for &dim in &[3, 4, 6] {
        for count in [4, 7, 12] {
            let c = g.unit(dim);
            // A gently curving path through the tangent plane at c.
            let ea = g.tangent(&c);
            let mut eb = g.tangent(&c);
            let k = support::dot(&eb, &ea);
            eb.iter_mut().zip(&ea).for_each(|(x, y)| *x -= k * y);
            let eb = unit(&eb);
            let dirs: Vec<Vec<f64>> = (0..count)
                .map(|i| {
                    let s = 2.0 * i as f64 / (count - 1) as f64 - 1.0 + g.uniform(-0.05, 0.05);
                    ea.iter()
                        .zip(&eb)
                        .map(|(x, y)| s * x + 0.5 * s * s * y)
                        .collect()
                })
                .collect();
            let err_at = |eps: f64| -> f64 {
                let pts: Vec<Vec<f64>> = dirs
                    .iter()
                    .map(|v| cs::exp_at(&c, &v.iter().map(|x| eps * x).collect::<Vec<_>>()))
                    .collect();
                let r = interpolate(&pts, None, &InterpolationParams::default()).unwrap();
                let u = r.curve.knots().knots().to_vec();
                let a: Vec<Vec<f64>> = r.params.iter().map(|&t| cs::basis_all(&u, 3, t)).collect();
                let mut worst = 0.0f64;
                let cols: Vec<Vec<f64>> = (0..dim)
                    .map(|k| {
                        let b: Vec<f64> = pts.iter().map(|p| p[k]).collect();
                        support::solve(&a, &b).unwrap()
                    })
                    .collect();
                for (j, p) in r.curve.control_points().enumerate() {
                    let q: Vec<f64> = cols.iter().map(|col| col[j]).collect();
                    let e = angle(p, &unit(&q));
                    worst = worst.max(e);
                }
                let tol = 100.0 * eps.powi(3) + 1e-14;
                assert!(worst <= tol, "S^{} {count} points eps {eps:e}: control points {worst:e} rad from the Euclidean interpolant", dim - 1);
                worst
            };
            let (e2, e3) = (err_at(1e-2), err_at(1e-3));
            err_at(1e-4);
            if e2 > 1e-11 {
                let ratio = e2 / e3;
                assert!(
                    (400.0..2500.0).contains(&ratio),
                    "S^{} {count}: errors {e2:e}, {e3:e}: ratio {ratio} not ~1000",
                    dim - 1
                );
                ratios.push(ratio);
            }
        }
    }
    println!("flat limit: control point error ratio eps 1e-2 / 1e-3: {ratios:?}");
}

#[test]
fn consecutive_duplicates_need_times_or_uniform_parameters() {
    let mut g = Gen::new(47);
    let pts = walk_points(&mut g, 3, 5);
    let mut dup = pts.clone();
    dup[2] = dup[1].clone();
    // Chord length and centripetal parameters give the two one parameter:
    // an error that says to give times.
    for kind in [Parametrization::Chordal, Parametrization::Centripetal] {
        for solver in SOLVERS {
            let e = interpolate(&dup, None, &params(solver, kind)).unwrap_err();
            assert_eq!(
                e.root(),
                &Error::DuplicatePoints { index: 1 },
                "{kind:?} {solver:?}: {e:?}"
            );
            assert!(e.to_string().contains("give times"), "{e}");
        }
    }
    // The same direction at another length is the same point.
    let scaled = vec![pts[0].clone(), pts[0].iter().map(|x| 3.0 * x).collect()];
    let e = interpolate(&scaled, None, &InterpolationParams::default()).unwrap_err();
    assert_eq!(e.root(), &Error::DuplicatePoints { index: 0 });
    // A hold: with times (or uniform parameters) the curve passes through
    // the point at both, measured afresh, and leaves it in between.
    let times = [0.0, 1.0, 2.0, 3.0, 4.0];
    for solver in SOLVERS {
        let auto = |kind| InterpolationParams {
            refine: Refine::Auto,
            ..params(solver, kind)
        };
        let r = interpolate(&dup, Some(&times), &auto(Parametrization::Chordal)).unwrap();
        assert!(miss(&r, &dup, &times) <= 1.1e-14, "{solver:?}");
        let u = interpolate(&dup, None, &auto(Parametrization::Uniform)).unwrap();
        assert!(miss(&u, &dup, &u.params) <= 1.1e-14, "{solver:?}");
    }
    // Newton's classic interpolant exists for this hold.
    let r = interpolate(
        &dup,
        Some(&times),
        &params(Solver::Newton, Parametrization::Chordal),
    )
    .unwrap();
    assert_eq!(r.construction, Construction::Classic);
    // Returning to an earlier point (not consecutive) is fine.
    let looped = vec![
        pts[0].clone(),
        pts[1].clone(),
        pts[2].clone(),
        pts[0].clone(),
    ];
    let r = interpolate(&looped, None, &InterpolationParams::default()).unwrap();
    assert!(miss(&r, &looped, &r.params) <= 1.1e-14);
}

/// Ten equal keys (at times, or uniform parameters) give the constant
/// curve: every sample is the key, bit for bit, at any parameter; and a
/// key held over three times inside a path is passed at each.
#[test]
fn constant_and_held_keys() {
    let mut g = Gen::new(2101);
    for dim in [3, 4] {
        let c = g.unit(dim);
        let same = vec![c.clone(); 10];
        let times: Vec<f64> = (0..10).map(|i| 0.5 * i as f64).collect();
        for r in [
            interpolate(&same, Some(&times), &InterpolationParams::default()).unwrap(),
            interpolate(
                &same,
                None,
                &params(Solver::Newton, Parametrization::Uniform),
            )
            .unwrap(),
        ] {
            let (lo, hi) = r.curve.domain();
            for i in 0..=50 {
                let t = lo + (hi - lo) * i as f64 / 50.0;
                assert_eq!(r.curve.eval(t).unwrap(), c, "t {t}");
            }
        }
        let mut held = walk_points(&mut g, dim, 8);
        held[4] = held[3].clone();
        held[5] = held[3].clone();
        let times: Vec<f64> = (0..8).map(f64::from).collect();
        let r = interpolate(&held, Some(&times), &InterpolationParams::default()).unwrap();
        assert!(miss(&r, &held, &times) <= 1.1e-14);
    }
}

#[test]
fn bad_keyframe_times_are_rejected() {
    let pts = walk_points(&mut Gen::new(48), 4, 4);
    let p = InterpolationParams::default();
    let cases: [(Vec<f64>, usize); 6] = [
        (vec![0.0, 1.0, 1.0, 2.0], 2),
        (vec![0.0, 2.0, 1.0, 3.0], 2),
        (vec![3.0, 2.0, 1.0, 0.0], 1),
        (vec![0.0, f64::NAN, 1.0, 2.0], 1),
        (vec![0.0, 1.0, 2.0, f64::INFINITY], 3),
        (vec![f64::NEG_INFINITY, 1.0, 2.0, 3.0], 0),
    ];
    for (times, index) in cases {
        let e = interpolate(&pts, Some(&times), &p).unwrap_err();
        assert_eq!(e.root(), &Error::InvalidParams { index }, "{times:?}");
    }
    // Times, not weights: its own variant (issue 8).
    let e = interpolate(&pts, Some(&[0.0, 1.0, 2.0]), &p).unwrap_err();
    assert_eq!(
        e.root(),
        &Error::TimesMismatch {
            points: 4,
            times: 3,
            closed: false
        },
        "{e:?}"
    );
}

#[test]
fn antipodal_neighbours_are_refused() {
    let mut g = Gen::new(49);
    for &dim in &[3, 4, 6] {
        let a = g.unit(dim);
        let minus_a: Vec<f64> = a.iter().map(|x| -x).collect();
        let b = cs::exp_at(
            &a,
            &g.tangent(&a).iter().map(|x| 0.6 * x).collect::<Vec<_>>(),
        );
        let c = cs::exp_at(
            &minus_a,
            &g.tangent(&minus_a)
                .iter()
                .map(|x| 0.6 * x)
                .collect::<Vec<_>>(),
        );
        for pts in [
            vec![a.clone(), minus_a.clone()],
            vec![b.clone(), a.clone(), minus_a.clone(), c.clone()],
        ] {
            for kind in PARAMETRIZATIONS {
                for solver in SOLVERS {
                    let ctx = format!("S^{} {} points {kind:?} {solver:?}", dim - 1, pts.len());
                    let classic = params(solver, kind);
                    let auto = InterpolationParams {
                        refine: Refine::Auto,
                        ..params(solver, kind)
                    };
                    // Refinement has no shortest arc to refine along: an
                    // error saying so.
                    let e = interpolate(&pts, None, &auto).unwrap_err();
                    assert!(
                        matches!(e.root(), Error::AntipodalPoints { .. }),
                        "{ctx}: {e:?}"
                    );
                    assert!(e.to_string().contains("antipodal"), "{e}");
                    match interpolate(&pts, None, &classic) {
                        // The solver's iterates leave every open hemisphere
                        // (named Infeasible), or the curve built from them
                        // has a span without one.
                        Err(e) => assert!(
                            matches!(
                                e.root(),
                                Error::IllPosed { .. } | Error::Infeasible { left: true, .. }
                            ),
                            "{ctx}: {e:?}"
                        ),
                        Ok(r) => panic!(
                            "{ctx}: an interpolant through antipodal neighbours was returned; eval(mid) = {:?}",
                            r.curve.eval(0.5 * (r.params[0] + r.params[1]))
                        ),
                    }
                }
            }
        }
    }
}

/// Wide curves (steps up to 60 degrees, control points well over 90
/// degrees apart): a full collocation step can overshoot and cycle here; both
/// solvers must still converge, to the same curve.
#[test]
fn wide_curves_converge_with_both_solvers() {
    let mut g = Gen::new(60);
    let mut worst = Worst::default();
    for &dim in &[3, 4] {
        for rep in 0..12 {
            let count = 6 + rep % 7;
            let pts = cs::walk(&mut g, dim, count, 60f64.to_radians());
            let ctx = format!("S^{} {count} points", dim - 1);
            let mut curves = Vec::new();
            for solver in SOLVERS {
                let r = interpolate(&pts, None, &params(solver, Parametrization::Chordal))
                    .unwrap_or_else(|e| panic!("{ctx} {solver:?}: {e}"));
                let e = miss(&r, &pts, &r.params);
                assert!(
                    e <= 1.1e-14,
                    "{ctx} {solver:?}: misses a point by {e:e} rad"
                );
                curves.push(r.curve);
            }
            let gap = curves[1..]
                .iter()
                .map(|c| control_gap(&curves[0], c))
                .fold(0.0, f64::max);
            assert!(
                gap <= 1e-13,
                "{ctx}: the solvers' control points differ by {gap:e} rad"
            );
            worst.see(gap, || ctx.clone());
        }
    }
    println!(
        "wide curves: worst control point gap {:e} rad ({})",
        worst.err, worst.at
    );
}

#[test]
fn iteration_cap_gives_no_convergence_with_the_residual() {
    let mut g = Gen::new(50);
    let pts = cs::walk(&mut g, 3, 10, 60f64.to_radians());
    for solver in SOLVERS {
        let full = interpolate(&pts, None, &params(solver, Parametrization::Chordal)).unwrap();
        assert!(
            full.iterations >= 2,
            "{solver:?}: {} iterations",
            full.iterations
        );
        let mut last = f64::INFINITY;
        // Every cap early on, then every tenth (the fixed point takes ~170).
        let caps =
            (1..full.iterations).filter(|&c| c <= 20 || c % 10 == 0 || c + 1 == full.iterations);
        for cap in caps {
            let p = InterpolationParams {
                max_iterations: cap,
                ..params(solver, Parametrization::Chordal)
            };
            match interpolate(&pts, None, &p).unwrap_err().root() {
                Error::NoConvergence {
                    iterations,
                    residual,
                } => {
                    assert_eq!(*iterations, cap, "{solver:?}");
                    assert!(
                        residual.is_finite() && *residual > 1e-14 && *residual < 1.0,
                        "{solver:?} cap {cap}: residual {residual:e}"
                    );
                    if solver != Solver::FixedPoint || cap > 3 {
                        assert!(
                            *residual <= last,
                            "{solver:?} cap {cap}: residual {residual:e} after {last:e}"
                        );
                    }
                    last = *residual;
                }
                e => panic!("{solver:?} cap {cap}: expected NoConvergence, got {e:?}"),
            }
            // Named at a point (issue 21: every failure names its item).
            let e = interpolate(&pts, None, &p).unwrap_err();
            assert!(
                matches!(e.locations()[..], [sphspline::Location::InterpolationPoint { iteration, .. }] if *iteration == cap),
                "{e:?}"
            );
        }
        println!(
            "{solver:?}: {} iterations; residual one before the end {last:e}",
            full.iterations
        );
        let p = InterpolationParams {
            max_iterations: full.iterations,
            ..params(solver, Parametrization::Chordal)
        };
        assert_eq!(interpolate(&pts, None, &p).unwrap(), full);
    }
}

#[test]
fn too_few_points_and_bad_parameters_are_rejected() {
    let one = vec![vec![0.0, 0.0, 1.0]];
    let e = interpolate(&one, None, &InterpolationParams::default()).unwrap_err();
    assert!(matches!(e.root(), Error::InvalidParameter(_)), "{e:?}");
    let e = interpolate(&one, Some(&[0.0]), &InterpolationParams::default()).unwrap_err();
    assert!(matches!(e.root(), Error::InvalidParameter(_)), "{e:?}");
    let none: Vec<Vec<f64>> = vec![];
    assert_eq!(
        interpolate(&none, None, &InterpolationParams::default())
            .unwrap_err()
            .root(),
        &Error::Empty
    );
    let pts = walk_points(&mut Gen::new(51), 3, 5);
    for p in [
        InterpolationParams {
            tolerance: 0.0,
            ..InterpolationParams::default()
        },
        InterpolationParams {
            tolerance: f64::NAN,
            ..InterpolationParams::default()
        },
        InterpolationParams {
            tolerance: -1e-10,
            ..InterpolationParams::default()
        },
        InterpolationParams {
            max_iterations: 0,
            ..InterpolationParams::default()
        },
    ] {
        let e = interpolate(&pts, None, &p).unwrap_err();
        assert!(
            matches!(e.root(), Error::InvalidParameter(_)),
            "{p:?}: {e:?}"
        );
    }
    let mut bad = pts.clone();
    bad[3][1] = f64::NAN;
    assert_eq!(
        interpolate(&bad, None, &InterpolationParams::default())
            .unwrap_err()
            .root(),
        &Error::NonFinitePoint { index: 3 }
    );
    bad[3] = vec![0.0; 3];
    assert_eq!(
        interpolate(&bad, None, &InterpolationParams::default())
            .unwrap_err()
            .root(),
        &Error::ZeroVector { index: 3 }
    );
}

/// Four points 120 degrees of longitude apart with uniform parameters: the
/// collocation step overshoots and, damped, crawls (a 3e-3 rad miss after
/// 500 iterations); Newton's method converges in a few steps to the same
/// curve the talk's fixed point reaches in about 120.
#[test]
fn newton_converges_where_the_collocation_step_stalls() {
    let ll = [[-5.0f64, -60.0], [12.0, -48.0], [38.0, 15.0], [-18.0, 62.0]];
    let pts: Vec<Vec<f64>> = ll
        .iter()
        .map(|[la, lo]| {
            let (la, lo) = (la.to_radians(), lo.to_radians());
            vec![la.cos() * lo.cos(), la.cos() * lo.sin(), la.sin()]
        })
        .collect();
    // The collocation step does stall here: no convergence in the default
    // 500 iterations, a miss still above 1e-3 rad.
    // (Located at the point missed most.)
    match interpolate(
        &pts,
        None,
        &params(Solver::Collocation, Parametrization::Uniform),
    )
    .map_err(|e| e.root().clone())
    {
        Err(Error::NoConvergence { residual, .. }) => {
            assert!(residual > 1e-3, "collocation miss {residual:e}")
        }
        other => panic!("the collocation step should stall: {other:?}"),
    }
    let newton = interpolate(
        &pts,
        None,
        &params(Solver::Newton, Parametrization::Uniform),
    )
    .unwrap();
    assert!(newton.iterations <= 10, "{} iterations", newton.iterations);
    let e = miss(&newton, &pts, &newton.params);
    assert!(e <= 1.1e-14, "misses a point by {e:e} rad");
    let fixed = interpolate(
        &pts,
        None,
        &params(Solver::FixedPoint, Parametrization::Uniform),
    )
    .unwrap();
    let gap = control_gap(&newton.curve, &fixed.curve);
    assert!(
        gap <= 1e-13,
        "Newton and the fixed point differ by {gap:e} rad"
    );
}

/// The largest miss after each of the first `iterations` solver iterations
/// (1, 2, ...): the run is capped at `m` iterations with a tolerance no
/// iterate reaches, and `Error::NoConvergence` reports the miss there.
fn miss_history(points: &[Vec<f64>], solver: Solver, degree: usize, iterations: usize) -> Vec<f64> {
    (1..=iterations)
        .map(|m| {
            let p = InterpolationParams {
                degree,
                solver,
                tolerance: 1e-300,
                max_iterations: m,
                refine: Refine::Never,
                ..InterpolationParams::default()
            };
            match interpolate(points, None, &p).map_err(|e| e.root().clone()) {
                Err(Error::NoConvergence {
                    iterations,
                    residual,
                }) => {
                    assert_eq!(iterations, m);
                    residual
                }
                // Converged even to the unreachable tolerance: the miss is
                // exactly zero (on S^1 one Newton step is exact and the
                // sample solves start from the targets), below any floor.
                Ok(it) if it.iterations <= m && it.residual <= 1e-300 => it.residual,
                other => panic!("capped at {m} iterations: {other:?}"),
            }
        })
        .collect()
}

/// Whether `history` converges quadratically near the solution: every step
/// from a miss at most `near` to one above the rounding floor `floor` has
/// `e_(m+1) <= SQUARING * e_m^2` (radians), and the floor is reached. (A
/// linear rate `e_(m+1) = rho e_m` breaks this once `e_m < rho / SQUARING`.)
fn quadratic(history: &[f64], near: f64, floor: f64) -> Result<usize, String> {
    const SQUARING: f64 = 10.0;
    let mut steps = 0;
    for w in history.windows(2) {
        if w[0] <= near && w[1] > floor {
            if w[1] > SQUARING * w[0] * w[0] {
                return Err(format!(
                    "{:e} -> {:e} (square {:e})",
                    w[0],
                    w[1],
                    w[0] * w[0]
                ));
            }
            steps += 1;
        }
    }
    if !history.iter().any(|&e| e <= floor) {
        return Err(format!("floor {floor:e} never reached"));
    }
    Ok(steps)
}

#[test]
fn newton_solver_converges_quadratically() {
    // Degrees 2 to 5, 30 to 200 points, on S^1, S^2 and S^3: near the
    // solution (misses below 1e-3 rad) the largest miss squares from one
    // iteration to the next, up to a factor of 10 (Newton's method with the
    // exact Jacobian; the factor seen is at most about 3), until rounding. The
    // same check fails for the collocation step (linear rate), so it can
    // tell the two apart.
    let mut g = Gen::new(95);
    let floor = 1e-13;
    let mut squared_steps = 0;
    for &dim in &[2usize, 3, 4] {
        for degree in 2..=5 {
            for &count in &[30usize, 200] {
                let points = if dim == 2 {
                    // A walk on S^1 that keeps its direction (one that turns
                    // back makes cusps, where high degrees overshoot).
                    let mut phi = 0.0;
                    (0..count)
                        .map(|_| {
                            phi += g.uniform(0.05, 0.4);
                            vec![phi.cos(), phi.sin()]
                        })
                        .collect()
                } else {
                    cs::walk(&mut g, dim, count, 25f64.to_radians())
                };
                let history = miss_history(&points, Solver::Newton, degree, 6);
                match quadratic(&history, 1e-3, floor) {
                    Ok(steps) => squared_steps += steps,
                    Err(e) => panic!(
                        "dim {dim}, degree {degree}, {count} points: not quadratic: {e}\n  history {history:?}"
                    ),
                }
                if dim > 2 && count == 30 {
                    let lin = miss_history(&points, Solver::Collocation, degree, 6);
                    assert!(
                        quadratic(&lin, 1e-3, floor).is_err(),
                        "dim {dim}, degree {degree}: the collocation step looks quadratic: {lin:?}"
                    );
                }
            }
        }
    }
    // On S^1 the problem is linear in the angle and one step lands on the
    // floor; elsewhere there must be genuine squaring steps.
    assert!(squared_steps >= 8, "only {squared_steps} steps checked");
}

/// The solver keeps its buffers (sample solves' carried angles and kept
/// Hessian factors, the Newton system, the damped step's state) from one
/// curve to the next on a thread: nothing of an earlier curve may reach a
/// later one. Curves of several dimensions, lengths, degrees and solvers,
/// interpolated one after another on this thread, must equal bit for bit
/// the same curves interpolated each on a fresh thread (fresh buffers).
#[test]
fn reused_buffers_leave_no_trace_between_curves() {
    let mut g = Gen::new(97);
    let mut cases: Vec<(Vec<Vec<f64>>, InterpolationParams)> = Vec::new();
    for round in 0..40 {
        let dim = [3, 4, 5, 2][round % 4];
        let count = 2 + (round * 7) % 23;
        let pts = walk_points(&mut g, dim, count);
        let p = InterpolationParams {
            degree: 1 + round % 5,
            ..params(SOLVERS[(round / 4) % 3], PARAMETRIZATIONS[round % 3])
        };
        // Each curve is followed by a copy with its points moved by about
        // 1e-3 rad, whose sample solves start near the first one's: where
        // they would pick up its angles, the results would differ.
        let nudged: Vec<Vec<f64>> = pts
            .iter()
            .map(|c| {
                unit(
                    &c.iter()
                        .map(|x| x + 1e-3 * g.uniform(-1.0, 1.0))
                        .collect::<Vec<_>>(),
                )
            })
            .collect();
        cases.push((pts, p.clone()));
        cases.push((nudged, p));
    }
    let here: Vec<_> = cases
        .iter()
        .map(|(pts, p)| interpolate(pts, None, p))
        .collect();
    // Again in reverse order, still on this thread.
    let back: Vec<_> = cases
        .iter()
        .rev()
        .map(|(pts, p)| interpolate(pts, None, p))
        .collect();
    for (i, (pts, p)) in cases.iter().enumerate() {
        let (pts, p) = (pts.clone(), p.clone());
        let fresh = std::thread::spawn(move || interpolate(&pts, None, &p))
            .join()
            .unwrap();
        assert_eq!(here[i], fresh, "case {i}, after the cases before it");
        assert_eq!(
            back[cases.len() - 1 - i],
            fresh,
            "case {i}, after the cases after it"
        );
    }
}

/// The inputs the classic interpolant cannot take: three points on
/// S^2 at parameters 0, 1, 3 (no convergence), and rough loops of 12 keys
/// on S^3 at uniform parameters (no interpolant exists). With refinement
/// (the default) each is a curve with more control points than points,
/// through every point (measured afresh), `C^2` (the B-spline of degree 3
/// on simple knots); `never` keeps the classic answer, an error advising
/// refinement when it is Infeasible.
#[test]
fn refinement_answers_what_the_classic_interpolant_cannot() {
    let never = InterpolationParams {
        refine: Refine::Never,
        ..InterpolationParams::default()
    };
    let corner = vec![
        vec![1.0, 0.0, 0.0],
        vec![0.0, 1.0, 0.0],
        vec![0.0, 0.0, 1.0],
    ];
    let times = [0.0, 1.0, 3.0];
    assert!(interpolate(&corner, Some(&times), &never).is_err());
    let r = interpolate(&corner, Some(&times), &InterpolationParams::default()).unwrap();
    assert_eq!(r.construction, Construction::Refined);
    assert_eq!(r.params, times);
    assert!(r.curve.len() > 3 && r.curve.degree() == 3);
    assert!(miss(&r, &corner, &times) <= 1.1e-14);
    let mut g = Gen::new(2102);
    let uniform = |refine| InterpolationParams {
        parametrization: Parametrization::Uniform,
        refine,
        ..InterpolationParams::default()
    };
    let (mut refined, mut advised) = (0, 0);
    for _ in 0..60 {
        let c = g.unit(4);
        let mut pts: Vec<(f64, Vec<f64>)> = (0..12)
            .map(|_| {
                let p = g.near(&c, 60f64.to_radians());
                let d: f64 = p.iter().zip(&c).map(|(a, b)| a * b).sum();
                let tang: Vec<f64> = p.iter().zip(&c).map(|(a, b)| a - d * b).collect();
                (tang[0].atan2(tang[1]), p)
            })
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let pts: Vec<Vec<f64>> = pts.into_iter().map(|x| x.1).collect();
        let auto = interpolate(&pts, None, &uniform(Refine::Auto)).unwrap();
        assert!(miss(&auto, &pts, &auto.params) <= 1.1e-14);
        match interpolate(&pts, None, &uniform(Refine::Never)) {
            Ok(classic) => {
                // Bit for bit the classic interpolant when it exists.
                assert_eq!(auto, classic);
                assert_eq!(auto.construction, Construction::Classic);
                assert_eq!(auto.curve.len(), 12);
            }
            Err(e) => {
                refined += 1;
                assert_eq!(auto.construction, Construction::Refined);
                assert!(auto.curve.len() > 12);
                if matches!(e.root(), Error::Infeasible { .. }) {
                    advised += 1;
                    assert!(e.to_string().contains("allow refinement"), "{e}");
                }
            }
        }
        let always = interpolate(&pts, None, &uniform(Refine::Always)).unwrap();
        assert_eq!(always.construction, Construction::Refined);
        assert!(always.curve.len() > 12);
        assert!(miss(&always, &pts, &always.params) <= 1.1e-14);
    }
    println!("rough loops: {refined} of 60 refined, {advised} advised");
    assert!(
        refined >= 3 && advised >= 2,
        "{refined} refined, {advised} advised"
    );
}

/// Issue 21: a classic curve that passes through its keys but not soundly
/// between them is not returned. Ten random rotation keys (a path of
/// `tests/numerics/rotation.rs`'s kind, signs aligned) at times 0..9: the
/// classic interpolant passes every key evaluated afresh (the check the
/// library made before), but the control points of its last two spans
/// clear a hemisphere's edge by only 4.8e-5 and 2.3e-4, and evaluated
/// alone the curve failed (no convergence) at 12 of 255 evenly spaced
/// parameters of `[7, 9]` (measured before this check existed). So
/// `never` refuses it as infeasible (advising refinement), and `auto`
/// refines: a curve with more control points, through every key to the
/// tolerance, that evaluates alone at 2049 parameters across its domain.
#[test]
fn classic_curve_unsound_between_keys_is_refused_and_refined() {
    let keys: Vec<Vec<f64>> = [
        [
            0.8755032163189099,
            -0.13581112948177657,
            0.12378939470297924,
            -0.4469067476366833,
        ],
        [
            0.3922907719160083,
            0.11797789233206318,
            -0.830573319173945,
            -0.37727593173538454,
        ],
        [
            -0.2910960052272139,
            0.22059870087527497,
            -0.707879188938532,
            0.6045712387970711,
        ],
        [
            -0.3078491743164669,
            -0.4945801433400745,
            -0.7454409225114651,
            0.3239401159653385,
        ],
        [
            -0.11709014582190316,
            -0.9145878193849811,
            0.09232424472484785,
            -0.3758926072963088,
        ],
        [
            0.6116321143417817,
            -0.31239583259591436,
            -0.7142698214520519,
            -0.13466114007151866,
        ],
        [
            0.43150904417611513,
            -0.5027169124075663,
            -0.4919991784218057,
            -0.56481187948368,
        ],
        [
            0.8646476954413174,
            0.3860686851265989,
            0.28249118052277045,
            -0.15340816816418085,
        ],
        [
            -0.3611315309585502,
            0.18804489844106043,
            0.8128542107540694,
            -0.4165227071567694,
        ],
        [
            0.4772179282290807,
            0.7400760734469458,
            0.2660413783881405,
            0.3921382912614286,
        ],
    ]
    .iter()
    .map(|k| k.to_vec())
    .collect();
    let times: Vec<f64> = (0..10).map(f64::from).collect();
    let never = InterpolationParams {
        refine: Refine::Never,
        ..InterpolationParams::default()
    };
    let e = interpolate(&keys, Some(&times), &never).unwrap_err();
    match e.root() {
        Error::Infeasible { point, margin, .. } => {
            assert!(*point >= 6 && *margin < 1e-3, "{e}");
        }
        other => panic!("not infeasible: {other}"),
    }
    assert!(e.to_string().contains("allow refinement"), "{e}");
    let auto = interpolate(&keys, Some(&times), &InterpolationParams::default()).unwrap();
    assert_eq!(auto.construction, Construction::Refined);
    assert!(auto.curve.len() > keys.len());
    assert!(miss(&auto, &keys, &times) <= 1.1e-14);
    for i in 0..=2048 {
        let t = 9.0 * i as f64 / 2048.0;
        assert!(auto.curve.eval(t).is_ok(), "t {t}");
    }
}

/// Two keys: the classic interpolant is the geodesic (degree 1), and
/// `always` a cubic through both; one key is an error, as for scipy.
#[test]
fn two_keys_and_one_key() {
    let mut g = Gen::new(2103);
    let (a, b) = (g.unit(4), g.unit(4));
    let r = interpolate(
        &[a.clone(), b.clone()],
        None,
        &InterpolationParams::default(),
    )
    .unwrap();
    assert_eq!(
        (r.curve.degree(), r.construction),
        (1, Construction::Classic)
    );
    let always = InterpolationParams {
        refine: Refine::Always,
        ..InterpolationParams::default()
    };
    let r = interpolate(&[a.clone(), b.clone()], None, &always).unwrap();
    assert_eq!(r.construction, Construction::Refined);
    assert!(miss(&r, &[a.clone(), b], &r.params) <= 1.1e-14);
    let e = interpolate(&[a], None, &InterpolationParams::default()).unwrap_err();
    assert!(e.to_string().contains("at least 2 points"), "{e}");
}

/// `interpolate_each` (specs one by one or from one flat array) takes the refine setting and
/// give the curves `interpolate` gives, bit for bit.
#[test]
fn many_and_each_refine_as_interpolate() {
    let corner = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.6, 0.0, 0.8],
    ];
    let times = [0.0, 1.0, 3.0, 3.5];
    for refine in [Refine::Auto, Refine::Never, Refine::Always] {
        let opts = InterpolationParams {
            refine,
            ..InterpolationParams::default()
        };
        let one = interpolate(&corner, Some(&times), &opts);
        let flat: Vec<f64> = corner.iter().flatten().copied().collect();
        let many = interpolate_each(
            &InterpolationSpec::from_arrays(&flat, 1, 4, 3, Some(&times), &opts).unwrap(),
        );
        let spec = [InterpolationSpec {
            points: corner.as_flattened(),
            dim: 3,
            times: Some(&times[..]),
            params: opts.clone(),
        }];
        let each = interpolate_each(&spec);
        match one {
            Ok(one) => {
                assert_eq!(many[0].as_ref().unwrap(), &one, "{refine:?}");
                assert_eq!(each[0].as_ref().unwrap(), &one, "{refine:?}");
            }
            Err(e) => {
                assert_eq!(refine, Refine::Never, "{e}");
                assert_eq!(many[0].as_ref().unwrap_err().root(), e.root());
                assert_eq!(each[0].as_ref().unwrap_err().root(), e.root());
            }
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

    /// Issue 21: every curve `interpolate` returns evaluates, alone and
    /// cold (as a user evaluates it), at 257 evenly spaced parameters
    /// across its domain, at every knot and at every point's parameter,
    /// and passes within the tolerance of each point (evaluated afresh).
    /// Keys: random walks on `S^2` and `S^3` of 2 to 9 points, each step up
    /// to 166 degrees (and, for loops, the closing one as well), open or
    /// closed, at chord-length parameters or uneven times; every `refine`.
    /// With refinement allowed every such walk has a curve (an error is a
    /// failure of the test); `never` may refuse, and then only as
    /// infeasible or unconverged.
    #[test]
    fn every_returned_curve_evaluates_everywhere(
        seed in 0u64..1 << 32,
        dim in 3usize..5,
        count in 2usize..10,
        step in 0.1f64..2.9,
        closed: bool,
        timed: bool,
        refine in 0usize..3,
    ) {
        let mut g = Gen::new(seed);
        let mut pts = vec![g.unit(dim)];
        while pts.len() < count {
            let last = pts.last().unwrap().clone();
            pts.push(g.near(&last, step));
        }
        if closed {
            proptest::prop_assume!(angle(&pts[count - 1], &pts[0]) < 2.9);
        }
        let times: Vec<f64> = std::iter::successors(Some(g.uniform(-1.0, 1.0)), |t| {
            Some(t + g.uniform(0.5, 1.5))
        })
        .take(count + usize::from(closed))
        .collect();
        let refine = [Refine::Auto, Refine::Never, Refine::Always][refine];
        let opts = InterpolationParams {
            closed,
            refine,
            ..InterpolationParams::default()
        };
        let got = if timed {
            interpolate(&pts, Some(&times), &opts)
        } else {
            interpolate(&pts, None, &opts)
        };
        let it = match got {
            Ok(it) => it,
            Err(e) => {
                proptest::prop_assert!(
                    refine == Refine::Never
                        && matches!(e.root(), Error::Infeasible { .. } | Error::NoConvergence { .. }),
                    "{refine:?}: {e}"
                );
                return Ok(());
            }
        };
        let (lo, hi) = it.curve.domain();
        let mut ts: Vec<f64> = (0..=256).map(|i| lo + (hi - lo) * i as f64 / 256.0).collect();
        ts.extend(it.curve.knots().knots().iter().filter(|&&u| (lo..=hi).contains(&u)));
        ts.extend(&it.params);
        for t in ts {
            let e = it.curve.eval(t);
            proptest::prop_assert!(e.is_ok(), "{refine:?} t {t}: {e:?}");
        }
        for (p, &t) in pts.iter().zip(&it.params) {
            let d = angle(&it.curve.eval(t).unwrap(), &unit(p));
            proptest::prop_assert!(d <= opts.tolerance + 8.0 * f64::EPSILON, "t {t}: missed by {d:e}");
        }
    }
}
