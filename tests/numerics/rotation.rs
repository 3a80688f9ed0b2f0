//! Orientation splines (`sphspline::RotationSpline`) at `f64` tolerances:
//! keyframes hit, the double cover (a key and its negative are the same
//! rotation), constant-rate rotations reproduced exactly, and the angular
//! velocity against a 192-bit reference (central differences of the
//! orientation, `q(t + h) conj(q(t - h))`, see `support::reference`) on
//! rotations that do not stay about one axis, continuous across keyframes
//! and knots, and the angular acceleration against 192-bit second
//! differences of the orientation.
//!
//! Rotation distances are `4 atan2(|a - b|, |a + b|)` after aligning the
//! signs (the angle of the rotation `a conj(b)`), accurate to rounding.

use crate::curve_support;
use crate::support;

use curve_support as cs;
use glam::{DQuat, DVec3};
use sphspline::{Construction, InterpolationParams, RotationSpline};
use support::reference::Reference;
use support::Gen;

const EPS: f64 = f64::EPSILON;

fn to_point(q: DQuat) -> Vec<f64> {
    vec![q.x, q.y, q.z, q.w]
}

/// The angle of the rotation taking `b` to `a`, in `[0, pi]`.
fn rotation_distance(a: DQuat, b: DQuat) -> f64 {
    let b = if a.dot(b) < 0.0 { -b } else { b };
    4.0 * (a - b).length().atan2((a + b).length())
}

fn random_axis(g: &mut Gen) -> DVec3 {
    let v = g.unit(3);
    DVec3::new(v[0], v[1], v[2])
}

/// `count` keys, each a rotation by up to `step` rad about a random axis
/// from the previous one, with random signs, at uneven increasing times.
/// (High degrees overshoot: an interpolant of degree 5 through 7 keys
/// turning by 1 rad each about changing axes can need control points that
/// leave every hemisphere of S^3, and then no spline exists; such keys are
/// kept to steps of 0.5 rad, see [`step_for`].)
fn random_keys(g: &mut Gen, count: usize, step: f64) -> (Vec<DQuat>, Vec<f64>) {
    let mut q = DQuat::from_axis_angle(random_axis(g), g.uniform(0.0, 3.0));
    let mut keys = Vec::new();
    let mut times = vec![g.uniform(-1.0, 1.0)];
    for i in 0..count {
        if i > 0 {
            q = (DQuat::from_axis_angle(random_axis(g), g.uniform(0.2, 1.0) * step) * q)
                .normalize();
            times.push(times[i - 1] + g.uniform(0.6, 1.5));
        }
        keys.push(if g.uniform(0.0, 1.0) < 0.5 { -q } else { q });
    }
    (keys, times)
}

/// The largest step between keys used with `degree`.
fn step_for(degree: usize) -> f64 {
    if degree <= 3 {
        1.0
    } else {
        0.5
    }
}

fn spline(keys: &[DQuat], times: &[f64], degree: usize) -> RotationSpline {
    let params = InterpolationParams {
        degree,
        ..InterpolationParams::default()
    };
    RotationSpline::interpolate(keys, Some(times), &params)
        .unwrap_or_else(|e| panic!("degree {degree}, keys {keys:?}, times {times:?}: {e}"))
}

#[test]
fn keyframes_are_hit_to_the_interpolation_tolerance() {
    let mut g = Gen::new(80);
    let mut worst: f64 = 0.0;
    // Degree 5 is left out: on one of these gentle key sets (9 keys, steps
    // up to 0.5 rad, all within 0.61 rad of each other on S^3) every
    // solver fails at degree 5, and rightly: the keys zigzag (a new random
    // axis at every key), and even the flat degree-5 interpolant through
    // them (the collocation solve in R^4, condition number 45) has control
    // points of norm up to 2.1, up to 66 degrees from their keys and 121
    // degrees from each other; on S^3 the control points must spread
    // further still, and the solver reports them leaving every open
    // hemisphere (no spline with defined averages). Degrees 1 to 4 converge
    // in a few iterations on all of them.
    for degree in 1..=4 {
        for _ in 0..8 {
            let count = g.int(2, 12);
            let (keys, times) = random_keys(&mut g, count, step_for(degree));
            let s = spline(&keys, &times, degree);
            // The solver's own stopping test is on S^3 (tolerance 1e-14 rad
            // there); a rotation turns by twice the S^3 angle.
            let tol = 2.0 * (InterpolationParams::default().tolerance + 8.0 * EPS);
            for (&q, &t) in keys.iter().zip(&times) {
                let d = rotation_distance(s.eval(t).unwrap(), q);
                assert!(
                    d <= tol,
                    "degree {degree}, t {t}: off by {d:e} rad (tol {tol:e})"
                );
                worst = worst.max(d);
            }
        }
    }
    println!("keyframes: worst miss {worst:.3e} rad");
}

#[test]
fn a_key_and_its_negative_are_the_same_rotation() {
    // Flipping the signs of any keys changes no orientation of the spline.
    let mut g = Gen::new(81);
    for _ in 0..20 {
        let count = g.int(3, 9);
        let (keys, times) = random_keys(&mut g, count, 1.0);
        let flipped: Vec<DQuat> = keys
            .iter()
            .map(|&q| if g.uniform(0.0, 1.0) < 0.5 { -q } else { q })
            .collect();
        let (a, b) = (spline(&keys, &times, 3), spline(&flipped, &times, 3));
        for _ in 0..20 {
            let t = g.uniform(times[0], *times.last().unwrap());
            let d = rotation_distance(a.eval(t).unwrap(), b.eval(t).unwrap());
            assert!(d <= 8.0 * EPS, "t {t}: {d:e} rad apart");
            let (wa, wb) = (
                a.angular_velocity(t).unwrap(),
                b.angular_velocity(t).unwrap(),
            );
            assert!(
                (wa - wb).length() <= 1e-14 * wa.length().max(1.0),
                "t {t}: {wa:?} vs {wb:?}"
            );
        }
    }
}

#[test]
fn constant_rate_rotation_is_reproduced_exactly() {
    // Keys r(t_i) q0 with r(t) the rotation by rate * t about a fixed
    // (random) axis, at uneven times: the angle along the great circle is
    // linear in t, B-splines reproduce linear functions, so the spline is
    // exactly r(t) q0 and its space-frame angular velocity rate * axis.
    // With the keys q0 r(t_i) instead, the body turns about the axis fixed
    // in the body: space-frame angular velocity R(q0) axis * rate.
    let mut g = Gen::new(82);
    let mut worst_q: f64 = 0.0;
    let mut worst_w: f64 = 0.0;
    for degree in 1..=5 {
        for body in [false, true] {
            let axis = random_axis(&mut g);
            let rate = g.uniform(0.2, 1.5);
            let q0 = DQuat::from_axis_angle(random_axis(&mut g), g.uniform(0.0, 3.0));
            let count = g.int(degree + 1, 10);
            let mut times = vec![g.uniform(-1.0, 1.0)];
            for i in 1..count {
                times.push(times[i - 1] + g.uniform(0.2, 1.0));
            }
            let exact = |t: f64| {
                let r = DQuat::from_axis_angle(axis, rate * t);
                if body {
                    q0 * r
                } else {
                    r * q0
                }
            };
            let keys: Vec<DQuat> = times.iter().map(|&t| exact(t)).collect();
            let s = spline(&keys, &times, degree);
            let omega = if body { q0 * axis * rate } else { axis * rate };
            for _ in 0..30 {
                let t = g.uniform(times[0], *times.last().unwrap());
                let d = rotation_distance(s.eval(t).unwrap(), exact(t));
                let w = s.angular_velocity(t).unwrap();
                let dw = (w - omega).length() / rate;
                let ctx = format!("degree {degree}, body frame {body}, t {t}");
                // The interpolation stops at a miss of 1e-14 rad on S^3; the
                // solver lands well below that here.
                assert!(d <= 1e-14, "{ctx}: orientation off by {d:e} rad");
                assert!(dw <= 2e-14, "{ctx}: {w:?} vs {omega:?}, relative {dw:e}");
                worst_q = worst_q.max(d);
                worst_w = worst_w.max(dw);
            }
        }
    }
    println!("constant rate: orientation within {worst_q:.3e} rad, angular velocity within {worst_w:.3e} relative");
}

/// The spline's S^3 control points, knots and degree, for the reference.
fn parts(s: &RotationSpline) -> (Vec<Vec<f64>>, Vec<f64>, usize) {
    let c = s.curve();
    (
        c.control_points().map(|p| p.to_vec()).collect(),
        c.knots().knots().to_vec(),
        c.degree(),
    )
}

/// Tolerance for an angular velocity `omega = 2 q' conj(q)`: twice the
/// velocity tolerance of tests/numerics/velocity.rs (`4 eps kappa^2 (drive + |q'|)`),
/// plus the rounding of the product.
fn omega_tol(s: &RotationSpline, t: f64, want: DVec3) -> f64 {
    let (ctrl, knots, k) = parts(s);
    let q = to_point(s.eval(t).unwrap());
    let (kappa, drive) = cs::velocity_conditioning(&ctrl, &knots, k, t, &q);
    2.0 * 4.0 * EPS * kappa * kappa * (drive + want.length() / 2.0) + 8.0 * EPS * want.length()
}

fn reference_omega(refc: &mut Reference, s: &RotationSpline, span: usize, t: f64) -> DVec3 {
    let (ctrl, knots, k) = parts(s);
    let w = refc.angular_velocity(&ctrl, &knots, k, span, t);
    DVec3::new(w[0], w[1], w[2])
}

#[test]
fn angular_velocity_matches_192_bit_differences_of_orientation() {
    // Keys turning about changing axes by up to 1 rad: the angular
    // velocity is not about one axis and the theta cot theta terms of the
    // Hessian matter.
    let mut refc = Reference::new();
    let mut g = Gen::new(83);
    let mut worst: f64 = 0.0;
    let mut checks = 0;
    for degree in [2, 3, 4] {
        for _ in 0..4 {
            let count = g.int(degree + 2, 9);
            let (keys, times) = random_keys(&mut g, count, 1.0);
            let s = spline(&keys, &times, degree);
            let (_, knots, k) = parts(&s);
            let mut ts: Vec<f64> = (0..4)
                .map(|_| g.uniform(times[0], *times.last().unwrap()))
                .collect();
            ts.extend_from_slice(&times);
            for t in ts {
                let w = s.angular_velocity(t).unwrap();
                let want = reference_omega(&mut refc, &s, cs::span_of(&knots, k, t), t);
                let tol = omega_tol(&s, t, want);
                let err = (w - want).length();
                assert!(
                    err <= tol,
                    "degree {degree}, t {t}: {w:?} vs reference {want:?}, error {err:e}, tol {tol:e}"
                );
                // The axis really moves: compare with the start's.
                worst = worst.max(err / want.length());
                checks += 1;
            }
            let w0 = s.angular_velocity(times[0]).unwrap();
            let w1 = s.angular_velocity(*times.last().unwrap()).unwrap();
            let turn = w0.normalize().dot(w1.normalize()).clamp(-1.0, 1.0).acos();
            assert!(
                turn > 0.05,
                "test construction: the axis stays put ({turn})"
            );
        }
    }
    println!("angular velocity: {checks} checks, max relative error {worst:.3e}");
}

/// Issue 24: the angular acceleration, in the space and the body frame,
/// against central second differences of the orientation in 192-bit
/// arithmetic (`Reference::angular_acceleration`: rotation vectors of
/// `q(t + h) conj q(t)` and `q(t) conj q(t - h)`, or `conj q(t) q(t + h)`
/// and `conj q(t - h) q(t)`, step `1e-12`), not against the crate's own
/// velocity. The crate's `vec(2 q'' conj(q))` (turned by `conj(q)` for the
/// body frame) errs by twice the error of `q''` (the tolerance of
/// tests/numerics/derivatives.rs) plus `2 |q''|` times that of `q`, and
/// the rounding of the products.
#[test]
fn angular_acceleration_matches_192_bit_second_differences_of_orientation() {
    use sphspline::Frame;
    let mut refc = Reference::new();
    let mut g = Gen::new(2403);
    let (mut worst, mut worst_ratio, mut checks) = (0.0f64, 0.0f64, 0);
    for degree in [2, 3, 4, 5] {
        for _ in 0..4 {
            let count = g.int(degree + 2, 9);
            let (keys, times) = random_keys(&mut g, count, step_for(degree));
            let s = spline(&keys, &times, degree);
            let (ctrl, knots, k) = parts(&s);
            let mut ts: Vec<f64> = (0..4)
                .map(|_| g.uniform(times[0], *times.last().unwrap()))
                .collect();
            ts.extend_from_slice(&times);
            for t in ts {
                let span = cs::span_of(&knots, k, t);
                let q = refc.curve_point(&ctrl, &knots, k, span, t);
                let v = refc.velocity(&ctrl, &knots, k, span, t);
                let acc = refc.acceleration(&ctrl, &knots, k, span, t);
                let tol_acc =
                    crate::derivatives::acceleration_tolerance(&ctrl, &knots, k, t, &q, &v, &acc);
                for (frame, body) in [(Frame::Space, false), (Frame::Body, true)] {
                    let got = s.angular_acceleration_in(t, frame).unwrap();
                    let w = refc.angular_acceleration(&ctrl, &knots, k, span, t, body);
                    let want = DVec3::new(w[0], w[1], w[2]);
                    let tol = 2.0 * tol_acc
                        + 2.0 * support::norm(&acc) * 4.0 * EPS
                        + 8.0 * EPS * want.length();
                    let err = (got - want).length();
                    assert!(
                        err <= tol,
                        "degree {degree}, {frame:?}, t {t}: {got:?} vs reference {want:?}, \
                         error {err:e}, tol {tol:e}"
                    );
                    worst = worst.max(err / want.length());
                    worst_ratio = worst_ratio.max(err / tol);
                    checks += 1;
                }
            }
        }
    }
    println!(
        "angular acceleration: {checks} checks, max relative error {worst:.3e}, \
         max error/tolerance {worst_ratio:.3}"
    );
}

#[test]
fn angular_velocity_is_continuous_at_keyframes_and_knots() {
    // At every interior knot and keyframe time, the crate's angular
    // velocity (from the right) equals the left piece's, computed by the
    // reference: no jump, to f64 tolerance. Negative control: degree 1
    // splines (piecewise slerp) do jump at their keyframes, and the same
    // comparison sees it.
    let mut refc = Reference::new();
    let mut g = Gen::new(84);
    for degree in [1, 2, 3, 5] {
        for _ in 0..3 {
            let count = g.int(degree + 2, 8);
            let (keys, times) = random_keys(&mut g, count, step_for(degree));
            let s = spline(&keys, &times, degree);
            let (_, knots, k) = parts(&s);
            let mut at: Vec<f64> = times[1..times.len() - 1].to_vec();
            at.extend(knots[k + 1..knots.len() - k - 1].iter().copied());
            for u in at {
                let right = cs::span_of(&knots, k, u);
                if knots[right] != u {
                    // Not a knot: the velocity is smooth there anyway; the
                    // comparison with the one piece is in the test above.
                    continue;
                }
                let left = (k..right).rev().find(|&j| knots[j] < knots[j + 1]).unwrap();
                let w = s.angular_velocity(u).unwrap();
                let from_left = reference_omega(&mut refc, &s, left, u);
                let jump = (w - from_left).length();
                let tol = omega_tol(&s, u, from_left);
                if degree == 1 {
                    assert!(
                        jump > 1e-3 * w.length(),
                        "degree 1 at {u}: no jump ({jump:e})"
                    );
                } else {
                    assert!(
                        jump <= tol,
                        "degree {degree} at knot {u}: right {w:?}, left {from_left:?}, jump {jump:e}, tol {tol:e}"
                    );
                }
            }
        }
    }
}

#[test]
fn two_keys_give_slerp() {
    // Two keys: the degree-1 curve is slerp, in closed form here.
    let mut g = Gen::new(85);
    for _ in 0..50 {
        let (keys, _) = random_keys(&mut g, 2, 2.5);
        let s = RotationSpline::interpolate(&keys, None, &InterpolationParams::default()).unwrap();
        let (a, b) = (
            keys[0],
            if keys[0].dot(keys[1]) < 0.0 {
                -keys[1]
            } else {
                keys[1]
            },
        );
        let theta = 2.0 * (a - b).length().atan2((a + b).length());
        for i in 0..=10 {
            let t = i as f64 / 10.0;
            let want =
                (a * ((1.0 - t) * theta).sin() + b * (t * theta).sin()) * (1.0 / theta.sin());
            let d = rotation_distance(s.eval(t).unwrap(), want);
            assert!(d <= 16.0 * EPS, "t {t}: {d:e} rad from slerp");
        }
        let omega = 2.0 * theta * {
            let r = b * a.conjugate();
            DVec3::new(r.x, r.y, r.z).normalize()
        };
        let w = s.angular_velocity(0.37).unwrap();
        assert!(
            (w - omega).length() <= 1e-14 * omega.length().max(1.0),
            "{w:?} vs {omega:?}"
        );
    }
}

/// 10 keys, times 0..9: uniformly random rotations (`step = None`), or a
/// rotation by exactly `step` rad about a random axis from each key to the
/// next, with random signs.
fn path(g: &mut Gen, step: Option<f64>) -> Vec<DQuat> {
    let mut q = DQuat::from_axis_angle(random_axis(g), g.uniform(0.0, 3.0));
    (0..10)
        .map(|i| {
            match step {
                None => {
                    let v = g.unit(4);
                    q = DQuat::from_xyzw(v[0], v[1], v[2], v[3]);
                }
                Some(a) if i > 0 => q = (DQuat::from_axis_angle(random_axis(g), a) * q).normalize(),
                Some(_) => {}
            }
            if g.uniform(0.0, 1.0) < 0.5 {
                -q
            } else {
                q
            }
        })
        .collect()
}

/// Issue 21: 1,000 paths of 10 keys (uniformly random rotations, and 90,
/// 120, 150 and 170 degrees of rotation per step; the classic interpolant
/// fails for 33%, 0.5%, 21%, 59% and 88% of them) all give a spline: every
/// key hit to 1e-14 rad on S^3 (measured here, evaluating afresh), and the
/// angular velocity and acceleration continuous at every interior knot
/// (one-sided values, 4 units of rounding either side, agree to 1e-9 relative).
#[test]
fn every_rotation_path_is_interpolated() {
    let mut g = Gen::new(2100);
    let times: Vec<f64> = (0..10).map(f64::from).collect();
    let params = InterpolationParams::default();
    let (mut refined, mut worst_key, mut worst_jump) = (0, 0.0f64, 0.0f64);
    for step in [None, Some(90.0), Some(120.0), Some(150.0), Some(170.0)] {
        for _ in 0..200 {
            let keys = path(&mut g, step.map(f64::to_radians));
            let s = RotationSpline::interpolate(&keys, Some(&times), &params)
                .unwrap_or_else(|e| panic!("step {step:?}, keys {keys:?}: {e}"));
            let interp = s.interpolant();
            if interp.construction == Construction::Refined {
                refined += 1;
                assert!(s.curve().len() > keys.len());
            } else {
                assert_eq!(s.curve().len(), keys.len());
            }
            for (&q, &t) in keys.iter().zip(&times) {
                // The S^3 angle: half the rotation's.
                let d = 0.5 * rotation_distance(s.eval(t).unwrap(), q);
                assert!(d <= 1.1e-14, "step {step:?}, t {t}: key missed by {d:e}");
                worst_key = worst_key.max(d);
            }
            let knots = s.curve().knots().knots();
            let k = s.curve().degree();
            let mut inner: Vec<f64> = knots[k + 1..knots.len() - k - 1].to_vec();
            inner.dedup();
            for u in inner {
                let h = 4.0 * EPS * u.abs().max(1.0);
                let (w0, w1) = (
                    s.angular_velocity(u - h).unwrap(),
                    s.angular_velocity(u + h).unwrap(),
                );
                let (a0, a1) = (
                    s.angular_acceleration(u - h).unwrap(),
                    s.angular_acceleration(u + h).unwrap(),
                );
                let jw = (w0 - w1).length() / w0.length().max(1.0);
                let ja = (a0 - a1).length() / a0.length().max(1.0);
                assert!(
                    jw <= 1e-9 && ja <= 1e-9,
                    "step {step:?}, knot {u}: velocity {w0:?} / {w1:?}, acceleration {a0:?} / {a1:?}"
                );
                worst_jump = worst_jump.max(jw).max(ja);
            }
        }
    }
    println!(
        "1000 paths: {refined} refined, worst key miss {worst_key:.2e} rad, worst relative jump {worst_jump:.2e}"
    );
}

/// Times a few units of rounding outside the keys are the end keys (a
/// time computed as `t0 + i * dt` can land there); further out is still a
/// domain error (there is no extrapolation yet).
#[test]
fn times_rounding_outside_the_keys_are_the_ends() {
    let mut g = Gen::new(2104);
    let keys = path(&mut g, Some(1.0));
    let times: Vec<f64> = (0..10).map(f64::from).collect();
    let s =
        RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default()).unwrap();
    let (lo, hi) = (s.eval(0.0).unwrap(), s.eval(9.0).unwrap());
    for t in [-1e-15, -2.0 * EPS] {
        assert_eq!(s.eval(t).unwrap(), lo, "t {t:e}");
        assert!(s.angular_velocity(t).is_ok());
    }
    for t in [9.0 + 4.0 * EPS, 9.0 + 16.0 * EPS] {
        assert_eq!(s.eval(t).unwrap(), hi, "t {t:e}");
        assert!(s.angular_acceleration(t).is_ok());
    }
    for t in [-1e-8, -1.0, 11.0] {
        let e = s.eval(t).unwrap_err();
        assert!(
            matches!(e.root(), sphspline::Error::OutOfDomain { .. }),
            "t {t}: {e:?}"
        );
    }
}
