//! Closed curves (periodic B-splines): the seam is as smooth as any other
//! knot, interpolating loops pass through their points, and a loop of a
//! constant-rate rotation is reproduced exactly.

use glam::{DQuat, DVec3};
use rand::Rng;
use sphspline::random::{path_around, rng};
use sphspline::{interpolate, InterpolationParams, Parametrization, RotationSpline, SphereBSpline};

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
        let it = interpolate(&pts, &opts).unwrap();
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

/// Closed curves go through the ordinary batch layout (stored control
/// points and knots): the CPU engine and the GPU engine (f32; skipped with a
/// reason without an adapter, except under CI) give the library's samples.
#[test]
fn closed_curves_run_on_both_engines_unchanged() {
    use sphspline::{Backend, CurveBatch, Engine, Iteration};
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
    use sphspline::{interpolate_at, Construction, Refine};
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
                let classic = interpolate_at(&pts, &times, &opts(Refine::Never));
                for (refine, with_times) in [
                    (Refine::Auto, true),
                    (Refine::Always, true),
                    (Refine::Auto, false),
                ] {
                    let it = if with_times {
                        interpolate_at(&pts, &times, &opts(refine))
                    } else {
                        interpolate(&pts, &opts(refine))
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
