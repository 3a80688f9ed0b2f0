//! Second derivatives of curves on the sphere and angular accelerations of
//! orientation splines, against independent references: Richardson-
//! extrapolated finite differences of the velocity, constant-rate motions
//! (closed forms), continuity across simple knots, and scipy's recorded
//! `RotationSpline` values (tests/data/scipy_rotation_reference.py).

use crate::curve_support as cs;
use crate::support::reference::Reference;
use crate::support::{self, Gen};
use crate::velocity;

use glam::{DQuat, DVec3};
use sphspline::random::{path_around, rng};
use sphspline::{
    interpolate, Frame, InterpolationParams, Parametrization, RotationSpline, SphereBSpline,
};

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn norm(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `s''(t)` by central differences of the velocity, Richardson-extrapolated
/// once (error `O(h^4)`).
fn richardson_acceleration(c: &SphereBSpline, t: f64, h: f64) -> Vec<f64> {
    let d = |h: f64| -> Vec<f64> {
        let (a, b) = (c.velocity(t - h).unwrap(), c.velocity(t + h).unwrap());
        a.iter().zip(&b).map(|(x, y)| (y - x) / (2.0 * h)).collect()
    };
    let (d1, d2) = (d(h), d(h / 2.0));
    d1.iter()
        .zip(&d2)
        .map(|(x, y)| (4.0 * y - x) / 3.0)
        .collect()
}

/// Random cubic and quartic curves on S^2, S^3 and S^5 (control points
/// along a path within 70 degrees), knots uneven: the acceleration matches
/// the extrapolated finite differences at points inside the spans.
#[test]
fn acceleration_matches_richardson_finite_differences() {
    let mut r = rng(41);
    let mut worst = 0.0f64;
    for (case, &(dim, degree)) in [(3, 3), (4, 3), (3, 4), (6, 3), (4, 2), (3, 5)]
        .iter()
        .cycle()
        .take(24)
        .enumerate()
    {
        let pts = path_around(&mut r, dim, 9, 70f64.to_radians());
        let interior = 9 - degree - 1;
        let mut knots = vec![0.0; degree + 1];
        let mut u = 0.0;
        for j in 0..interior {
            u += 0.5 + ((case + 3 * j) % 5) as f64 * 0.3;
            knots.push(u);
        }
        u += 0.7;
        knots.extend(std::iter::repeat_n(u, degree + 1));
        let c = SphereBSpline::new(&pts, degree, Some(knots.clone())).unwrap();
        for w in knots.windows(2).filter(|w| w[1] > w[0]) {
            for frac in [0.3, 0.61] {
                let t = w[0] + frac * (w[1] - w[0]);
                let d = c.derivatives(t).unwrap();
                let want = richardson_acceleration(&c, t, 1e-3 * (w[1] - w[0]));
                let err = dist(&d.acceleration, &want) / norm(&want).max(1.0);
                worst = worst.max(err);
                assert!(
                    err < 1e-8,
                    "case {case} (S^{}, degree {degree}) t={t}: {:?} vs {want:?} (err {err:e})",
                    dim - 1,
                    d.acceleration
                );
                // The parts: normal part -|v|^2 s, tangential part tangent.
                let v2: f64 = d.velocity.iter().map(|x| x * x).sum();
                let tangential: Vec<f64> = d
                    .acceleration
                    .iter()
                    .zip(&d.point)
                    .map(|(a, s)| a + v2 * s)
                    .collect();
                assert!(dist(&tangential, &d.tangential_acceleration) < 1e-12 * (1.0 + v2));
                let along: f64 = d
                    .tangential_acceleration
                    .iter()
                    .zip(&d.point)
                    .map(|(a, s)| a * s)
                    .sum();
                assert!(along.abs() < 1e-12 * (1.0 + v2));
                assert_eq!(d.point, c.eval(t).unwrap());
                assert!(dist(&d.velocity, &c.velocity(t).unwrap()) < 1e-13 * (1.0 + v2));
                assert!(dist(&c.acceleration(t).unwrap(), &d.acceleration) == 0.0);
            }
        }
    }
    eprintln!("worst relative error against Richardson: {worst:e}");
}

/// Control points on a great circle: the curve runs along it, so the
/// tangential acceleration is the Euclidean B-spline's second derivative of
/// the angle (the flat 1-D case, exact) carried along the circle.
#[test]
fn acceleration_on_a_great_circle_is_the_angle_splines() {
    let angles = [0.0, 0.4, 0.5, 1.1, 1.6, 1.9, 2.6];
    let pts: Vec<[f64; 3]> = angles
        .iter()
        .map(|a: &f64| [a.cos(), a.sin(), 0.0])
        .collect();
    let knots = vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.45, 0.8, 1.0, 1.0, 1.0, 1.0];
    let c = SphereBSpline::new(&pts, 3, Some(knots.clone())).unwrap();
    // Euclidean cubic B-spline of the angles, by the (independent) de Boor
    // derivative formula on control values.
    let flat = |t: f64| -> [f64; 3] {
        let kv = sphspline::KnotVector::new(knots.clone(), 3, 7).unwrap();
        let s = kv.span(t).unwrap();
        let d = kv.basis_derivatives(s, t, 2);
        let mut out = [0.0; 3];
        for r in 0..3 {
            out[r] = (0..4).map(|j| d[r][j] * angles[s - 3 + j]).sum();
        }
        out
    };
    for i in 0..=20 {
        let t = i as f64 / 20.0;
        let [th, dth, ddth] = flat(t);
        let d = c.derivatives(t).unwrap();
        let want_t = [-th.sin() * ddth, th.cos() * ddth, 0.0];
        let want = [
            -th.sin() * ddth - th.cos() * dth * dth,
            th.cos() * ddth - th.sin() * dth * dth,
            0.0,
        ];
        assert!(dist(&d.tangential_acceleration, &want_t) < 1e-12, "t={t}");
        assert!(
            dist(&d.acceleration, &want) < 1e-12,
            "t={t}: {:?} vs {want:?}",
            d.acceleration
        );
    }
}

/// A cubic is `C^2` across simple knots: velocity and acceleration from the
/// left (just before the knot) meet those from the right (at it).
#[test]
fn cubic_angular_velocity_and_acceleration_are_continuous_at_simple_knots() {
    let mut r = rng(7);
    for _ in 0..6 {
        let keys: Vec<DQuat> = path_around(&mut r, 4, 8, 50f64.to_radians())
            .iter()
            .map(|p| DQuat::from_xyzw(p[0], p[1], p[2], p[3]))
            .collect();
        let times = [0.0, 0.5, 1.4, 1.7, 2.9, 3.3, 4.1, 5.0];
        let s = RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default())
            .unwrap();
        let u = s.curve().knots().knots().to_vec();
        for &knot in &u[4..u.len() - 4] {
            let eps = 1e-9;
            let (w0, w1) = (
                s.angular_velocity(knot - eps).unwrap(),
                s.angular_velocity(knot).unwrap(),
            );
            let (a0, a1) = (
                s.angular_acceleration(knot - eps).unwrap(),
                s.angular_acceleration(knot).unwrap(),
            );
            // The jerk is bounded (a few hundred here): eps times it.
            assert!((w0 - w1).length() < 1e-7, "knot {knot}: {w0} vs {w1}");
            assert!((a0 - a1).length() < 1e-6, "knot {knot}: {a0} vs {a1}");
            // ...while the third derivative does jump there: the test sees
            // the left and right spans (not one span twice).
            let a_left = s.angular_acceleration(knot - 1e-3).unwrap();
            let a_right = s.angular_acceleration(knot + 1e-3).unwrap();
            let jerk_l = (a1 - a_left) / 1e-3;
            let jerk_r = (a_right - a1) / 1e-3;
            assert!(
                (jerk_l - jerk_r).length() > 1e-3,
                "knot {knot}: no jump in the jerk"
            );
        }
    }
}

/// A rotation at a constant body rate: `q(t) = q0 exp(t w / 2)` is a great
/// circle of S^3 at constant speed, which the interpolating spline
/// reproduces; its angular acceleration is zero and its rate `w` (body) or
/// `q w conj(q)` (space).
#[test]
fn constant_rate_rotation_has_zero_angular_acceleration() {
    let q0 = DQuat::from_axis_angle(DVec3::new(0.3, -0.8, 0.5).normalize(), 1.1);
    let w = DVec3::new(0.9, 0.4, -1.3);
    let q = |t: f64| q0 * DQuat::from_scaled_axis(w * t);
    let times = [0.0, 0.4, 1.1, 1.5, 2.6, 3.0, 3.9];
    let keys: Vec<DQuat> = times.iter().map(|&t| q(t)).collect();
    for degree in [2, 3, 4] {
        let params = InterpolationParams {
            degree,
            ..Default::default()
        };
        let s = RotationSpline::interpolate(&keys, Some(&times), &params).unwrap();
        for i in 0..=39 {
            let t = 3.9 * i as f64 / 39.0;
            assert!(s.eval(t).unwrap().dot(q(t)).abs() > 1.0 - 1e-14);
            let a = s.angular_acceleration(t).unwrap();
            assert!(a.length() < 1e-12, "degree {degree} t={t}: {a}");
            let wb = s.angular_velocity_in(t, Frame::Body).unwrap();
            assert!((wb - w).length() < 1e-12, "t={t}: {wb} vs {w}");
            let ws = s.angular_velocity(t).unwrap();
            assert!((ws - q(t) * w).length() < 1e-12);
        }
    }
}

fn fixture() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/scipy_rotation_reference.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn rows(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn vec3(r: &[f64]) -> DVec3 {
    DVec3::new(r[0], r[1], r[2])
}

/// scipy's `RotationSpline` through the keys of a constant-rate rotation
/// (recorded): its rotations, rates and accelerations are ours in
/// [`Frame::Body`], in radians per second and per second squared.
#[test]
fn rotation_spline_matches_scipy_on_a_constant_rate_rotation() {
    let f = fixture();
    let c = &f["constant_rate"];
    let times: Vec<f64> = c["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let keys: Vec<DQuat> = rows(&c["keys"])
        .iter()
        .map(|k| DQuat::from_xyzw(k[0], k[1], k[2], k[3]))
        .collect();
    let s =
        RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default()).unwrap();
    let ts: Vec<f64> = c["t"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let (rot, rate, acc) = (
        rows(&c["rotation"]),
        rows(&c["rate"]),
        rows(&c["acceleration"]),
    );
    for (i, &t) in ts.iter().enumerate() {
        let want = DQuat::from_xyzw(rot[i][0], rot[i][1], rot[i][2], rot[i][3]);
        assert!(s.eval(t).unwrap().dot(want).abs() > 1.0 - 1e-14, "t={t}");
        let w = s.angular_velocity_in(t, Frame::Body).unwrap();
        assert!(
            (w - vec3(&rate[i])).length() < 1e-12,
            "t={t}: {w} vs scipy {:?}",
            rate[i]
        );
        let a = s.angular_acceleration_in(t, Frame::Body).unwrap();
        assert!(
            (a - vec3(&acc[i])).length() < 1e-12,
            "t={t}: {a} vs scipy {:?}",
            acc[i]
        );
        // The space frame differs from scipy's here (the axis moves).
        let ws = s.angular_velocity(t).unwrap();
        assert!((ws - vec3(&rate[i])).length() > 0.1);
    }
}

/// On general keys the two constructions differ, but the conventions can be
/// compared: scipy's rate is the body-frame `vec(2 conj(q) q')` of its own
/// rotations and its acceleration the derivative of that rate (both checked
/// on the recorded values by finite differences), which is what
/// [`Frame::Body`] gives for ours (checked by Richardson on our spline).
#[test]
fn rotation_frames_and_units_are_scipys() {
    let f = fixture();
    let g = &f["general"];
    let h = g["h"].as_f64().unwrap();
    let ts: Vec<f64> = g["t"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let quat = |r: &[f64]| DQuat::from_xyzw(r[0], r[1], r[2], r[3]);
    let (rot, rm, rp) = (
        rows(&g["rotation"]),
        rows(&g["rotation_minus"]),
        rows(&g["rotation_plus"]),
    );
    let (rate, ratem, ratep, acc) = (
        rows(&g["rate"]),
        rows(&g["rate_minus"]),
        rows(&g["rate_plus"]),
        rows(&g["acceleration"]),
    );
    for i in 0..ts.len() {
        let (q, qm, qp) = (quat(&rot[i]), quat(&rm[i]), quat(&rp[i]));
        let body = (qm.conjugate() * qp).to_scaled_axis() / (2.0 * h);
        let space = (qp * qm.conjugate()).to_scaled_axis() / (2.0 * h);
        assert!(
            (body - vec3(&rate[i])).length() < 1e-6,
            "scipy's rate is in the body frame"
        );
        assert!((space - vec3(&rate[i])).length() > 1e-3);
        let d_rate = (vec3(&ratep[i]) - vec3(&ratem[i])) / (2.0 * h);
        assert!(
            (d_rate - vec3(&acc[i])).length() < 1e-5,
            "scipy's acceleration is d/dt of its rate"
        );
        let _ = q;
    }
    // Ours, through the same keys: Body-frame acceleration is d/dt of the
    // Body-frame rate, and Space of Space.
    let times: Vec<f64> = g["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let keys: Vec<DQuat> = rows(&g["keys"]).iter().map(|k| quat(k)).collect();
    let s =
        RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default()).unwrap();
    for &t in &ts {
        for frame in [Frame::Body, Frame::Space] {
            let d = |h: f64| {
                (s.angular_velocity_in(t + h, frame).unwrap()
                    - s.angular_velocity_in(t - h, frame).unwrap())
                    / (2.0 * h)
            };
            let want = (4.0 * d(5e-4) - d(1e-3)) / 3.0;
            let a = s.angular_acceleration_in(t, frame).unwrap();
            assert!(
                (a - want).length() < 1e-7 * (1.0 + want.length()),
                "{frame:?} t={t}: {a} vs {want}"
            );
        }
    }
}

/// Uniform interpolation of a path: the curve's acceleration (as the CLI
/// writes it) is finite and matches Richardson at the data points' midpoints.
#[test]
fn interpolated_curve_acceleration_matches_finite_differences() {
    let mut r = rng(3);
    let pts = path_around(&mut r, 3, 10, 60f64.to_radians());
    let opts = InterpolationParams {
        parametrization: Parametrization::Centripetal,
        ..Default::default()
    };
    let it = interpolate(&pts, None, &opts).unwrap();
    for w in it.params.windows(2) {
        let t = 0.5 * (w[0] + w[1]);
        let want = richardson_acceleration(&it.curve, t, 1e-4);
        let got = it.curve.acceleration(t).unwrap();
        assert!(dist(&got, &want) < 1e-7 * norm(&want).max(1.0), "t={t}");
    }
}

/// `N_(j,k)^(r)(t)`, the `r`-th derivative of the basis function's
/// polynomial piece on the span of `t` (`span_of(knots, degree, t)`), by
/// the derivative recursion `N_(j,k)' = k N_(j,k-1) / (u_(j+k) - u_j) - k
/// N_(j+1,k-1) / (u_(j+k+1) - u_(j+1))` down to [`cs::cox_de_boor`] (terms
/// with a zero denominator dropped).
fn basis_derivative(knots: &[f64], j: usize, k: usize, r: usize, degree: usize, t: f64) -> f64 {
    if r == 0 {
        return cs::cox_de_boor(knots, j, k, degree, t);
    }
    if k == 0 {
        return 0.0;
    }
    let kf = k as f64;
    let mut v = 0.0;
    let d1 = knots[j + k] - knots[j];
    if d1 > 0.0 {
        v += kf * basis_derivative(knots, j, k - 1, r - 1, degree, t) / d1;
    }
    let d2 = knots[j + k + 1] - knots[j + 1];
    if d2 > 0.0 {
        v -= kf * basis_derivative(knots, j + 1, k - 1, r - 1, degree, t) / d2;
    }
    v
}

/// Tolerance for an `f64` acceleration `s'' = a - |s'|^2 s` at `t` (`s`,
/// `v`: the reference's position and velocity, `want` its acceleration),
/// from quantities computed here. The covariant part solves `H a = P
/// sum_j (N_j'' g_j + 2 N_j' g_j' + N_j g_j'')` with `g_j = l_s(p_j)`, of
/// size `theta_j`; `g_j'` and `g_j''` are of sizes about `phi_j |s'|` and
/// `phi_j |s'|^2` (`phi_j = max(1, theta_j / sin theta_j)`). So the
/// right-hand side is built from terms of total size
/// `drive2 = sum_j (|N_j''| theta_j + 2 |N_j'| phi_j |s'| + N_j phi_j |s'|^2)`;
/// each moves by a few ulps, and by the errors of `s` and `s'` (the
/// velocity's tolerance, `kappa^2` times its drive), all through `H^(-1)`
/// (at most `kappa`): `C eps kappa^3 (drive2 + |s''| + drive |s'|)`, with
/// `kappa` and `drive` of [`cs::velocity_conditioning`], `C = 4` as there.
pub(crate) fn acceleration_tolerance(
    ctrl: &[Vec<f64>],
    knots: &[f64],
    k: usize,
    t: f64,
    s: &[f64],
    v: &[f64],
    want: &[f64],
) -> f64 {
    let (kappa, drive) = cs::velocity_conditioning(ctrl, knots, k, t, s);
    let span = cs::span_of(knots, k, t);
    let speed = norm(v);
    let mut drive2 = 0.0;
    for (j, p) in ctrl.iter().enumerate().take(span + 1).skip(span - k) {
        let theta = support::angle(p, s);
        let phi = if theta == 0.0 {
            1.0
        } else {
            (theta / theta.sin()).max(1.0)
        };
        drive2 += basis_derivative(knots, j, k, 2, k, t).abs() * theta
            + 2.0 * basis_derivative(knots, j, k, 1, k, t).abs() * phi * speed
            + cs::cox_de_boor(knots, j, k, k, t) * phi * speed * speed;
    }
    4.0 * f64::EPSILON * kappa.powi(3) * (drive2 + norm(want) + drive * speed)
}

/// Issue 24: `s''` ([`SphereBSpline::acceleration`]) against central second
/// differences of positions in 192-bit arithmetic (`support::reference`,
/// step `1e-12`: truncation and rounding far below `f64` rounding), on the
/// generic curves of tests/numerics/velocity.rs: inside spans, at knots
/// from the right (the side the crate returns) and, where `s''` is
/// continuous (multiplicity below `k - 1`), from the left too, and at the
/// end of the domain from the left.
#[test]
fn acceleration_matches_192_bit_second_differences() {
    let mut refc = Reference::new();
    let mut g = Gen::new(2402);
    let (mut worst_rel, mut worst_ratio, mut checks) = (0.0f64, 0.0f64, 0);
    for c in velocity::cases(2401) {
        let curve = SphereBSpline::new(&c.points, c.degree, Some(c.knots.clone())).unwrap();
        let k = c.degree;
        let ctrl: Vec<Vec<f64>> = curve.control_points().map(|p| p.to_vec()).collect();
        let (lo, hi) = cs::domain(&c.knots, k);
        let spans: Vec<usize> = (k..c.knots.len() - k - 1)
            .filter(|&s| c.knots[s] < c.knots[s + 1])
            .collect();
        let mut at: Vec<(f64, usize, &str)> = (0..3)
            .map(|_| {
                let t = g.uniform(lo, hi);
                (t, cs::span_of(&c.knots, k, t), "inside a span")
            })
            .collect();
        for (i, &s) in spans.iter().enumerate() {
            let u = c.knots[s];
            at.push((u, s, "at a knot, right piece"));
            if i > 0 && velocity::multiplicity(&c.knots, u) + 1 < k {
                at.push((u, spans[i - 1], "at a knot, left piece"));
            }
        }
        at.push((hi, *spans.last().unwrap(), "at the end, left piece"));
        for (t, span, what) in at {
            let got = curve.acceleration(t).unwrap();
            let want = refc.acceleration(&ctrl, &c.knots, k, span, t);
            let s = refc.curve_point(&ctrl, &c.knots, k, span, t);
            let v = refc.velocity(&ctrl, &c.knots, k, span, t);
            let tol = acceleration_tolerance(&ctrl, &c.knots, k, t, &s, &v, &want);
            let err = dist(&got, &want);
            assert!(
                err <= tol,
                "{what} at t = {t} (span {span}), {}\n  crate     {got:?}\n  reference {want:?}\n  \
                 error {err:e}, tolerance {tol:e}",
                c.label
            );
            worst_rel = worst_rel.max(err / norm(&want));
            worst_ratio = worst_ratio.max(err / tol);
            checks += 1;
        }
    }
    println!(
        "acceleration: {checks} checks, max relative error {worst_rel:.3e}, \
         max error/tolerance {worst_ratio:.3}"
    );
}
