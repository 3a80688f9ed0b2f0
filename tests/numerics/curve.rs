//! Integration tests of [`sphspline::SphereBSpline`]: spherical B-spline
//! curves on `S^1`, `S^2`, `S^3` and `S^5`, checked against independent
//! computations (an own Cox-de Boor recursion and de Boor's algorithm,
//! Bernstein polynomials, slerp in closed form, the one-dimensional angle
//! spline on a great circle, finite differences) and known properties
//! (end-point interpolation, rotation invariance, the flat limit).

use crate::curve_support;
use crate::support;

use curve_support as cs;
use sphspline::{weighted_average, Error, Iteration, KnotVector, SphereBSpline};
use support::{angle, dot, mat_vec, norm, unit, Gen};

/// Ambient dimensions tested: `S^1`, `S^2`, `S^3` and `S^5`.
const DIMS: [usize; 4] = [2, 3, 4, 6];

/// How the knots of a random case are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
enum KnotKind {
    /// `None` passed to the constructor: clamped uniform on `[0, 1]`.
    Default,
    /// Random interior knots, some repeated, random clamped domain.
    RandomClamped,
    /// Random increasing knots, not clamped.
    Unclamped,
}

/// A random curve: its control points (unit vectors), degree and the knots
/// the test believes it has.
struct Case {
    label: String,
    points: Vec<Vec<f64>>,
    degree: usize,
    knots: Vec<f64>,
    kind: KnotKind,
}

impl Case {
    fn curve(&self) -> SphereBSpline {
        let knots = match self.kind {
            KnotKind::Default => None,
            _ => Some(self.knots.clone()),
        };
        SphereBSpline::new(&self.points, self.degree, knots)
            .unwrap_or_else(|e| panic!("{}: {e}", self.label))
    }

    fn domain(&self) -> (f64, f64) {
        cs::domain(&self.knots, self.degree)
    }

    /// Parameters over the domain: both ends, every knot inside it, and
    /// random values.
    fn params(&self, g: &mut Gen, random: usize) -> Vec<f64> {
        let (lo, hi) = self.domain();
        let mut ts = vec![lo, hi];
        ts.extend(self.knots.iter().copied().filter(|&u| u >= lo && u <= hi));
        ts.extend((0..random).map(|_| g.uniform(lo, hi)));
        ts
    }
}

/// Control points: either `count` points in a cap of radius 30 to 45
/// degrees (so spread up to 90 degrees), or a random walk whose steps keep
/// every span in an open hemisphere (up to 60 degree steps).
fn random_points(g: &mut Gen, dim: usize, count: usize, degree: usize) -> Vec<Vec<f64>> {
    if g.uniform(0.0, 1.0) < 0.5 {
        let r = g.uniform(30.0, 45.0).to_radians();
        g.cap(dim, count, r).1
    } else {
        cs::walk(g, dim, count, cs::safe_step(degree, 60f64.to_radians()))
    }
}

fn random_case(g: &mut Gen, dim: usize, degree: usize, kind: KnotKind) -> Case {
    let count = degree + 1 + g.int(0, 7);
    let points = random_points(g, dim, count, degree);
    let knots = match kind {
        KnotKind::Default => cs::clamped_uniform(count, degree, 0.0, 1.0),
        KnotKind::RandomClamped => cs::random_clamped(g, count, degree, 0.3, degree),
        KnotKind::Unclamped => cs::random_unclamped(g, count, degree),
    };
    Case {
        label: format!(
            "S^{} degree {degree} {count} points {kind:?} knots {knots:?}",
            dim - 1
        ),
        points,
        degree,
        knots,
        kind,
    }
}

/// Every combination of dimension, degree 1..=5 and knot kind, `per` times.
fn cases(seed: u64, per: usize, kinds: &[KnotKind]) -> Vec<Case> {
    let mut g = Gen::new(seed);
    let mut out = Vec::new();
    for &dim in &DIMS {
        for degree in 1..=5 {
            for &kind in kinds {
                for _ in 0..per {
                    out.push(random_case(&mut g, dim, degree, kind));
                }
            }
        }
    }
    out
}

/// Largest error seen, with its case, printed at the end of a test.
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

#[test]
fn clamped_curves_hit_first_and_last_control_points() {
    let mut worst = Worst::default();
    for case in cases(11, 4, &[KnotKind::Default, KnotKind::RandomClamped]) {
        let curve = case.curve();
        let (lo, hi) = case.domain();
        assert_eq!(curve.domain(), (lo, hi), "{}", case.label);
        let first = curve.eval(lo).unwrap();
        let last = curve.eval(hi).unwrap();
        let n = case.points.len() - 1;
        for (got, want, what) in [
            (&first, &case.points[0], "first"),
            (&last, &case.points[n], "last"),
        ] {
            let e = angle(got, want);
            assert!(
                e <= 1e-15,
                "{}: {what} control point missed by {e:e} rad",
                case.label
            );
            worst.see(e, || case.label.clone());
        }
    }
    println!("end points: worst miss {:e} rad ({})", worst.err, worst.at);
}

#[test]
fn samples_are_unit_vectors() {
    let mut g = Gen::new(12);
    let mut worst = Worst::default();
    let kinds = [
        KnotKind::Default,
        KnotKind::RandomClamped,
        KnotKind::Unclamped,
    ];
    for case in cases(13, 3, &kinds) {
        let curve = case.curve();
        for t in case.params(&mut g, 40) {
            let s = curve.eval(t).unwrap();
            assert_eq!(s.len(), case.points[0].len());
            let e = (norm(&s) - 1.0).abs();
            assert!(e < 4e-16, "{} t = {t}: |s| - 1 = {e:e}", case.label);
            worst.see(e, || format!("{} t = {t}", case.label));
        }
    }
    println!(
        "unit length: worst ||s| - 1| = {:e} ({})",
        worst.err, worst.at
    );
}

/// The sample is the spherical average of the control points with weights
/// `N_j(t)` from an independent Cox-de Boor recursion: the weighted log
/// maps cancel there, and it lies in the spherical convex hull.
#[test]
fn samples_satisfy_the_critical_point_condition_with_independent_basis() {
    let mut g = Gen::new(14);
    let mut worst = Worst::default();
    let kinds = [
        KnotKind::Default,
        KnotKind::RandomClamped,
        KnotKind::Unclamped,
    ];
    for case in cases(15, 3, &kinds) {
        let curve = case.curve();
        for t in case.params(&mut g, 25) {
            let s = curve.eval(t).unwrap();
            let w = cs::basis_all(&case.knots, case.degree, t);
            let total: f64 = w.iter().sum();
            assert!(
                (total - 1.0).abs() < 1e-14,
                "{}: basis sums to {total}",
                case.label
            );
            let r = cs::gradient_norm(&case.points, &w, &s);
            assert!(
                r <= 2e-15,
                "{} t = {t}: |sum N_j l_s(p_j)| = {r:e}",
                case.label
            );
            worst.see(r, || format!("{} t = {t}", case.label));
            // Inside the hull: on the positive side of every hemisphere that
            // holds the blended points, for example the one centred on their
            // Euclidean mean when that works.
            let mut m = vec![0.0; s.len()];
            for (p, &wj) in case.points.iter().zip(&w) {
                m.iter_mut().zip(p).for_each(|(mk, pk)| *mk += wj * pk);
            }
            let used: Vec<&Vec<f64>> = case
                .points
                .iter()
                .zip(&w)
                .filter(|&(_, &wj)| wj > 0.0)
                .map(|(p, _)| p)
                .collect();
            if used.iter().all(|p| dot(p, &m) > 0.0) {
                assert!(
                    dot(&s, &m) > 0.0,
                    "{} t = {t}: sample outside the hull",
                    case.label
                );
            }
        }
    }
    println!(
        "critical point: worst |sum N_j l_s(p_j)| = {:e} ({})",
        worst.err, worst.at
    );
}

/// One-sided finite differences at `u` of the curve, with step `h`:
/// first derivative `(3 s(u) - 4 s(u - h) + s(u - 2h)) / 2h` and second
/// derivative `(2 s(u) - 5 s(u - h) + 4 s(u - 2h) - s(u - 3h)) / h^2` from
/// the left (`side = -1`), mirrored from the right (`side = +1`); both are
/// second-order accurate and use only one knot span.
fn one_sided(curve: &SphereBSpline, u: f64, h: f64, side: f64) -> (Vec<f64>, Vec<f64>) {
    let s: Vec<Vec<f64>> = (0..4)
        .map(|j| curve.eval(u + side * h * j as f64).unwrap())
        .collect();
    let d1 = (0..s[0].len())
        .map(|k| -side * (3.0 * s[0][k] - 4.0 * s[1][k] + s[2][k]) / (2.0 * h))
        .collect();
    let d2 = (0..s[0].len())
        .map(|k| (2.0 * s[0][k] - 5.0 * s[1][k] + 4.0 * s[2][k] - s[3][k]) / (h * h))
        .collect();
    (d1, d2)
}

/// Left and right first and second derivatives at `u`, at steps `h` and
/// `h / 2`; returns `(mismatch, tolerance, scale)` for the first and the
/// second derivative. The tolerance is derived from `h`: both one-sided
/// formulas have error `C h^2`, estimated a posteriori as
/// `|D(h) - D(h/2)| / 3` (Richardson), plus the rounding `~ 12 eps / h^k`.
fn knot_continuity(curve: &SphereBSpline, u: f64, h: f64) -> [(f64, f64, f64); 2] {
    let (l1a, l2a) = one_sided(curve, u, h, -1.0);
    let (r1a, r2a) = one_sided(curve, u, h, 1.0);
    let (l1b, l2b) = one_sided(curve, u, h / 2.0, -1.0);
    let (r1b, r2b) = one_sided(curve, u, h / 2.0, 1.0);
    let hb = h / 2.0;
    let eps = f64::EPSILON;
    let one = |la: &[f64], lb: &[f64], ra: &[f64], rb: &[f64], round: f64| {
        let mismatch = norm(&cs::sub(lb, rb));
        let est = norm(&cs::sub(la, lb)) / 3.0 + norm(&cs::sub(ra, rb)) / 3.0;
        (mismatch, 2.0 * est + round, norm(lb).max(norm(rb)))
    };
    [
        one(&l1a, &l1b, &r1a, &r1b, 64.0 * eps / hb),
        one(&l2a, &l2b, &r2a, &r2b, 256.0 * eps / (hb * hb)),
    ]
}

/// Cubic curves with well-separated simple interior knots on `[0, 1]`.
fn cubic_with_knots(g: &mut Gen, dim: usize, interior: &[f64]) -> SphereBSpline {
    let count = interior.len() + 4;
    let pts = cs::walk(g, dim, count, cs::safe_step(3, 45f64.to_radians()));
    let mut knots = vec![0.0; 4];
    knots.extend_from_slice(interior);
    knots.extend([1.0; 4]);
    SphereBSpline::new(&pts, 3, Some(knots)).unwrap()
}

#[test]
fn cubic_curves_are_c2_across_simple_knots() {
    let mut g = Gen::new(16);
    let h = 2e-3;
    let (mut w1, mut w2) = (Worst::default(), Worst::default());
    for &dim in &DIMS {
        for rep in 0..4 {
            // 3 to 6 interior knots at least 0.06 apart.
            let m = 3 + rep;
            let mut interior: Vec<f64> = Vec::new();
            while interior.len() < m {
                let u = g.uniform(0.06, 0.94);
                if interior.iter().all(|v| (u - v).abs() >= 0.06) {
                    interior.push(u);
                }
            }
            interior.sort_by(f64::total_cmp);
            let curve = cubic_with_knots(&mut g, dim, &interior);
            for &u in &interior {
                let [(m1, tol1, sc1), (m2, tol2, sc2)] = knot_continuity(&curve, u, h);
                let ctx = format!("S^{} knots {interior:?} at u = {u}", dim - 1);
                assert!(
                    m1 <= tol1,
                    "{ctx}: s' jumps by {m1:e} (tolerance {tol1:e}, |s'| {sc1:e})"
                );
                assert!(
                    m2 <= tol2,
                    "{ctx}: s'' jumps by {m2:e} (tolerance {tol2:e}, |s''| {sc2:e})"
                );
                w1.see(m1 / sc1, || ctx.clone());
                w2.see(m2 / sc2, || ctx.clone());
            }
        }
    }
    println!(
        "C2 at simple knots (h = {h}): worst relative jump of s' {:e} ({}), of s'' {:e} ({})",
        w1.err, w1.at, w2.err, w2.at
    );
}

/// The test above can fail: at a double knot a cubic is only `C^1`, and the
/// same finite differences see the second derivative jump; at a triple knot
/// it is only `C^0`, and the first derivative jumps too.
#[test]
fn repeated_knots_break_smoothness_visibly() {
    let mut g = Gen::new(17);
    let h = 2e-3;
    for &dim in &DIMS {
        let curve = cubic_with_knots(&mut g, dim, &[0.2, 0.45, 0.45, 0.7]);
        let [(m1, tol1, sc1), (m2, tol2, sc2)] = knot_continuity(&curve, 0.45, h);
        println!(
            "S^{} double knot: s' jump {m1:e} (tol {tol1:e}, |s'| {sc1:e}); s'' jump {m2:e} (tol {tol2:e}, |s''| {sc2:e})",
            dim - 1
        );
        assert!(
            m1 <= tol1,
            "S^{}: C^1 must hold at a double knot: {m1:e} > {tol1:e}",
            dim - 1
        );
        assert!(
            m2 > 100.0 * tol2 && m2 > 1e-2 * sc2,
            "S^{}: s'' should jump at a double knot: {m2:e} (tolerance {tol2:e}, |s''| {sc2:e})",
            dim - 1
        );
        let curve = cubic_with_knots(&mut g, dim, &[0.3, 0.5, 0.5, 0.5, 0.8]);
        let [(m1, tol1, sc1), _] = knot_continuity(&curve, 0.5, h);
        assert!(
            m1 > 100.0 * tol1 && m1 > 1e-2 * sc1,
            "S^{}: s' should jump at a triple knot: {m1:e} (tolerance {tol1:e}, |s'| {sc1:e})",
            dim - 1
        );
    }
}

/// Control points on one great circle, at angles `a_j` (in the plane of
/// `e1`, `e2`) with every span's angles inside an interval shorter than
/// `pi`. There the spherical average of points at angles `a_j` is the point
/// at angle `sum w_j a_j`: at that point every distance is `|phi - a_j|`,
/// so the derivative of `1/2 sum w_j (phi - a_j)^2` vanishes, and the
/// critical point in an open half circle is unique. By symmetry (reflection
/// through the plane) it lies on the circle. So the curve is
/// `cos(phi(t)) e1 + sin(phi(t)) e2` with `phi` the Euclidean B-spline of
/// the angles, here computed by de Boor's algorithm.
#[test]
fn great_circle_curves_stay_on_it_and_follow_the_angle_spline() {
    let mut g = Gen::new(18);
    let (mut wplane, mut wangle) = (Worst::default(), Worst::default());
    for &dim in &DIMS {
        for degree in 1..=5 {
            for rep in 0..4 {
                let e1 = g.unit(dim);
                let e2 = g.tangent(&e1);
                let count = degree + 1 + g.int(0, 10);
                let step = 1.0f64.min(0.95 * std::f64::consts::PI / degree as f64);
                let mut a = vec![g.uniform(-3.0, 3.0)];
                while a.len() < count {
                    let sign = if g.uniform(0.0, 1.0) < 0.2 { -1.0 } else { 1.0 };
                    a.push(a.last().unwrap() + sign * g.uniform(0.05, step));
                }
                let on = |phi: f64| -> Vec<f64> {
                    e1.iter()
                        .zip(&e2)
                        .map(|(x, y)| phi.cos() * x + phi.sin() * y)
                        .collect()
                };
                let pts: Vec<Vec<f64>> = a.iter().map(|&x| on(x)).collect();
                let knots = if rep % 2 == 0 {
                    cs::clamped_uniform(count, degree, 0.0, 1.0)
                } else {
                    cs::random_clamped(&mut g, count, degree, 0.3, degree)
                };
                let curve = SphereBSpline::new(&pts, degree, Some(knots.clone())).unwrap();
                let angles: Vec<Vec<f64>> = a.iter().map(|&x| vec![x]).collect();
                let (lo, hi) = cs::domain(&knots, degree);
                let ctx = format!("S^{} degree {degree} angles {a:?}", dim - 1);
                for j in 0..=60 {
                    let t = lo + (hi - lo) * j as f64 / 60.0;
                    let s = curve.eval(t).unwrap();
                    let (c1, c2) = (dot(&s, &e1), dot(&s, &e2));
                    let off: Vec<f64> = s
                        .iter()
                        .zip(e1.iter().zip(&e2))
                        .map(|(x, (y, z))| x - c1 * y - c2 * z)
                        .collect();
                    let d = norm(&off);
                    assert!(d <= 1e-15, "{ctx} t = {t}: {d:e} off the plane");
                    wplane.see(d, || format!("{ctx} t = {t}"));
                    let phi = cs::de_boor(&knots, degree, &angles, t)[0];
                    let e = angle(&s, &on(phi));
                    let tol = 2e-15 + 2.0 * f64::EPSILON * phi.abs();
                    assert!(
                        e <= tol,
                        "{ctx} t = {t}: {e:e} rad from the angle spline (phi = {phi})"
                    );
                    wangle.see(e, || format!("{ctx} t = {t}"));
                }
            }
        }
    }
    println!(
        "great circle: worst distance to the plane {:e} ({})",
        wplane.err, wplane.at
    );
    println!(
        "great circle: worst angle to the angle spline {:e} ({})",
        wangle.err, wangle.at
    );
}

#[test]
fn rotating_the_control_points_rotates_the_curve() {
    let mut g = Gen::new(19);
    let mut worst = Worst::default();
    let kinds = [
        KnotKind::Default,
        KnotKind::RandomClamped,
        KnotKind::Unclamped,
    ];
    for case in cases(20, 2, &kinds) {
        let r = g.rotation(case.points[0].len());
        let rotated = SphereBSpline::new(
            &cs::rotate_all(&r, &case.points),
            case.degree,
            Some(case.knots.clone()),
        )
        .unwrap();
        let curve = case.curve();
        for t in case.params(&mut g, 20) {
            let want = mat_vec(&r, &curve.eval(t).unwrap());
            let got = rotated.eval(t).unwrap();
            let e = angle(&got, &want);
            assert!(
                e <= 2e-15,
                "{} t = {t}: rotated curve off by {e:e} rad",
                case.label
            );
            worst.see(e, || format!("{} t = {t}", case.label));
        }
    }
    println!("rotation: worst {:e} rad ({})", worst.err, worst.at);
}

/// Control points within `eps` of a centre: the spherical average and the
/// normalised Euclidean mean of points within `2 eps` of each other differ by
/// at most `|sum w_i v_i |v_i|^2| / 6 <= (2 eps)^3 / 6` (to leading order,
/// `v_i` the log maps at the average), so the curve agrees with the
/// normalised Euclidean B-spline to second order, the error scaling like
/// `eps^3`.
#[test]
fn flat_limit_is_the_normalised_euclidean_bspline() {
    let mut g = Gen::new(21);
    let mut worst = Worst::default();
    let mut ratios = Vec::new();
    for &dim in &DIMS {
        for degree in 1..=5 {
            for rep in 0..3 {
                let count = degree + 1 + g.int(0, 6);
                let c = g.unit(dim);
                let dirs: Vec<Vec<f64>> = (0..count)
                    .map(|_| {
                        let r = g.uniform(0.2, 1.0);
                        g.tangent(&c).iter().map(|x| r * x).collect()
                    })
                    .collect();
                let knots = if rep == 0 {
                    cs::clamped_uniform(count, degree, 0.0, 1.0)
                } else {
                    cs::random_clamped(&mut g, count, degree, 0.3, degree)
                };
                let (lo, hi) = cs::domain(&knots, degree);
                let ts: Vec<f64> = (0..15).map(|_| g.uniform(lo, hi)).collect();
                let mut err_at = |eps: f64| -> f64 {
                    let pts: Vec<Vec<f64>> = dirs
                        .iter()
                        .map(|v| cs::exp_at(&c, &v.iter().map(|x| eps * x).collect::<Vec<_>>()))
                        .collect();
                    let curve = SphereBSpline::new(&pts, degree, Some(knots.clone())).unwrap();
                    let mut e_max = 0.0f64;
                    for &t in &ts {
                        let s = curve.eval(t).unwrap();
                        let flat = unit(&cs::de_boor(&knots, degree, &pts, t));
                        let e = angle(&s, &flat);
                        let tol = 2.0 * eps.powi(3) + 1e-15;
                        let ctx = format!("S^{} degree {degree} eps {eps:e} t = {t}", dim - 1);
                        assert!(
                            e <= tol,
                            "{ctx}: {e:e} rad from the Euclidean spline (tol {tol:e})"
                        );
                        if eps == 1e-4 {
                            worst.see(e / eps.powi(3), || ctx.clone());
                        }
                        e_max = e_max.max(e);
                    }
                    e_max
                };
                let (e2, e3) = (err_at(1e-2), err_at(1e-3));
                err_at(1e-4);
                // Cubic scaling: ten times closer, a thousand times smaller.
                if e2 > 1e-12 {
                    let ratio = e2 / e3;
                    assert!(
                        (500.0..2000.0).contains(&ratio),
                        "S^{} degree {degree}: error {e2:e} at eps 1e-2, {e3:e} at 1e-3: ratio {ratio} is not ~1000",
                        dim - 1
                    );
                    ratios.push(ratio);
                }
            }
        }
    }
    let (rmin, rmax) = ratios
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
    println!(
        "flat limit: worst error / eps^3 at eps = 1e-4: {:e} ({}); error ratio eps 1e-2 vs 1e-3 in [{rmin:.1}, {rmax:.1}] over {} curves",
        worst.err,
        worst.at,
        ratios.len()
    );
}

#[test]
fn bezier_weights_are_bernstein_polynomials() {
    let mut g = Gen::new(22);
    let (mut wavg, mut wgrad) = (Worst::default(), Worst::default());
    for &dim in &DIMS {
        for n in 1..=5 {
            for _ in 0..3 {
                let r = g.uniform(20.0, 45.0).to_radians();
                let pts = g.cap(dim, n + 1, r).1;
                let curve = SphereBSpline::bezier(&pts).unwrap();
                assert_eq!(curve.degree(), n);
                assert_eq!(curve.domain(), (0.0, 1.0));
                let mut knots = vec![0.0; n + 1];
                knots.extend(vec![1.0; n + 1]);
                assert_eq!(curve.knots().knots(), &knots[..]);
                for j in 0..=40 {
                    let t = if j == 0 {
                        0.0
                    } else if j == 40 {
                        1.0
                    } else {
                        g.uniform(0.0, 1.0)
                    };
                    let w: Vec<f64> = (0..=n).map(|i| cs::bernstein(n, i, t)).collect();
                    let s = curve.eval(t).unwrap();
                    let avg = weighted_average(&pts, &w, &Iteration::default()).unwrap();
                    let e = angle(&s, &avg.point);
                    let ctx = format!("S^{} Bezier degree {n} t = {t}", dim - 1);
                    assert!(
                        e <= 1e-15,
                        "{ctx}: {e:e} rad from the Bernstein-weighted average"
                    );
                    wavg.see(e, || ctx.clone());
                    let r = cs::gradient_norm(&pts, &w, &s);
                    assert!(r <= 2e-15, "{ctx}: |sum B_j l_s(p_j)| = {r:e}");
                    wgrad.see(r, || ctx.clone());
                }
            }
        }
    }
    println!(
        "Bezier: worst angle to weighted_average {:e} ({})",
        wavg.err, wavg.at
    );
    println!(
        "Bezier: worst |sum B_j l_s(p_j)| {:e} ({})",
        wgrad.err, wgrad.at
    );
}

/// `sin((1 - tau) theta) / sin(theta) a + sin(tau theta) / sin(theta) b`,
/// and a bound on its own rounding error: the two terms are up to
/// `1 / sin(theta)` long and cancel for wide arcs, so the sum carries
/// about `eps (|f_a| + |f_b|)` of error.
fn slerp_closed_form(a: &[f64], b: &[f64], tau: f64) -> (Vec<f64>, f64) {
    let th = angle(a, b);
    let (fa, fb) = (
        ((1.0 - tau) * th).sin() / th.sin(),
        (tau * th).sin() / th.sin(),
    );
    let p = a.iter().zip(b).map(|(x, y)| fa * x + fb * y).collect();
    (p, 4.0 * f64::EPSILON * (fa.abs() + fb.abs()))
}

#[test]
fn two_control_points_of_degree_one_are_slerp() {
    let mut g = Gen::new(23);
    let mut worst = Worst::default();
    for &dim in &DIMS {
        for deg in [1.0, 10.0, 45.0, 90.0, 135.0, 170.0] {
            let a = g.unit(dim);
            let b = cs::exp_at(
                &a,
                &g.tangent(&a)
                    .iter()
                    .map(|x| x * f64::to_radians(deg))
                    .collect::<Vec<_>>(),
            );
            // Default knots [0, 0, 1, 1] and a shifted, scaled domain.
            let lo = g.uniform(-2.0, 2.0);
            let hi = lo + g.uniform(0.1, 5.0);
            for (curve, lo, hi) in [
                (SphereBSpline::new(&[&a, &b], 1, None).unwrap(), 0.0, 1.0),
                (
                    SphereBSpline::new(&[&a, &b], 1, Some(vec![lo, lo, hi, hi])).unwrap(),
                    lo,
                    hi,
                ),
            ] {
                for j in 0..=50 {
                    let tau = j as f64 / 50.0;
                    let t = if j == 50 { hi } else { lo + (hi - lo) * tau };
                    let tau = (t - lo) / (hi - lo);
                    let (want, round) = slerp_closed_form(&a, &b, tau);
                    let e = angle(&curve.eval(t).unwrap(), &want);
                    let ctx = format!("S^{} arc {deg} degrees tau = {tau}", dim - 1);
                    let tol = 5e-16 + round;
                    assert!(e <= tol, "{ctx}: {e:e} rad from slerp (tolerance {tol:e})");
                    worst.see(e, || ctx.clone());
                }
            }
        }
    }
    println!("slerp: worst {:e} rad ({})", worst.err, worst.at);
}

/// Degree 1 on any knots is slerp, span by span: on `[u_s, u_(s+1)]` only
/// `p_(s-1)` and `p_s` blend, with weights `1 - tau`, `tau`.
#[test]
fn degree_one_curves_are_piecewise_slerp() {
    let mut g = Gen::new(24);
    let mut worst = Worst::default();
    for &dim in &DIMS {
        for rep in 0..6 {
            let count = 2 + g.int(0, 8);
            // Steps up to 170 degrees: two points always lie in an open
            // hemisphere unless antipodal.
            let pts = cs::walk(&mut g, dim, count, 170f64.to_radians());
            let knots = match rep % 3 {
                0 => cs::clamped_uniform(count, 1, 0.0, 1.0),
                1 => cs::random_clamped(&mut g, count, 1, 0.0, 1),
                _ => cs::random_unclamped(&mut g, count, 1),
            };
            let curve = SphereBSpline::new(&pts, 1, Some(knots.clone())).unwrap();
            let (lo, hi) = cs::domain(&knots, 1);
            for j in 0..=80 {
                let t = if j == 80 {
                    hi
                } else {
                    lo + (hi - lo) * j as f64 / 80.0
                };
                let s = cs::span_of(&knots, 1, t);
                let tau = (t - knots[s]) / (knots[s + 1] - knots[s]);
                let (want, round) = slerp_closed_form(&pts[s - 1], &pts[s], tau);
                let e = angle(&curve.eval(t).unwrap(), &want);
                let ctx = format!("S^{} knots {knots:?} t = {t}", dim - 1);
                let tol = 5e-16 + round;
                assert!(
                    e <= tol,
                    "{ctx}: {e:e} rad from piecewise slerp (tolerance {tol:e})"
                );
                worst.see(e, || ctx.clone());
            }
        }
    }
    println!("piecewise slerp: worst {:e} rad ({})", worst.err, worst.at);
}

#[test]
fn eval_many_matches_eval() {
    let mut g = Gen::new(25);
    let mut worst = Worst::default();
    let kinds = [
        KnotKind::Default,
        KnotKind::RandomClamped,
        KnotKind::Unclamped,
    ];
    for case in cases(26, 2, &kinds) {
        let curve = case.curve();
        let (lo, hi) = case.domain();
        // A sorted sweep (warm starts from close neighbours) and the same
        // parameters shuffled (warm starts from far away).
        let mut ts: Vec<f64> = (0..60).map(|_| g.uniform(lo, hi)).collect();
        ts.extend([lo, hi]);
        ts.sort_by(f64::total_cmp);
        let perm = g.permutation(ts.len());
        let shuffled: Vec<f64> = perm.iter().map(|&i| ts[i]).collect();
        for list in [&ts, &shuffled] {
            let many = curve.eval_many(list, &Iteration::default()).unwrap();
            assert_eq!(many.len(), list.len());
            for (&t, s) in list.iter().zip(&many) {
                let e = angle(s, &curve.eval(t).unwrap());
                assert!(
                    e <= 1e-15,
                    "{} t = {t}: eval_many off eval by {e:e} rad",
                    case.label
                );
                worst.see(e, || format!("{} t = {t}", case.label));
            }
        }
        assert!(curve
            .eval_many(&[], &Iteration::default())
            .unwrap()
            .is_empty());
    }
    println!(
        "eval_many vs eval: worst {:e} rad ({})",
        worst.err, worst.at
    );
}

/// A warm start anywhere on the sphere leads to the same sample: `f` has
/// other critical points (on `S^1` a second local minimum the long way
/// round, saddles on `S^d`), and a warm start near one of them must not
/// end there. Wide curves (spans up to about 180 degrees) make them easy
/// to reach.
#[test]
fn warm_starts_from_anywhere_give_the_same_sample() {
    let mut g = Gen::new(33);
    let mut worst = Worst::default();
    for &dim in &DIMS {
        for degree in 1..=5 {
            for _ in 0..6 {
                let count = degree + 1 + g.int(0, 4);
                let pts = g.cap(dim, count, 89f64.to_radians()).1;
                let curve = SphereBSpline::new(&pts, degree, None).unwrap();
                for _ in 0..10 {
                    let t = g.uniform(0.0, 1.0);
                    let cold = curve.eval(t).unwrap();
                    let mut starts = vec![g.unit(dim), cold.iter().map(|x| -x).collect()];
                    starts.push(pts[g.int(0, count - 1)].iter().map(|x| -x).collect());
                    for w in starts {
                        let got = curve.eval_with(t, Some(&w), &Iteration::default()).unwrap();
                        let e = angle(&got.point, &cold);
                        let ctx = format!("S^{} degree {degree} t = {t} warm {w:?}", dim - 1);
                        assert!(e <= 1e-15, "{ctx}: {e:e} rad from the cold start");
                        worst.see(e, || ctx.clone());
                    }
                }
            }
        }
        // The far side of a curve round a great circle: the first sample
        // (0 degrees) is a critical point of the second average (180
        // degrees, midway between 130 and 230).
        let e1 = g.unit(dim);
        let e2 = g.tangent(&e1);
        let on = |a: f64| -> Vec<f64> {
            let a = a.to_radians();
            e1.iter()
                .zip(&e2)
                .map(|(x, y)| a.cos() * x + a.sin() * y)
                .collect()
        };
        let ring: Vec<Vec<f64>> = [0.0, 65.0, 130.0, 230.0, 300.0]
            .iter()
            .map(|&a| on(a))
            .collect();
        let curve = SphereBSpline::new(&ring, 1, None).unwrap();
        let many = curve
            .eval_many(&[0.0, 0.625, 0.0, 0.625], &Iteration::default())
            .unwrap();
        for (s, a) in many.iter().zip([0.0, 180.0, 0.0, 180.0]) {
            let e = angle(s, &on(a));
            assert!(
                e <= 1e-15,
                "S^{}: sample at {a} degrees off by {e:e} rad",
                dim - 1
            );
        }
    }
    println!(
        "warm starts: worst {:e} rad from the cold start ({})",
        worst.err, worst.at
    );
}

#[test]
fn sample_is_evenly_spaced_and_includes_both_ends() {
    for case in cases(
        28,
        1,
        &[
            KnotKind::Default,
            KnotKind::RandomClamped,
            KnotKind::Unclamped,
        ],
    ) {
        let curve = case.curve();
        let (lo, hi) = case.domain();
        for count in [0, 1, 2, 3, 17, 100] {
            let samples = curve.sample(count, &Iteration::default()).unwrap();
            assert_eq!(samples.len(), count, "{}", case.label);
            if count == 0 {
                continue;
            }
            assert_eq!(samples[0].0, lo, "{}: first sample", case.label);
            if count > 1 {
                assert_eq!(samples[count - 1].0, hi, "{}: last sample", case.label);
            }
            for (j, (t, p)) in samples.iter().enumerate() {
                if count > 1 {
                    let want = lo + (hi - lo) * j as f64 / (count - 1) as f64;
                    assert!(
                        (t - want).abs() <= 4.0 * f64::EPSILON * (lo.abs() + hi.abs()),
                        "{}: t_{j} = {t}, want {want}",
                        case.label
                    );
                }
                let e = angle(p, &curve.eval(*t).unwrap());
                assert!(e <= 1e-15, "{}: sample {j} off eval by {e:e}", case.label);
            }
            if case.kind != KnotKind::Unclamped && count > 1 {
                let n = case.points.len() - 1;
                assert!(angle(&samples[0].1, &case.points[0]) <= 1e-15);
                assert!(angle(&samples[count - 1].1, &case.points[n]) <= 1e-15);
            }
        }
    }
}

#[test]
fn invalid_knots_are_rejected() {
    let pts = Gen::new(29).cap(3, 5, 0.5).1;
    let bad = |knots: Vec<f64>| {
        let e = SphereBSpline::new(&pts, 2, Some(knots.clone())).unwrap_err();
        assert!(
            matches!(e.root(), Error::InvalidKnots(_)),
            "{knots:?}: {e:?}"
        );
        let e2 = KnotVector::new(knots.clone(), 2, 5).unwrap_err();
        assert!(matches!(e2, Error::InvalidKnots(_)), "{knots:?}: {e2:?}");
    };
    // 5 points, degree 2: 8 knots wanted.
    bad(vec![0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0]);
    bad(vec![0.0, 0.0, 0.0, 0.3, 0.6, 1.0, 1.0, 1.0, 1.0]);
    bad(vec![]);
    // Decreasing.
    bad(vec![0.0, 0.0, 0.0, 0.6, 0.3, 1.0, 1.0, 1.0]);
    bad(vec![1.0, 1.0, 1.0, 0.5, 0.5, 0.0, 0.0, 0.0]);
    // Multiplicity above degree + 1.
    bad(vec![0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0]);
    bad(vec![0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.5, 1.0]);
    // Not finite.
    bad(vec![0.0, 0.0, 0.0, f64::NAN, 0.6, 1.0, 1.0, 1.0]);
    bad(vec![0.0, 0.0, 0.0, 0.3, 0.6, 1.0, 1.0, f64::INFINITY]);
    bad(vec![f64::NEG_INFINITY, 0.0, 0.0, 0.3, 0.6, 1.0, 1.0, 1.0]);
    // Empty domain u_k = u_(n+1).
    bad(vec![0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0]);
    // Multiplicity degree + 1 is allowed, inside too (a break in the curve).
    SphereBSpline::new(&pts, 2, Some(vec![0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0])).unwrap();
    SphereBSpline::new(&pts, 2, Some(vec![0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0])).unwrap();
    // A knot vector for another number of control points.
    let kv = KnotVector::clamped_uniform(6, 2).unwrap();
    let e = SphereBSpline::with_knots(&pts, kv).unwrap_err();
    assert!(matches!(e.root(), Error::InvalidKnots(_)), "{e:?}");
}

#[test]
fn too_few_control_points_are_rejected() {
    let pts = Gen::new(30).cap(4, 3, 0.5).1;
    for degree in 3..=5 {
        let e = SphereBSpline::new(&pts, degree, None).unwrap_err();
        assert!(
            matches!(e.root(), Error::InvalidParameter(_)),
            "degree {degree}: {e:?}"
        );
    }
    SphereBSpline::new(&pts, 2, None).unwrap();
    let none: [[f64; 3]; 0] = [];
    assert_eq!(
        SphereBSpline::new(&none, 0, None).unwrap_err().root(),
        &Error::Empty
    );
    assert_eq!(
        SphereBSpline::new(&none, 2, None).unwrap_err().root(),
        &Error::Empty
    );
    assert_eq!(
        SphereBSpline::bezier(&none).unwrap_err().root(),
        &Error::Empty
    );
}

#[test]
fn parameters_outside_the_domain_are_rejected() {
    let mut g = Gen::new(31);
    let pts = g.cap(3, 6, 0.6).1;
    let knots = vec![-1.0, -1.0, -1.0, -1.0, 0.0, 0.5, 2.0, 2.0, 2.0, 2.0];
    let curve = SphereBSpline::new(&pts, 3, Some(knots)).unwrap();
    assert_eq!(curve.domain(), (-1.0, 2.0));
    for t in [
        -1.0 - 1e-12,
        2.0 + 1e-12,
        -5.0,
        7.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ] {
        let e = curve.eval(t).unwrap_err();
        match e.root() {
            Error::OutOfDomain { t: got, lo, hi } => {
                assert!(got.to_bits() == t.to_bits(), "t = {t}: reported {got}");
                assert_eq!((*lo, *hi), (-1.0, 2.0));
            }
            other => panic!("t = {t}: expected OutOfDomain, got {other:?}"),
        }
        let e = curve
            .eval_many(&[0.0, 0.5, t], &Iteration::default())
            .unwrap_err();
        assert!(
            matches!(e.root(), Error::OutOfDomain { .. }),
            "eval_many t = {t}: {e:?}"
        );
    }
    // The ends themselves are inside.
    curve.eval(-1.0).unwrap();
    curve.eval(2.0).unwrap();
    // A bad warm start is a parameter error, not a NaN.
    for warm in [
        vec![0.0, 0.0, 0.0],
        vec![1.0, f64::NAN, 0.0],
        vec![1.0, 0.0],
    ] {
        let e = curve
            .eval_with(0.5, Some(&warm), &Iteration::default())
            .unwrap_err();
        assert!(
            matches!(e.root(), Error::InvalidParameter(_)),
            "warm {warm:?}: {e:?}"
        );
    }
}

/// Asserts `e` is [`Error::IllPosed`] under a location wrapper naming a span.
#[track_caller]
fn assert_ill_posed_span(e: &Error, ctx: &str) {
    assert!(
        matches!(e, Error::At { .. }),
        "{ctx}: expected a located error, got {e:?}"
    );
    assert!(
        matches!(e.root(), Error::IllPosed { .. }),
        "{ctx}: expected IllPosed, got {e:?}"
    );
    assert!(
        e.to_string().contains("span"),
        "{ctx}: location should name the span: {e}"
    );
}

#[test]
fn ill_posed_spans_are_rejected_with_their_location() {
    let mut g = Gen::new(32);
    for &dim in &DIMS {
        let a = g.unit(dim);
        let minus_a: Vec<f64> = a.iter().map(|x| -x).collect();
        // Degree 1, an antipodal pair as the only two control points.
        let e = SphereBSpline::new(&[&a, &minus_a], 1, None).unwrap_err();
        assert_ill_posed_span(&e, &format!("S^{} antipodal pair", dim - 1));
        // Degree 1, an antipodal pair in the middle of a longer curve.
        let b = cs::exp_at(
            &a,
            &g.tangent(&a).iter().map(|x| 0.5 * x).collect::<Vec<_>>(),
        );
        let c = cs::exp_at(
            &minus_a,
            &g.tangent(&minus_a)
                .iter()
                .map(|x| 0.5 * x)
                .collect::<Vec<_>>(),
        );
        let e = SphereBSpline::new(&[&b, &a, &minus_a, &c], 1, None).unwrap_err();
        assert_ill_posed_span(&e, &format!("S^{} antipodal pair inside", dim - 1));
        assert!(e.to_string().contains("span 2"), "S^{}: {e}", dim - 1);
        // Degree 2: a and -a blended in one span, with a third point.
        let e = SphereBSpline::new(&[&a, &b, &minus_a, &c], 2, None).unwrap_err();
        assert_ill_posed_span(&e, &format!("S^{} degree 2", dim - 1));
        // Barely well posed: 179.9 degrees apart is fine.
        let near = cs::exp_at(
            &a,
            &g.tangent(&a)
                .iter()
                .map(|x| x * 179.9f64.to_radians())
                .collect::<Vec<_>>(),
        );
        SphereBSpline::new(&[&a, &near], 1, None).unwrap();
    }
    // Three points around a great circle surround the origin of their plane.
    let tri: Vec<[f64; 3]> = (0..3)
        .map(|i| {
            let a = i as f64 * 2.0 * std::f64::consts::PI / 3.0;
            [a.cos(), a.sin(), 0.0]
        })
        .collect();
    assert_ill_posed_span(&SphereBSpline::new(&tri, 2, None).unwrap_err(), "triangle");
    // A regular tetrahedron surrounds the origin of R^3.
    let s = 1.0 / 3f64.sqrt();
    let tet = [[s, s, s], [s, -s, -s], [-s, s, -s], [-s, -s, s]];
    assert_ill_posed_span(
        &SphereBSpline::new(&tet, 3, None).unwrap_err(),
        "tetrahedron",
    );
    // Spread over a full circle, but every span of degree 2 within 160
    // degrees: well posed.
    let ring: Vec<[f64; 2]> = (0..10)
        .map(|i| {
            let a = i as f64 * 80f64.to_radians();
            [a.cos(), a.sin()]
        })
        .collect();
    SphereBSpline::new(&ring, 2, None).unwrap();
}

#[test]
fn bad_control_points_are_rejected() {
    let ok = [0.0, 0.6, 0.8];
    let cases: Vec<(Vec<Vec<f64>>, Error)> = vec![
        (
            vec![ok.to_vec(), vec![f64::NAN, 0.0, 1.0], ok.to_vec()],
            Error::NonFinitePoint { index: 1 },
        ),
        (
            vec![ok.to_vec(), ok.to_vec(), vec![0.0, f64::INFINITY, 1.0]],
            Error::NonFinitePoint { index: 2 },
        ),
        (
            vec![vec![0.0, 0.0, 0.0], ok.to_vec(), ok.to_vec()],
            Error::ZeroVector { index: 0 },
        ),
        (
            vec![ok.to_vec(), vec![1.0, 0.0], ok.to_vec()],
            Error::DimensionMismatch {
                index: 1,
                expected: 3,
                found: 2,
            },
        ),
        (
            vec![vec![1.0], vec![1.0], vec![1.0]],
            Error::DimensionTooSmall { found: 1 },
        ),
    ];
    for (pts, want) in cases {
        let e = SphereBSpline::new(&pts, 2, None).unwrap_err();
        assert_eq!(e.root(), &want, "{pts:?}");
        let e = SphereBSpline::bezier(&pts).unwrap_err();
        assert_eq!(e.root(), &want, "bezier {pts:?}");
    }
    // Non-unit input is normalised, not rejected.
    let curve = SphereBSpline::new(
        &[[0.0, 3.0, 4.0], [1e-200, 0.0, 0.0], [0.0, 0.0, 1e200]],
        2,
        None,
    )
    .unwrap();
    for (j, want) in [[0.0, 0.6, 0.8], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        .iter()
        .enumerate()
    {
        let p = curve.control_point(j);
        assert!(
            angle(p, want) <= 3e-16 && (norm(p) - 1.0).abs() <= 3e-16,
            "control point {j}: {p:?}"
        );
    }
}

#[test]
fn spans_nearly_antipodal_or_just_off_a_great_circle_are_curves() {
    // Spans whose points are well posed only by a small margin are curves
    // (they used to be refused with "distance 0"), evaluated as accurately
    // as their conditioning allows; the same spans with no margin at all
    // are still refused.
    let mut refc = support::reference::Reference::new();
    let mut g = Gen::new(96);
    for &dim in &[3usize, 4] {
        for gap in [1e-6, 1e-8] {
            // Degree 1 through a pair pi - gap apart, then a third point.
            let rot = g.rotation(dim);
            let at = |phi: f64| {
                let mut v = vec![0.0; dim];
                v[0] = phi.cos();
                v[1] = phi.sin();
                mat_vec(&rot, &v)
            };
            let pts = vec![at(0.0), at(std::f64::consts::PI - gap), at(2.0)];
            let knots = vec![0.0, 0.0, 0.5, 1.0, 1.0];
            let curve = match SphereBSpline::new(&pts, 1, Some(knots.clone())) {
                Ok(c) => c,
                Err(e) => panic!("gap {gap:e}, dim {dim}: {e}"),
            };
            let ctrl: Vec<Vec<f64>> = curve.control_points().map(|p| p.to_vec()).collect();
            for &t in &[0.1, 0.25, 0.4, 0.49] {
                let want = refc.curve_point(&ctrl, &knots, 1, 1, t);
                let e = angle(&curve.eval(t).unwrap(), &want);
                // The pair's plane is fixed only to about eps / gap.
                let tol = f64::EPSILON / gap;
                assert!(
                    e <= tol,
                    "gap {gap:e}, dim {dim}, t {t}: {e:e} rad (tol {tol:e})"
                );
            }
            // Exactly antipodal: refused, with the span named.
            let bad = vec![at(0.0), at(0.0).iter().map(|x| -x).collect(), at(2.0)];
            let e = SphereBSpline::new(&bad, 1, Some(knots.clone())).unwrap_err();
            assert_ill_posed_span(&e, "antipodal pair");
        }
    }
    for lift in [1e-10f64, 1e-8, 0.0] {
        // A quadratic Bezier span on three points at latitude `lift`,
        // around more than a half circle.
        let pts: Vec<Vec<f64>> = [0.0f64, 2.1, 4.2]
            .iter()
            .map(|&l| vec![lift.cos() * l.cos(), lift.cos() * l.sin(), lift.sin()])
            .collect();
        match SphereBSpline::new(&pts, 2, None) {
            Ok(curve) => {
                assert!(lift > 0.0, "points on a great circle made a curve");
                for &t in &[0.2, 0.5, 0.7] {
                    let s = curve.eval(t).unwrap();
                    let w: Vec<f64> = (0..3).map(|j| cs::bernstein(2, j, t)).collect();
                    let r = cs::gradient_norm(&pts, &w, &s);
                    assert!(
                        r <= 1e-15 + 8.0 * f64::EPSILON,
                        "lift {lift:e}, t {t}: residual {r:e}"
                    );
                    assert!(
                        s[2] > 0.0,
                        "lift {lift:e}, t {t}: left the hemisphere: {s:?}"
                    );
                }
            }
            Err(e) => {
                assert_eq!(lift, 0.0, "lift {lift:e}: {e}");
                assert_ill_posed_span(&e, "on a great circle");
            }
        }
    }
}

/// `from_unit_points` rebuilds a curve bit for bit from its own parts, also
/// for interpolated curves, whose solved control points are unit only to
/// rounding (normalising them again can move their last bits: the Python
/// package's pickling failed that way); it refuses points that are not unit.
#[test]
fn sphere_bspline_from_unit_points_rebuilds_exactly() {
    let mut g = Gen::new(0x5eed_u64);
    for case in 0..200 {
        let dim = DIMS[case % DIMS.len()];
        let pts = random_points(&mut g, dim, 6, 3);
        let c = match sphspline::interpolate(&pts, None, &Default::default()) {
            Ok(i) => i.curve,
            Err(_) => continue,
        };
        let cps: Vec<&[f64]> = c.control_points().collect();
        let again = SphereBSpline::from_unit_points(&cps, c.knots().clone()).unwrap();
        assert_eq!(again, c, "case {case}");
    }
    let h = 0.5f64.sqrt();
    let kv = KnotVector::clamped_uniform(3, 2).unwrap();
    let off = [
        [1.0, 0.0, 0.0],
        [h, h * (1.0 + 1e-14), 0.0],
        [0.0, 1.0, 0.0],
    ];
    let e = SphereBSpline::from_unit_points(&off, kv).unwrap_err();
    assert!(e.to_string().contains("control point 1"), "{e}");
}
