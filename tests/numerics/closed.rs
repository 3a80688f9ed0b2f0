//! Closed curves (periodic B-splines): the seam is as smooth as any other
//! knot (to the second derivative with the library's derivatives, and to
//! the order `k - 1` the docs claim with 192-bit differences of the pieces,
//! `support::reference`), interpolating loops pass through their points,
//! and a loop of a constant-rate rotation is reproduced exactly.

use glam::{DQuat, DVec3};
use rand::Rng;
use sphspline::random::{path_around, rng};
use sphspline::{interpolate, InterpolationParams, Parametrization, RotationSpline, SphereBSpline};

use crate::support::reference::Reference;

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// One-sided derivatives: from the left just below `u` (by Taylor, two
/// terms, from `u - h`) and from the right at `u`; their gap relative to
/// the same gap at interior simple knots.
fn gaps(c: &SphereBSpline, u: f64, lo: f64, hi: f64) -> [f64; 3] {
    let h = 1e-6;
    let left = c.derivatives(if u == lo { hi } else { u } - h).unwrap();
    let right = c.derivatives(if u == hi { lo } else { u }).unwrap();
    let (a, b) = (&left, &right);
    let pos: Vec<f64> = a
        .point
        .iter()
        .zip(&a.velocity)
        .zip(&a.acceleration)
        .map(|((p, v), acc)| p + h * v + 0.5 * h * h * acc)
        .collect();
    let vel: Vec<f64> = a
        .velocity
        .iter()
        .zip(&a.acceleration)
        .map(|(v, acc)| v + h * acc)
        .collect();
    [
        dist(&pos, &b.point),
        dist(&vel, &b.velocity),
        dist(&a.acceleration, &b.acceleration),
    ]
}

#[test]
fn closed_curve_seam_is_as_smooth_as_interior_knots() {
    let mut r = rng(17);
    for (dim, degree) in [(3, 3), (4, 3), (3, 2), (4, 4), (3, 5)] {
        let pts = path_around(&mut r, dim, 9, 50f64.to_radians());
        let breaks = vec![0.0, 0.1, 0.3, 0.35, 0.5, 0.62, 0.7, 0.85, 0.9, 1.0];
        let c = SphereBSpline::closed(&pts, degree, Some(breaks.clone())).unwrap();
        assert!(c.is_closed());
        assert_eq!(c.len(), 9 + degree);
        assert_eq!(c.domain(), (0.0, 1.0));
        assert!(dist(&c.eval(0.0).unwrap(), &c.eval(1.0).unwrap()) < 1e-15);
        let seam = gaps(&c, 0.0, 0.0, 1.0);
        eprintln!("degree {degree} S^{}: seam {seam:?}", dim - 1);
        let mut interior = [0.0f64; 3];
        for &u in &breaks[1..9] {
            let g = gaps(&c, u, 0.0, 1.0);
            for m in 0..3 {
                interior[m] = interior[m].max(g[m]);
            }
        }
        // Position and velocity continuous for every degree >= 2, the
        // acceleration for degree >= 3, at the seam as inside.
        let orders = if degree >= 3 { 3 } else { 2 };
        for m in 0..orders {
            assert!(
                seam[m] <= 10.0 * interior[m] + 1e-9,
                "degree {degree} S^{} derivative {m}: seam gap {:e}, interior {:e}",
                dim - 1,
                seam[m],
                interior[m]
            );
            // The one-sided values are h = 1e-6 apart: O(h^3), O(h^2) and
            // O(h) times the next derivative for position, velocity and
            // acceleration.
            let bound = [1e-12, 1e-8, 1e-2][m];
            assert!(
                seam[m] < bound,
                "degree {degree}: derivative {m} jumps by {:e} at the seam",
                seam[m]
            );
        }
        if degree == 2 {
            // The second derivative of a quadratic jumps at every knot,
            // the seam included: the check sees jumps where there are some.
            assert!(seam[2] > 0.1 && interior[2] > 0.1, "{seam:?} {interior:?}");
        }
    }
}

#[test]
fn closed_interpolation_passes_through_a_loop_of_points() {
    let mut r = rng(23);
    for (dim, degree, kind) in [
        (3, 3, Parametrization::Chordal),
        (4, 3, Parametrization::Centripetal),
        (3, 2, Parametrization::Uniform),
        (4, 4, Parametrization::Chordal),
        (3, 1, Parametrization::Chordal),
    ] {
        // Points around a circle of radius 40 degrees, jittered.
        let pts: Vec<Vec<f64>> = {
            let base = path_around(&mut r, dim, 10, 10f64.to_radians());
            (0..10)
                .map(|i| {
                    let a = i as f64 / 10.0 * std::f64::consts::TAU;
                    let mut p = vec![0.0; dim];
                    p[0] = 40f64.to_radians().cos();
                    p[1] = 40f64.to_radians().sin() * a.cos();
                    p[2] = 40f64.to_radians().sin() * a.sin();
                    p.iter().zip(&base[i]).map(|(x, y)| x + 0.1 * y).collect()
                })
                .collect()
        };
        let opts = InterpolationParams {
            degree,
            parametrization: kind,
            closed: true,
            ..Default::default()
        };
        let it = interpolate(&pts, None, &opts).unwrap();
        assert!(it.curve.is_closed());
        assert!(it.residual <= 1e-14, "{}", it.residual);
        for (p, &t) in it.points.iter().zip(&it.params) {
            assert!(
                dist(&it.curve.eval(t).unwrap(), p) < 1e-13,
                "degree {degree} t={t}"
            );
        }
        let (lo, hi) = it.curve.domain();
        assert!(dist(&it.curve.eval(lo).unwrap(), &it.curve.eval(hi).unwrap()) < 1e-14);
        if degree >= 2 {
            let g = gaps(&it.curve, lo, lo, hi);
            assert!(
                g[1] < 1e-6,
                "degree {degree}: velocity jumps {:e} at the seam",
                g[1]
            );
        }
    }
}

/// A constant-rate rotation over whole turns of S^3 (two turns of the body:
/// `q(T) = q(0)`), keys at uneven times: the closed spline through them is
/// the rotation itself, to `f64` rounding, with constant angular velocity.
#[test]
fn closed_rotation_loop_of_constant_rate_is_exact() {
    let axis = DVec3::new(0.2, -0.5, 0.8).normalize();
    let q0 = DQuat::from_axis_angle(DVec3::new(1.0, 0.3, 0.0).normalize(), 0.7);
    let period = 3.0;
    let rate = 2.0 * std::f64::consts::TAU / period;
    let q = |t: f64| DQuat::from_axis_angle(axis, rate * t) * q0;
    let times = [
        0.0, 0.2, 0.45, 0.7, 1.0, 1.1, 1.4, 1.75, 2.0, 2.2, 2.5, 2.8, 3.0,
    ];
    let keys: Vec<DQuat> = times[..12].iter().map(|&t| q(t)).collect();
    for degree in [2, 3, 4] {
        let opts = InterpolationParams {
            degree,
            closed: true,
            ..Default::default()
        };
        let s = RotationSpline::interpolate(&keys, Some(&times), &opts).unwrap();
        let (lo, hi) = s.domain();
        for i in 0..=60 {
            let t = lo + (hi - lo) * i as f64 / 60.0;
            let got = s.eval(t).unwrap();
            assert!(got.dot(q(t)).abs() > 1.0 - 1e-15, "degree {degree} t={t}");
            let w = s.angular_velocity(t).unwrap();
            assert!(
                (w - axis * rate).length() < 1e-11,
                "degree {degree} t={t}: {w}"
            );
            assert!(s.angular_acceleration(t).unwrap().length() < 1e-10);
        }
    }
}

/// One full turn is a loop on SO(3) but ends at -q(0) on S^3: refused with
/// a clear message rather than a seam the long way round.
#[test]
fn closed_rotation_loop_of_one_turn_is_refused() {
    let keys: Vec<DQuat> = (0..8)
        .map(|i| DQuat::from_rotation_z(std::f64::consts::TAU * i as f64 / 8.0))
        .collect();
    let times: Vec<f64> = (0..=8).map(|i| i as f64).collect();
    let opts = InterpolationParams {
        closed: true,
        ..Default::default()
    };
    let e = RotationSpline::interpolate(&keys, Some(&times), &opts).unwrap_err();
    assert!(e.to_string().contains("odd number of full turns"), "{e}");
}

/// A loop through `n` points takes `n + 1` times (the last is when it is
/// back at the first point): `n` times is refused with a message that says
/// so, not "the lengths must match" (issue 21's leftover, issue 24), and
/// an open curve keeps its message.
#[test]
fn closed_curve_with_one_time_a_point_says_it_needs_one_more() {
    use sphspline::Error;
    let pts = path_around(&mut rng(31), 3, 5, 60f64.to_radians());
    let five: Vec<f64> = (0..5).map(f64::from).collect();
    let closed = InterpolationParams {
        closed: true,
        ..Default::default()
    };
    let e = interpolate(&pts, Some(&five), &closed).unwrap_err();
    assert_eq!(
        e.root(),
        &Error::TimesMismatch {
            points: 5,
            times: 5,
            closed: true
        }
    );
    assert_eq!(
        e.root().to_string(),
        "5 points but 5 times: a closed curve through 5 points takes 6 times (the last closes the loop)"
    );
    let six: Vec<f64> = (0..6).map(f64::from).collect();
    assert!(interpolate(&pts, Some(&six), &closed).is_ok());
    let open = InterpolationParams::default();
    let e = interpolate(&pts, Some(&six), &open).unwrap_err();
    assert_eq!(
        e.root().to_string(),
        "5 points but 6 times: the lengths must match"
    );
}

/// Closed curves go through the ordinary batch layout (stored control
/// points and knots): the CPU engine and the GPU engine (f32; skipped with a
/// reason without an adapter, except under CI) give the library's samples.
#[test]
fn closed_curves_run_on_both_engines_unchanged() {
    use sphspline::batch::CurveBatch;
    use sphspline::{Backend, Engine, Iteration};
    let mut r = rng(29);
    let mut batch = CurveBatch::new();
    let mut curves = Vec::new();
    for (dim, degree) in [(3, 3), (4, 3), (3, 2), (4, 4)] {
        let pts = path_around(&mut r, dim, 7, 60f64.to_radians());
        let c = SphereBSpline::closed(&pts, degree, None).unwrap();
        let cps: Vec<&[f64]> = c.control_points().collect();
        batch
            .push_curve(&cps, degree, Some(c.knots().knots().to_vec()), 33)
            .unwrap();
        curves.push(c);
    }
    let out = Engine::new(Backend::Cpu)
        .unwrap()
        .evaluate_curves(&batch, &Iteration::default())
        .unwrap();
    out.check().unwrap();
    let mut k = 0;
    for c in &curves {
        for t in c.even_params(33) {
            assert!(dist(out.point(k), &c.eval(t).unwrap()) < 1e-14, "t={t}");
            k += 1;
        }
    }
    let Some(gpu) = sphspline::gpu::engine_for_tests() else {
        return;
    };
    let g = gpu
        .evaluate_curves(&batch, &sphspline::gpu::GpuParams::default())
        .unwrap();
    for i in 0..out.len() {
        let d = dist(g.point(i), out.point(i));
        assert!(d < 2e-6, "sample {i}: GPU differs from the CPU by {d:e}");
    }
}

/// Step of the 192-bit differences of the seam tests: small enough that
/// the truncation, at most `h^2 |s^(r+2)| / 3`, stays about `1e-15` of
/// `|s^(r)|` or below on these curves (gaps of at least 0.05; the interior
/// knots show up to `5e-16`), large enough that the points' error (`|g| <
/// 1e-50`), amplified by at most `2^5 / h^5`, stays near `1e-10` of the
/// fifth derivative's size or below.
const SEAM_STEP: f64 = 1e-9;

/// At a knot between the pieces of span `left` (evaluated at `t_left`) and
/// span `right` (at `t_right`), for each order `r = 0..=order`: the jump
/// `|D_r(left) - D_r(right)|` of the one-sided derivatives (192-bit central
/// differences of each piece, `support::reference`), over `scale[r]`.
#[allow(clippy::too_many_arguments)]
fn relative_jumps(
    refc: &mut Reference,
    c: &SphereBSpline,
    left: usize,
    t_left: f64,
    right: usize,
    t_right: f64,
    order: usize,
) -> (Vec<f64>, Vec<f64>) {
    let ctrl: Vec<Vec<f64>> = c.control_points().map(|p| p.to_vec()).collect();
    let (u, k) = (c.knots().knots(), c.degree());
    let a = refc.piece_derivatives(&ctrl, u, k, left, t_left, order, SEAM_STEP);
    let b = refc.piece_derivatives(&ctrl, u, k, right, t_right, order, SEAM_STEP);
    let jumps = (0..=order).map(|r| refc.distance(&a[r], &b[r])).collect();
    let sizes = (0..=order)
        .map(|r| refc.length(&a[r]).max(refc.length(&b[r])))
        .collect();
    (jumps, sizes)
}

/// `[1.2e-3, ...]`.
fn show(v: &[f64]) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x:.1e}")).collect();
    format!("[{}]", s.join(", "))
}

/// The non-empty spans `s` (`u_s < u_(s+1)`) of the domain, in order.
fn spans(c: &SphereBSpline) -> Vec<usize> {
    let (u, k) = (c.knots().knots(), c.degree());
    (k..c.len()).filter(|&s| u[s] < u[s + 1]).collect()
}

/// Jumps of the one-sided derivatives of orders `0..=order` at the seam (the
/// last span at the domain's end against the first at its start) and at
/// every interior knot (`(knot, jumps)`), each over the largest size of that
/// order seen on the curve.
fn seam_and_knot_jumps(
    refc: &mut Reference,
    c: &SphereBSpline,
    order: usize,
) -> (Vec<f64>, Vec<(f64, Vec<f64>)>) {
    let (lo, hi) = c.domain();
    let u = c.knots().knots();
    let s = spans(c);
    let mut scale = vec![0.0f64; order + 1];
    let (seam, sizes) = relative_jumps(refc, c, s[s.len() - 1], hi, s[0], lo, order);
    scale
        .iter_mut()
        .zip(&sizes)
        .for_each(|(a, b)| *a = a.max(*b));
    let mut inner = Vec::new();
    for w in s.windows(2) {
        let knot = u[w[1]];
        let (j, sizes) = relative_jumps(refc, c, w[0], knot, w[1], knot, order);
        scale
            .iter_mut()
            .zip(&sizes)
            .for_each(|(a, b)| *a = a.max(*b));
        inner.push((knot, j));
    }
    let rel = |j: &[f64]| -> Vec<f64> { j.iter().zip(&scale).map(|(x, s)| x / s).collect() };
    let seam = rel(&seam);
    let inner = inner.into_iter().map(|(u, j)| (u, rel(&j))).collect();
    (seam, inner)
}

/// Largest jump, relative to the size of its order on the curve, of a
/// derivative that is continuous: the differences' truncation (up to
/// `5e-16` at interior knots here, where continuity holds exactly for any
/// knots) and, at the seam, the rounding of the periodic knots (the copies
/// `u_j +- T` are rounded to `f64`, about `1e-16` relative). A break of
/// continuity shows as a jump of `1e-2` or more here.
const CONTINUOUS: f64 = 1e-14;

/// Issue 24: the seam of a closed curve of degree `k` is `C^(k-1)` as the
/// docs claim, checked to the order `k - 1` (beyond the second derivative,
/// which the library does not expose) by 192-bit differences of the two
/// pieces that meet there; so is every interior simple knot. The same check
/// sees the jump of order `k` at the seam and the knots, of order `k - 1`
/// at a double knot (inside, and at the seam), and a seam whose stored
/// knots are off by `1e-10`.
#[test]
fn closed_curve_seam_is_c_k_minus_1_to_192_bit_differences() {
    let mut refc = Reference::new();
    let mut r = rng(24);
    for (dim, degree) in [(3, 4), (4, 4), (3, 5), (4, 5)] {
        let ctx = format!("degree {degree} on S^{}", dim - 1);
        let pts = path_around(&mut r, dim, 9, 50f64.to_radians());
        let breaks = vec![0.0, 0.1, 0.3, 0.35, 0.5, 0.62, 0.7, 0.85, 0.9, 1.0];
        let c = SphereBSpline::closed(&pts, degree, Some(breaks.clone())).unwrap();
        let (seam, inner) = seam_and_knot_jumps(&mut refc, &c, degree);
        eprintln!("{ctx}: seam {}", show(&seam));
        for order in 0..degree {
            assert!(
                seam[order] <= CONTINUOUS,
                "{ctx}: derivative {order} jumps at the seam by {:e} relative",
                seam[order]
            );
            for (u, j) in &inner {
                assert!(
                    j[order] <= CONTINUOUS,
                    "{ctx}: derivative {order} jumps at knot {u} by {:e}",
                    j[order]
                );
            }
        }
        // Order k jumps at every simple knot, the seam included.
        let most = inner.iter().map(|(_, j)| j[degree]).fold(0.0, f64::max);
        assert!(
            seam[degree] > 1e-2 && most > 1e-2,
            "{ctx}: {seam:?} {most:e}"
        );

        // A double knot (one more control point): C^(k-2) there, inside
        // (at 0.5) and at the seam (0 = 1).
        for doubled in [4usize, 0] {
            let mut b = breaks.clone();
            b.insert(doubled, breaks[doubled]);
            let mut p = pts.clone();
            p.push(path_around(&mut r, dim, 1, 50f64.to_radians())[0].clone());
            let c = SphereBSpline::closed(&p, degree, Some(b)).unwrap();
            let (seam, inner) = seam_and_knot_jumps(&mut refc, &c, degree);
            let at = if doubled == 0 {
                seam
            } else {
                inner.iter().find(|(u, _)| *u == 0.5).unwrap().1.clone()
            };
            eprintln!("{ctx}, knot {} doubled: {}", breaks[doubled], show(&at));
            assert!(
                at[degree - 1] > 1e-2,
                "{ctx}, knot {} doubled: no jump of order {}: {at:?}",
                breaks[doubled],
                degree - 1
            );
            assert!(
                at[..degree - 1].iter().all(|&j| j <= CONTINUOUS),
                "{ctx}, knot {} doubled: {at:?}",
                breaks[doubled]
            );
        }

        // The stored curve with its last knot that the domain uses (the
        // last lies past every span's reach) off by 1e-10: the seam is no
        // longer smooth, and the check says so (all orders from 1 on).
        let mut u = c.knots().knots().to_vec();
        let last_used = u.len() - 2;
        u[last_used] += 1e-10;
        let ctrl: Vec<&[f64]> = c.control_points().collect();
        let off = SphereBSpline::new(&ctrl, degree, Some(u)).unwrap();
        let (seam, _) = seam_and_knot_jumps(&mut refc, &off, degree);
        assert!(
            seam[1..degree].iter().all(|&j| j > 100.0 * CONTINUOUS),
            "{ctx}, a knot off by 1e-10: seam {seam:?}"
        );
    }
}

/// A loop of `n` points that steps `2 pi m / n` round a circle of angular
/// radius `radius` (a star polygon: neighbours far apart), each point moved
/// by a random vector of length up to 0.15 and normalised, the circle in
/// a random plane of `R^dim`.
fn star_loop(r: &mut impl Rng, dim: usize, n: usize, m: usize, radius: f64) -> Vec<Vec<f64>> {
    use sphspline::random::unit;
    // A random orthonormal frame c, e1, e2 (Gram-Schmidt).
    let mut frame: Vec<Vec<f64>> = Vec::new();
    while frame.len() < 3 {
        let mut v = unit(r, dim);
        for f in &frame {
            let d: f64 = v.iter().zip(f).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(f).for_each(|(a, b)| *a -= d * b);
        }
        let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if l > 0.1 {
            frame.push(v.iter().map(|x| x / l).collect());
        }
    }
    (0..n)
        .map(|i| {
            let phi = std::f64::consts::TAU * (i * m) as f64 / n as f64;
            let jitter = unit(r, dim);
            let size = 0.15 * r.random::<f64>();
            let p: Vec<f64> = (0..dim)
                .map(|k| {
                    radius.cos() * frame[0][k]
                        + radius.sin() * (phi.cos() * frame[1][k] + phi.sin() * frame[2][k])
                        + size * jitter[k]
                })
                .collect();
            let l = p.iter().map(|x| x * x).sum::<f64>().sqrt();
            p.iter().map(|x| x / l).collect()
        })
        .collect()
}

/// Issue 21: loops whose neighbours are far apart (star polygons on `S^2`
/// and `S^3`, 80 to 160 degrees a step, the closing step as wide) that the
/// classic closed solver refuses are refined (`refine` auto, the default,
/// and always), at degrees 2, 3 and 4: more control points than points,
/// every point passed to the interpolation tolerance (evaluated afresh),
/// and closed, `C^(k-1)` at the seam: the curve at the domain's end is its
/// start, and the velocity (and for `k >= 3` the acceleration) just before
/// the end (4 units of rounding) is that at the start to 1e-9 relative.
#[test]
fn wide_loops_the_classic_solver_refuses_are_refined() {
    use sphspline::{Construction, Refine};
    let mut r = rng(2105);
    let mut refused = [0usize; 2];
    for (which, dim) in [3usize, 4].into_iter().enumerate() {
        for &(n, m) in &[(5, 2), (7, 3), (7, 2), (8, 3), (9, 4), (9, 2)] {
            for degree in [3, 2, 4, 3] {
                let radius = (70.0 + 20.0 * r.random::<f64>()).to_radians();
                let pts = star_loop(&mut r, dim, n, m, radius);
                let times: Vec<f64> = (0..=n)
                    .map(|i| i as f64 + 0.3 * r.random::<f64>())
                    .collect();
                let opts = |refine| InterpolationParams {
                    degree,
                    closed: true,
                    refine,
                    ..Default::default()
                };
                let classic = interpolate(&pts, Some(&times), &opts(Refine::Never));
                for (refine, with_times) in [
                    (Refine::Auto, true),
                    (Refine::Always, true),
                    (Refine::Auto, false),
                ] {
                    let it = if with_times {
                        interpolate(&pts, Some(&times), &opts(refine))
                    } else {
                        interpolate(&pts, None, &opts(refine))
                    }
                    .unwrap_or_else(|e| panic!("S^{} {n}/{m} {refine:?}: {e}", dim - 1));
                    let case = format!(
                        "S^{} {n}/{m} degree {degree} {refine:?} times {with_times}",
                        dim - 1
                    );
                    if refine == Refine::Auto {
                        if let (Ok(c), true) = (&classic, with_times) {
                            assert_eq!(&it, c, "{case}: auto is the classic curve");
                        }
                        if it.construction == Construction::Classic {
                            continue;
                        }
                    }
                    assert_eq!(it.construction, Construction::Refined, "{case}");
                    assert!(
                        it.curve.is_closed() && it.curve.degree() == degree,
                        "{case}"
                    );
                    assert!(
                        it.curve.len() > n + degree,
                        "{case}: {} control points",
                        it.curve.len()
                    );
                    for (p, &t) in it.points.iter().zip(&it.params) {
                        let miss = dist(&it.curve.eval(t).unwrap(), p);
                        assert!(miss <= 1.1e-14, "{case}, t {t}: missed by {miss:e}");
                    }
                    let (lo, hi) = it.curve.domain();
                    let (a, b) = (
                        it.curve
                            .derivatives(hi - 4.0 * f64::EPSILON * hi.abs().max(1.0))
                            .unwrap(),
                        it.curve.derivatives(lo).unwrap(),
                    );
                    assert!(
                        dist(&it.curve.eval(hi).unwrap(), &b.point) <= 1e-14,
                        "{case}"
                    );
                    let rel = |x: &[f64], y: &[f64]| {
                        dist(x, y) / y.iter().map(|v| v * v).sum::<f64>().sqrt().max(1.0)
                    };
                    let (jv, ja) = (
                        rel(&a.velocity, &b.velocity),
                        rel(&a.acceleration, &b.acceleration),
                    );
                    // A quadratic's acceleration jumps at every knot.
                    let ja = if degree >= 3 { ja } else { 0.0 };
                    assert!(
                        jv <= 1e-9 && ja <= 1e-9,
                        "{case}: the seam jumps by {jv:e} (velocity), {ja:e} (acceleration)"
                    );
                }
                if classic.is_err() {
                    refused[which] += 1;
                }
            }
        }
    }
    eprintln!("classic refused: {refused:?} of 24 loops on S^2, S^3");
    assert!(refused.iter().all(|&c| c >= 6), "{refused:?}");
}
