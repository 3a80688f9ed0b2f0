//! The velocity of curves on the sphere (`SphereBSpline::velocity`, the
//! implicit-function-theorem derivative `s' = H^(-1) sum_j N_j' l_s(p_j)`)
//! against an independent reference: central differences of positions
//! computed in 192-bit arithmetic (`support::reference`, step `1e-20`, so
//! truncation and rounding of the difference are both far below `f64`
//! rounding). No derivative formula of the crate enters the reference.
//!
//! The curves are generic: control points spread up to 90 degrees on `S^2`
//! and `S^3` (so the `theta cot theta` terms of `H` matter), uneven and
//! repeated knots, clamped and unclamped. At a knot the crate returns the
//! velocity from the right (from the left at the end of the domain); the
//! reference differentiates the polynomial piece of that side, and at knots
//! of multiplicity below the degree also the other side's piece, which must
//! agree (the velocity is continuous there).
//!
//! Tolerance: the error of an `f64` evaluation is bounded by
//! `C eps kappa^2 (drive + |s'|)` (see `curve_support::velocity_conditioning`),
//! with `C = 4`; on these curves that allows relative errors of at most
//! about `1.2e-14` (the largest seen is near `2e-15`).

use crate::curve_support;
use crate::support;

use curve_support as cs;
use sphspline::SphereBSpline;
use support::reference::Reference;
use support::{norm, Gen};

const EPS: f64 = f64::EPSILON;
const C: f64 = 4.0;

/// A generic curve of the tests (also those of the acceleration,
/// tests/numerics/derivatives.rs).
pub(crate) struct Case {
    pub(crate) label: String,
    pub(crate) points: Vec<Vec<f64>>,
    pub(crate) knots: Vec<f64>,
    pub(crate) degree: usize,
}

/// On `S^2` and `S^3`, degrees 2, 3 and 5, control points spread over 20,
/// 60 and 90 degrees, clamped and unclamped random knots.
pub(crate) fn cases(seed: u64) -> Vec<Case> {
    let mut g = Gen::new(seed);
    let mut out = Vec::new();
    for &dim in &[3usize, 4] {
        for &degree in &[2usize, 3, 5] {
            for &spread in &[20.0f64, 60.0, 90.0] {
                for kind in 0..2 {
                    let count = degree + 1 + g.int(1, 4);
                    let (_, points) = g.cap(dim, count, spread.to_radians());
                    let knots = if kind == 0 {
                        cs::random_clamped(&mut g, count, degree, 0.4, degree)
                    } else {
                        cs::random_unclamped(&mut g, count, degree)
                    };
                    out.push(Case {
                        label: format!(
                            "dim {dim}, degree {degree}, spread {spread} deg, {} knots {knots:?}",
                            if kind == 0 { "clamped" } else { "unclamped" }
                        ),
                        points,
                        knots,
                        degree,
                    });
                }
            }
        }
    }
    out
}

/// Knot multiplicity of `u`.
pub(crate) fn multiplicity(knots: &[f64], u: f64) -> usize {
    knots.iter().filter(|&&x| x == u).count()
}

struct Check {
    worst_rel: f64,
    worst_ratio: f64,
    /// Largest tolerance relative to `|s'|`.
    loosest: f64,
    count: usize,
}

impl Check {
    fn new() -> Self {
        Check {
            worst_rel: 0.0,
            worst_ratio: 0.0,
            loosest: 0.0,
            count: 0,
        }
    }

    /// Asserts the crate's velocity `v` at `t` against the reference from
    /// the piece of span `span`.
    #[allow(clippy::too_many_arguments)]
    fn see(
        &mut self,
        refc: &mut Reference,
        c: &Case,
        curve: &SphereBSpline,
        t: f64,
        span: usize,
        v: &[f64],
        what: &str,
    ) {
        let k = c.degree;
        let ctrl: Vec<Vec<f64>> = curve.control_points().map(|p| p.to_vec()).collect();
        let want = refc.velocity(&ctrl, &c.knots, k, span, t);
        let s = curve.eval(t).unwrap();
        let (kappa, drive) = cs::velocity_conditioning(&ctrl, &c.knots, k, t, &s);
        let err = norm(&cs::sub(v, &want));
        let tol = C * EPS * kappa * kappa * (drive + norm(&want));
        assert!(
            err <= tol,
            "{what} at t = {t} (span {span}), {}\n  crate     {v:?}\n  reference {want:?}\n  \
             error {err:e}, tolerance {tol:e} (kappa {kappa:.3}, drive {drive:.3e})",
            c.label
        );
        self.count += 1;
        self.worst_rel = self.worst_rel.max(err / norm(&want));
        self.worst_ratio = self.worst_ratio.max(err / tol);
        self.loosest = self.loosest.max(tol / norm(&want));
    }
}

#[test]
fn velocity_matches_192_bit_central_differences() {
    let mut refc = Reference::new();
    let mut g = Gen::new(71);
    let mut check = Check::new();
    for c in cases(70) {
        let curve = SphereBSpline::new(&c.points, c.degree, Some(c.knots.clone())).unwrap();
        let k = c.degree;
        let (lo, hi) = cs::domain(&c.knots, k);
        // Inside spans.
        for _ in 0..3 {
            let t = g.uniform(lo, hi);
            let span = cs::span_of(&c.knots, k, t);
            let v = curve.velocity(t).unwrap();
            check.see(&mut refc, &c, &curve, t, span, &v, "inside a span");
        }
        // At the knots: the crate's velocity is the right-hand one (the
        // left-hand one at the end); where the velocity is continuous
        // (multiplicity below the degree) it also equals the left piece's.
        let spans: Vec<usize> = (k..c.knots.len() - k - 1)
            .filter(|&s| c.knots[s] < c.knots[s + 1])
            .collect();
        for (i, &s) in spans.iter().enumerate() {
            let u = c.knots[s];
            let v = curve.velocity(u).unwrap();
            check.see(&mut refc, &c, &curve, u, s, &v, "at a knot, right piece");
            if i > 0 && multiplicity(&c.knots, u) < k {
                check.see(
                    &mut refc,
                    &c,
                    &curve,
                    u,
                    spans[i - 1],
                    &v,
                    "at a knot, left piece",
                );
            }
        }
        let last = *spans.last().unwrap();
        let v = curve.velocity(hi).unwrap();
        check.see(
            &mut refc,
            &c,
            &curve,
            hi,
            last,
            &v,
            "at the end, left piece",
        );
    }
    println!(
        "velocity: {} checks, max relative error {:.3e}, max error/tolerance {:.3}, \
         largest relative tolerance {:.3e}",
        check.count, check.worst_rel, check.worst_ratio, check.loosest
    );
}

#[test]
fn velocity_jumps_at_knots_of_full_multiplicity_and_the_right_side_is_returned() {
    // A knot of multiplicity k makes a corner: the two pieces' velocities
    // differ there by far more than the tolerance, and the crate returns the
    // right one (a check that the comparison above can tell sides apart).
    let mut refc = Reference::new();
    let mut g = Gen::new(72);
    let mut jumps = 0;
    for &dim in &[3usize, 4] {
        for &k in &[2usize, 3] {
            let (_, points) = g.cap(dim, 2 * k + 1, 60f64.to_radians());
            let mut knots = vec![0.0; k + 1];
            knots.extend(std::iter::repeat_n(0.5, k));
            knots.extend(std::iter::repeat_n(1.0, k + 1));
            let curve = SphereBSpline::new(&points, k, Some(knots.clone())).unwrap();
            let ctrl: Vec<Vec<f64>> = curve.control_points().map(|p| p.to_vec()).collect();
            let v = curve.velocity(0.5).unwrap();
            let right = refc.velocity(&ctrl, &knots, k, 2 * k, 0.5);
            let left = refc.velocity(&ctrl, &knots, k, k, 0.5);
            let scale = norm(&right);
            assert!(
                norm(&cs::sub(&v, &right)) <= 1e-12 * scale,
                "dim {dim}, k {k}: {v:?} vs right {right:?}"
            );
            let jump = norm(&cs::sub(&left, &right));
            assert!(
                jump > 1e-3 * scale,
                "test construction: no corner, {jump:e}"
            );
            jumps += 1;
        }
    }
    assert_eq!(jumps, 4);
}

#[test]
fn velocity_in_the_flat_limit_is_the_euclidean_derivative() {
    // Control points within 1e-5 rad of a point: the curve is, to second
    // order in the spread, the normalised Euclidean B-spline m / |m|,
    // m = sum_j N_j p_j, so its velocity is (I - s s^T) m' / |m| with
    // m' = sum_j N_j' p_j (closed form here), to a relative error of order
    // the spread squared.
    let mut g = Gen::new(73);
    for &dim in &[3usize, 4] {
        let (_, points) = g.cap(dim, 7, 1e-5);
        let knots = cs::random_clamped(&mut g, 7, 3, 0.0, 1);
        let curve = SphereBSpline::new(&points, 3, Some(knots.clone())).unwrap();
        let (lo, hi) = cs::domain(&knots, 3);
        for _ in 0..20 {
            let t = g.uniform(lo, hi);
            let (mut m, mut dm) = (vec![0.0; dim], vec![0.0; dim]);
            for (j, p) in points.iter().enumerate() {
                let (n, d) = (
                    cs::cox_de_boor(&knots, j, 3, 3, t),
                    cs::basis_derivative(&knots, j, 3, t),
                );
                m.iter_mut().zip(p).for_each(|(w, x)| *w += n * x);
                dm.iter_mut().zip(p).for_each(|(w, x)| *w += d * x);
            }
            let len = norm(&m);
            let s: Vec<f64> = m.iter().map(|x| x / len).collect();
            let along = support::dot(&dm, &s);
            let want: Vec<f64> = dm
                .iter()
                .zip(&s)
                .map(|(d, sk)| (d - along * sk) / len)
                .collect();
            let v = curve.velocity(t).unwrap();
            let err = norm(&cs::sub(&v, &want));
            assert!(
                err <= 1e-9 * norm(&want),
                "dim {dim}, t {t}: {v:?} vs {want:?}, error {err:e}"
            );
        }
    }
}
