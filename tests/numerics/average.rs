//! Integration tests for the spherical weighted average
//! (`sphspline::weighted_average` and friends).
//!
//! Every expected value is computed here, independently of the crate: closed
//! forms (slerp, the mean angle on a circle), the Euclidean mean in the flat
//! limit, the critical-point condition `sum_i w_i l_q(p_i) = 0` evaluated in
//! the test, and a 192-bit reference computed with `astro-float`.
//!
//! Tolerances that depend on the input scale with a bound on the problem's
//! condition number: at the average, the Hessian of
//! `f(q) = 1/2 sum w_i theta_i^2` is `sum_i w_i H_i`, where `H_i` has
//! eigenvalues 1 (along the geodesic to `p_i`) and `theta_i cot theta_i`
//! (across it), so its smallest eigenvalue is at least
//! `lambda = sum_i w_i min(1, theta_i cot theta_i)`. An error `e` in the
//! residual moves the answer by at most about `e / lambda`; `kappa = 1/lambda`.

use crate::support;

use std::f64::consts::{FRAC_PI_2, PI};

use sphspline::average::weighted_average_from;
use sphspline::average::weighted_average_general;
use sphspline::DEFAULT_TOLERANCE;
use sphspline::{weighted_average, Algorithm, Average, Error, Iteration};
use support::*;

const EPS: f64 = f64::EPSILON;
/// Dimensions of `R^(d+1)` exercised: `S^1`, `S^2`, `S^3`, `S^5`.
const DIMS: [usize; 4] = [2, 3, 4, 6];
/// Largest angle of a point from the centre of its cap, in degrees.
const SPREADS_DEG: [f64; 2] = [60.0, 90.0];

/// Error budget, in radians of residual, of one computed average: the
/// stopping tolerance plus the rounding in evaluating the residual and in
/// normalising the input (a few ulps of each term). Two computed averages of
/// the same problem differ by at most twice this, times `kappa`.
const RESIDUAL_BUDGET: f64 = DEFAULT_TOLERANCE + 4.0 * EPS;

/// One random problem.
struct Case {
    dim: usize,
    spread_deg: f64,
    centre: Vec<f64>,
    points: Vec<Vec<f64>>,
    weights: Vec<f64>,
}

impl Case {
    fn label(&self, i: usize) -> String {
        format!(
            "case {i}: dim {} spread {} deg, {} points\n  points {:?}\n  weights {:?}",
            self.dim,
            self.spread_deg,
            self.points.len(),
            self.points,
            self.weights
        )
    }
}

/// `per` cases for each dimension and spread, 2..=12 points each.
fn cases(seed: u64, per: usize) -> Vec<Case> {
    let mut g = Gen::new(seed);
    let mut out = Vec::new();
    for &dim in &DIMS {
        for &spread_deg in &SPREADS_DEG {
            for _ in 0..per {
                let n = g.int(2, 12);
                let (centre, points) = g.cap(dim, n, spread_deg.to_radians());
                let weights = g.weights(n);
                out.push(Case {
                    dim,
                    spread_deg,
                    centre,
                    points,
                    weights,
                });
            }
        }
    }
    out
}

fn a2() -> Iteration {
    Iteration::default()
}

fn a1() -> Iteration {
    Iteration::with_algorithm(Algorithm::A1)
}

#[track_caller]
fn avg(points: &[Vec<f64>], weights: &[f64], params: &Iteration) -> Average {
    match weighted_average(points, weights, params) {
        Ok(a) => a,
        Err(e) => panic!("average failed: {e}\n  points {points:?}\n  weights {weights:?}"),
    }
}

/// `sum_i w_i l_q(p_i)` with normalised weights and points, written out from
/// the definition `l_q(p) = theta / sin(theta) (p - (p.q) q)`,
/// `theta = atan2(|p - (p.q) q|, p.q)`.
fn log_sum(points: &[Vec<f64>], weights: &[f64], q: &[f64]) -> Vec<f64> {
    let total: f64 = weights.iter().sum();
    let mut g = vec![0.0; q.len()];
    for (p, &w) in points.iter().zip(weights) {
        if w == 0.0 {
            continue;
        }
        let p = unit(p);
        let c = dot(&p, q);
        let r: Vec<f64> = p.iter().zip(q).map(|(pk, qk)| pk - c * qk).collect();
        let s = norm(&r);
        if s == 0.0 {
            continue;
        }
        let f = s.atan2(c) / s;
        for (gk, rk) in g.iter_mut().zip(&r) {
            *gk += w / total * f * rk;
        }
    }
    g
}

/// `kappa = 1 / sum_i w_i min(1, theta_i cot theta_i)` at `q` (see the module
/// notes); infinite when the bound is not positive.
fn kappa(points: &[Vec<f64>], weights: &[f64], q: &[f64]) -> f64 {
    let total: f64 = weights.iter().sum();
    let mut lambda = 0.0;
    for (p, &w) in points.iter().zip(weights) {
        let theta = angle(p, q);
        let tc = if theta == 0.0 {
            1.0
        } else {
            theta / theta.tan()
        };
        lambda += w / total * tc.min(1.0);
    }
    if lambda > 0.0 {
        1.0 / lambda
    } else {
        f64::INFINITY
    }
}

/// Tolerance for two computed averages of the same problem (see
/// [`RESIDUAL_BUDGET`]).
fn pair_tol(kappa: f64) -> f64 {
    2.0 * RESIDUAL_BUDGET * kappa.max(1.0)
}

/// Largest error seen, with the case that produced it.
#[derive(Default)]
struct Worst {
    err: f64,
    ratio: f64,
    kappa: f64,
}

impl Worst {
    fn see(&mut self, err: f64, tol: f64, kappa: f64) {
        if err > self.err {
            self.err = err;
            self.kappa = kappa;
        }
        self.ratio = self.ratio.max(err / tol);
    }
}

fn report(what: &str, worst: &[(String, Worst)]) {
    for (k, w) in worst {
        println!(
            "{what} [{k}]: max error {:.3e} (kappa there {:.2}), max error/tolerance {:.3}",
            w.err, w.kappa, w.ratio
        );
    }
}

fn by_dim() -> Vec<(String, Worst)> {
    DIMS.iter()
        .map(|d| (format!("dim {d}"), Worst::default()))
        .collect()
}

fn slot(worst: &mut [(String, Worst)], dim: usize) -> &mut Worst {
    let i = DIMS.iter().position(|&d| d == dim).unwrap();
    &mut worst[i].1
}

// ---------------------------------------------------------------------------
// Closed forms and invariances over random inputs
// ---------------------------------------------------------------------------

#[test]
fn two_point_average_is_slerp() {
    let mut g = Gen::new(11);
    let mut worst = by_dim();
    for &dim in &DIMS {
        for &spread in &SPREADS_DEG {
            for i in 0..100 {
                let (_, pts) = g.cap(dim, 2, spread.to_radians());
                let (a, b) = (unit(&pts[0]), unit(&pts[1]));
                let t = g.uniform(0.0, 1.0);
                let theta = angle(&a, &b);
                let s = theta.sin();
                let (wa, wb) = (((1.0 - t) * theta).sin() / s, (t * theta).sin() / s);
                let expected: Vec<f64> = a.iter().zip(&b).map(|(x, y)| wa * x + wb * y).collect();
                for params in [a2(), a1()] {
                    let got = avg(&pts, &[1.0 - t, t], &params);
                    let k = kappa(&pts, &[1.0 - t, t], &expected);
                    // The closed form itself loses about eps * pi / sin(theta)
                    // in each coefficient.
                    let tol = RESIDUAL_BUDGET * k.max(1.0) + 4.0 * EPS * (1.0 + PI / s);
                    let ctx = format!(
                        "slerp case {i}: dim {dim} spread {spread}, t = {t}, theta = {theta}, {:?}\n  a {a:?}\n  b {b:?}",
                        params.algorithm
                    );
                    let err = assert_same_direction(&got.point, &expected, tol, &ctx);
                    slot(&mut worst, dim).see(err, tol, k);
                }
            }
        }
    }
    report("two points vs slerp", &worst);
}

/// On a great circle the spherical average is the point at the weighted mean
/// angle, as long as all points lie within an open half circle (then every
/// point is within pi of the mean, and f is the flat quadratic in the angle).
#[test]
fn great_circle_average_is_mean_angle() {
    let mut g = Gen::new(12);
    let mut worst = by_dim();
    for &dim in &DIMS {
        for i in 0..100 {
            let rot = g.rotation(dim);
            let n = g.int(2, 12);
            let half_width = g.uniform(0.1, 0.49 * PI);
            let base = g.uniform(-PI, PI);
            let phis: Vec<f64> = (0..n)
                .map(|_| base + g.uniform(-half_width, half_width))
                .collect();
            let weights = g.weights(n);
            let total: f64 = weights.iter().sum();
            let mean: f64 = phis.iter().zip(&weights).map(|(p, w)| p * w).sum::<f64>() / total;
            let on_circle = |phi: f64| {
                let mut v = vec![0.0; dim];
                v[0] = phi.cos();
                v[1] = phi.sin();
                mat_vec(&rot, &v)
            };
            let pts: Vec<Vec<f64>> = phis.iter().map(|&p| on_circle(p)).collect();
            let expected = on_circle(mean);
            let got = avg(&pts, &weights, &a2());
            // Along the circle the Hessian is exactly 1.
            let tol = RESIDUAL_BUDGET + 8.0 * EPS;
            let ctx = format!("circle case {i}: dim {dim}, angles {phis:?}, weights {weights:?}");
            let err = assert_same_direction(&got.point, &expected, tol, &ctx);
            slot(&mut worst, dim).see(err, tol, 1.0);
        }
    }
    report("great circle vs mean angle", &worst);
}

#[test]
fn rotation_invariance() {
    let mut g = Gen::new(13);
    let mut worst = by_dim();
    for (i, c) in cases(21, 100).iter().enumerate() {
        let rot = g.rotation(c.dim);
        let rotated: Vec<Vec<f64>> = c.points.iter().map(|p| mat_vec(&rot, p)).collect();
        for params in [a2(), a1()] {
            let q = avg(&c.points, &c.weights, &params).point;
            let rq = avg(&rotated, &c.weights, &params).point;
            let expected = mat_vec(&rot, &q);
            let k = kappa(&c.points, &c.weights, &q);
            let tol = pair_tol(k);
            let ctx = format!(
                "rotation, {:?}, {}\n  rotation {rot:?}",
                params.algorithm,
                c.label(i)
            );
            let err = assert_same_direction(&rq, &expected, tol, &ctx);
            slot(&mut worst, c.dim).see(err, tol, k);
        }
    }
    report("rotation invariance", &worst);
}

#[test]
fn permutation_invariance() {
    let mut g = Gen::new(14);
    let mut worst = by_dim();
    for (i, c) in cases(22, 100).iter().enumerate() {
        let perm = g.permutation(c.points.len());
        let pts: Vec<Vec<f64>> = perm.iter().map(|&j| c.points[j].clone()).collect();
        let ws: Vec<f64> = perm.iter().map(|&j| c.weights[j]).collect();
        for params in [a2(), a1()] {
            let q = avg(&c.points, &c.weights, &params).point;
            let pq = avg(&pts, &ws, &params).point;
            let k = kappa(&c.points, &c.weights, &q);
            let tol = pair_tol(k);
            let ctx = format!(
                "permutation {perm:?}, {:?}, {}",
                params.algorithm,
                c.label(i)
            );
            let err = assert_same_direction(&pq, &q, tol, &ctx);
            slot(&mut worst, c.dim).see(err, tol, k);
        }
    }
    report("permutation invariance", &worst);
}

/// In tangent coordinates `v_i` at the average `q` (so `sum w_i v_i = 0`),
/// `sum w_i p_i = (sum w_i cos|v_i|) q + sum w_i sinc|v_i| v_i`, and the
/// tangential part is `-sum w_i (1 - sinc|v_i|) v_i`, of length at most
/// `h (1 - sinc h) <= h^3 / 6` with `h = max |v_i|`. So the normalised
/// Euclidean mean is within `atan(h^3 / (6 cos h))` of the spherical
/// average: they agree to second order (in fact to third).
#[test]
fn flat_limit_matches_euclidean_mean() {
    let mut g = Gen::new(15);
    let mut worst_ratio = vec![0.0f64; 3];
    for &dim in &DIMS {
        for (si, &spread) in [1e-4, 1e-3, 1e-2].iter().enumerate() {
            for i in 0..50 {
                let n = g.int(2, 12);
                let (_, pts) = g.cap(dim, n, spread);
                let w = g.weights(n);
                let total: f64 = w.iter().sum();
                let mut mean = vec![0.0; dim];
                for (p, &wi) in pts.iter().zip(&w) {
                    let p = unit(p);
                    mean.iter_mut()
                        .zip(&p)
                        .for_each(|(m, pk)| *m += wi / total * pk);
                }
                for params in [a2(), a1()] {
                    let q = avg(&pts, &w, &params).point;
                    let h = pts.iter().map(|p| angle(p, &q)).fold(0.0, f64::max);
                    let diff = angle(&q, &mean);
                    let third = (h * h * h / (6.0 * h.cos())).atan();
                    let ctx = format!(
                        "flat case {i}: dim {dim}, spread {spread}, {:?}: h = {h:e}, |q - mean| = {diff:e}\n  points {pts:?}\n  weights {w:?}",
                        params.algorithm
                    );
                    assert!(
                        diff <= third * (1.0 + 1e-6) + 4.0 * EPS,
                        "{ctx}\n  third-order bound {third:e}"
                    );
                    assert!(
                        diff <= 0.01 * h * h + 4.0 * EPS,
                        "{ctx}\n  second-order bound {:e}",
                        0.01 * h * h
                    );
                    assert!(
                        diff <= 1e-3 * h,
                        "{ctx}\n  not clearly below first order {:e}",
                        1e-3 * h
                    );
                    worst_ratio[si] = worst_ratio[si].max(diff / (h * h));
                }
            }
        }
    }
    println!("flat limit: max |q - mean| / h^2 at h ~ 1e-4, 1e-3, 1e-2: {worst_ratio:?}");
}

#[test]
fn a1_and_a2_agree() {
    let mut worst = by_dim();
    for (i, c) in cases(23, 100).iter().enumerate() {
        let q2 = avg(&c.points, &c.weights, &a2());
        let q1 = avg(&c.points, &c.weights, &a1());
        let k = kappa(&c.points, &c.weights, &q2.point);
        let tol = pair_tol(k).min(1e-13);
        let ctx = format!(
            "A1 vs A2 ({} vs {} iterations), kappa {k}, {}",
            q1.iterations,
            q2.iterations,
            c.label(i)
        );
        let err = assert_same_direction(&q1.point, &q2.point, tol, &ctx);
        slot(&mut worst, c.dim).see(err, tol, k);
    }
    report("A1 vs A2", &worst);
}

#[test]
fn answer_satisfies_critical_point_condition() {
    let mut worst = by_dim();
    for (i, c) in cases(24, 100).iter().enumerate() {
        for params in [a2(), a1()] {
            let out = avg(&c.points, &c.weights, &params);
            let q = &out.point;
            assert_approx(norm(q), 1.0, 4.0 * EPS, "the average is a unit vector");
            let g = log_sum(&c.points, &c.weights, q);
            let res = norm(&g);
            // The crate stops at |g| <= DEFAULT_TOLERANCE in its own
            // arithmetic; evaluating g again here differs by rounding.
            let tol = RESIDUAL_BUDGET;
            let ctx = format!(
                "|sum w_i l_q(p_i)|, {:?}, {}\n  q {q:?}",
                params.algorithm,
                c.label(i)
            );
            assert_approx(res, 0.0, tol, &ctx);
            assert_approx(
                out.residual,
                res,
                8.0 * EPS,
                &format!("reported residual vs recomputed, {ctx}"),
            );
            slot(&mut worst, c.dim).see(res, tol, 1.0);
        }
    }
    report("critical-point residual", &worst);
}

#[test]
fn fast_paths_match_general_code() {
    let mut worst = by_dim();
    for (i, c) in cases(25, 100).iter().enumerate() {
        if c.dim > 4 {
            continue;
        }
        for params in [a2(), a1()] {
            let fast = avg(&c.points, &c.weights, &params);
            let general = weighted_average_general(&c.points, &c.weights, &params).unwrap();
            let ctx = format!("fast vs general, {:?}, {}", params.algorithm, c.label(i));
            let err = assert_same_direction(&fast.point, &general.point, 1e-15, &ctx);
            assert_approx(fast.residual, general.residual, 1e-15, &ctx);
            slot(&mut worst, c.dim).see(err, 1e-15, 1.0);
        }
    }
    worst.truncate(3); // dims 2, 3, 4 only: there is no fast path for S^5
    report("fast path vs general", &worst);
}

#[test]
fn weights_are_normalised() {
    let mut worst = by_dim();
    for (i, c) in cases(26, 50).iter().enumerate() {
        for params in [a2(), a1()] {
            let q = avg(&c.points, &c.weights, &params).point;
            let k = kappa(&c.points, &c.weights, &q);
            let tol = pair_tol(k);
            for scale in [1e6, 1e-6, 3.0] {
                let ws: Vec<f64> = c.weights.iter().map(|w| w * scale).collect();
                let qs = avg(&c.points, &ws, &params).point;
                let ctx = format!("weights x {scale}, {:?}, {}", params.algorithm, c.label(i));
                let err = assert_same_direction(&qs, &q, tol, &ctx);
                slot(&mut worst, c.dim).see(err, tol, k);
            }
            // Scaling by a power of two is exact, so normalising must give
            // bit-for-bit the same weights and the same answer.
            let ws: Vec<f64> = c.weights.iter().map(|w| w * 2f64.powi(40)).collect();
            let qs = avg(&c.points, &ws, &params).point;
            assert_eq!(
                qs,
                q,
                "weights x 2^40, {:?}, {}",
                params.algorithm,
                c.label(i)
            );
        }
    }
    report("weights scaled", &worst);
}

#[test]
fn points_are_normalised() {
    let mut g = Gen::new(16);
    let mut worst = by_dim();
    for (i, c) in cases(27, 50).iter().enumerate() {
        for params in [a2(), a1()] {
            let q = avg(&c.points, &c.weights, &params).point;
            let k = kappa(&c.points, &c.weights, &q);
            let tol = pair_tol(k);
            let j = g.int(0, c.points.len() - 1);
            for scale in [
                g.uniform(1e-3, 1e3),
                1e300,
                1e-300,
                1e150,
                2f64.powi(900),
                2f64.powi(-900),
            ] {
                let mut pts = c.points.clone();
                pts[j].iter_mut().for_each(|x| *x *= scale);
                let qs = avg(&pts, &c.weights, &params).point;
                let ctx = format!(
                    "point {j} x {scale}, {:?}, {}",
                    params.algorithm,
                    c.label(i)
                );
                let err = assert_same_direction(&qs, &q, tol, &ctx);
                slot(&mut worst, c.dim).see(err, tol, k);
            }
            // All points scaled by powers of two (staying far from overflow and
            // underflow): every operation of a normalisation scales exactly, so
            // the same bits must come out.
            let pts: Vec<Vec<f64>> = c
                .points
                .iter()
                .enumerate()
                .map(|(m, p)| {
                    p.iter()
                        .map(|x| x * 2f64.powi(if m % 2 == 0 { 20 } else { -20 }))
                        .collect()
                })
                .collect();
            let qs = avg(&pts, &c.weights, &params).point;
            assert_eq!(
                qs,
                q,
                "points x 2^(+-20), {:?}, {}",
                params.algorithm,
                c.label(i)
            );
        }
    }
    report("points scaled", &worst);
}

#[test]
fn initial_guess_converges_to_same_answer() {
    let mut g = Gen::new(17);
    let mut worst = by_dim();
    for (i, c) in cases(28, 50).iter().enumerate() {
        for alg in [Algorithm::A2, Algorithm::A1] {
            let q = avg(&c.points, &c.weights, &Iteration::with_algorithm(alg)).point;
            let k = kappa(&c.points, &c.weights, &q);
            let tol = pair_tol(k);
            // The cap's centre (within 90 degrees of every point), a random
            // input point, a random point of the cap and a random point of
            // the open hemisphere centred on the cap's centre, not normalised.
            let extra = g.near(&c.centre, c.spread_deg.to_radians());
            let far = g.near(&c.centre, FRAC_PI_2);
            let j = g.int(0, c.points.len() - 1);
            let starts = [c.centre.clone(), c.points[j].clone(), extra, far];
            for (si, s) in starts.iter().enumerate() {
                let init: Vec<f64> = s.iter().map(|x| 2.5 * x).collect();
                let params = Iteration::with_algorithm(alg);
                let qs = weighted_average_from(&c.points, &c.weights, &init, &params)
                    .expect("an average")
                    .point;
                let ctx = format!("initial guess {si} {init:?}, {alg:?}, {}", c.label(i));
                let err = assert_same_direction(&qs, &q, tol, &ctx);
                slot(&mut worst, c.dim).see(err, tol, k);
            }
            // Starting at the answer: nothing left to do.
            let params = Iteration::with_algorithm(alg);
            let at = weighted_average_from(&c.points, &c.weights, &q, &params).expect("an average");
            assert!(
                at.iterations <= 1,
                "{} iterations from the answer, {}",
                at.iterations,
                c.label(i)
            );
            assert_same_direction(&at.point, &q, tol, &c.label(i));
        }
    }
    report("explicit initial guess", &worst);
}

// ---------------------------------------------------------------------------
// High-precision reference
// ---------------------------------------------------------------------------

use support::reference;

#[test]
fn matches_high_precision_reference() {
    let mut refc = reference::Reference::new();
    let mut worst = by_dim();
    let mut ref_iters = 0;
    let cs = cases(30, 30);
    for (i, c) in cs.iter().enumerate() {
        let (r, it) = refc.average(&c.points, &c.weights);
        ref_iters = ref_iters.max(it);
        let got = avg(&c.points, &c.weights, &a2());
        let k = kappa(&c.points, &c.weights, &r);
        let tol = 1e-15;
        let ctx = format!(
            "A2 vs 192-bit reference (kappa {k:.3}, {} iterations, residual {:e}), {}\n  reference {r:?}",
            got.iterations,
            got.residual,
            c.label(i)
        );
        let err = assert_same_direction(&got.point, &r, tol, &ctx);
        slot(&mut worst, c.dim).see(err, tol, k);
    }
    println!(
        "reference: {} cases, at most {ref_iters} high-precision iterations",
        cs.len()
    );
    report("A2 vs 192-bit reference", &worst);
}

// ---------------------------------------------------------------------------
// Ill-posed problems
// ---------------------------------------------------------------------------

#[track_caller]
fn assert_ill_posed(points: &[Vec<f64>], weights: &[f64], ctx: &str) {
    for params in [a2(), a1()] {
        match weighted_average(points, weights, &params) {
            Err(Error::IllPosed { margin }) => {
                assert!(
                    (0.0..=1e-12).contains(&margin),
                    "{ctx}: margin {margin:e} should be ~0"
                );
            }
            other => panic!(
                "{ctx} ({:?}): expected IllPosed, got {other:?}",
                params.algorithm
            ),
        }
    }
}

#[test]
fn antipodal_pair_is_ill_posed() {
    let mut g = Gen::new(40);
    for &dim in &DIMS {
        for _ in 0..20 {
            let p = g.unit(dim);
            let minus: Vec<f64> = p.iter().map(|x| -x).collect();
            let ctx = format!("antipodal pair {p:?}");
            assert_ill_posed(&[p.clone(), minus.clone()], &[1.0, 1.0], &ctx);
            assert_ill_posed(&[p.clone(), minus.clone()], &[0.3, 0.7], &ctx);
            // Scaled copies of the pair.
            let p3: Vec<f64> = p.iter().map(|x| 3.0 * x).collect();
            assert_ill_posed(&[p3, minus], &[2.0, 2.0], &ctx);
        }
    }
}

#[test]
fn octahedron_and_tetrahedron_are_ill_posed() {
    let oct: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            let mut v = vec![0.0; 3];
            v[i / 2] = if i % 2 == 0 { 1.0 } else { -1.0 };
            v
        })
        .collect();
    let s = 1.0 / 3f64.sqrt();
    let tet = vec![
        vec![s, s, s],
        vec![s, -s, -s],
        vec![-s, s, -s],
        vec![-s, -s, s],
    ];
    assert_ill_posed(&oct, &[1.0; 6], "octahedron");
    assert_ill_posed(&tet, &[1.0; 4], "tetrahedron");
    // Any positive weights and any rotation: the hull still holds the origin.
    let mut g = Gen::new(41);
    for _ in 0..20 {
        let rot = g.rotation(3);
        let o: Vec<Vec<f64>> = oct.iter().map(|p| mat_vec(&rot, p)).collect();
        let t: Vec<Vec<f64>> = tet.iter().map(|p| mat_vec(&rot, p)).collect();
        assert_ill_posed(&o, &g.weights(6), "rotated octahedron");
        assert_ill_posed(&t, &g.weights(4), "rotated tetrahedron");
    }
    // Cross-polytopes in the other dimensions.
    for &dim in &DIMS {
        let cross: Vec<Vec<f64>> = (0..2 * dim)
            .map(|i| {
                let mut v = vec![0.0; dim];
                v[i / 2] = if i % 2 == 0 { 1.0 } else { -1.0 };
                v
            })
            .collect();
        assert_ill_posed(
            &cross,
            &g.weights(2 * dim),
            &format!("cross-polytope in R^{dim}"),
        );
    }
}

/// Random point sets whose convex hull contains the origin, with a
/// certificate computed here: a rotated, perturbed simplex `e_1..e_n`,
/// `-(1,..,1)/sqrt(n)` whose barycentric coordinates of the origin are all
/// positive, plus extra random points anywhere.
#[test]
fn random_surrounding_sets_are_ill_posed() {
    let mut g = Gen::new(42);
    for &dim in &DIMS {
        for i in 0..25 {
            let rot = g.rotation(dim);
            let mut pts: Vec<Vec<f64>> = (0..=dim)
                .map(|k| {
                    let v: Vec<f64> = if k < dim {
                        (0..dim).map(|j| if j == k { 1.0 } else { 0.0 }).collect()
                    } else {
                        vec![-1.0 / (dim as f64).sqrt(); dim]
                    };
                    let jitter = g.gaussian(dim);
                    let v: Vec<f64> = v.iter().zip(&jitter).map(|(x, e)| x + 0.05 * e).collect();
                    mat_vec(&rot, &unit(&v))
                })
                .collect();
            // Certificate: sum_k lambda_k p_k = 0 with lambda_dim = 1 and
            // all lambda_k > 0.
            let a: Vec<Vec<f64>> = (0..dim)
                .map(|r| (0..dim).map(|k| pts[k][r]).collect())
                .collect();
            let b: Vec<f64> = (0..dim).map(|r| -pts[dim][r]).collect();
            let lambda = solve(&a, &b).expect("simplex is not degenerate");
            assert!(
                lambda.iter().all(|&l| l > 1e-3),
                "test construction: origin not strictly inside the simplex, lambda {lambda:?}"
            );
            for _ in 0..g.int(0, 5) {
                pts.push(g.unit(dim));
            }
            let perm = g.permutation(pts.len());
            let pts: Vec<Vec<f64>> = perm.iter().map(|&j| pts[j].clone()).collect();
            let w = g.weights(pts.len());
            assert_ill_posed(
                &pts,
                &w,
                &format!("surrounding set {i} in R^{dim}: {pts:?}"),
            );
        }
    }
}

/// The points of `points` with `m . p_i <= 0`, `m = sum w_i p_i`: where the
/// quick well-posedness test (hemisphere centred on the mean) fails.
fn mean_test_failures(points: &[Vec<f64>], weights: &[f64]) -> usize {
    let dim = points[0].len();
    let mut m = vec![0.0; dim];
    for (p, &w) in points.iter().zip(weights) {
        let p = unit(p);
        m.iter_mut().zip(&p).for_each(|(mk, pk)| *mk += w * pk);
    }
    points.iter().filter(|p| dot(p, &m) <= 0.0).count()
}

#[test]
fn well_posed_although_mean_test_fails() {
    // Three points near angle 0 and one at angle 2 on a great circle: the
    // mean points at about 0.39 rad, more than pi/2 away from the last point,
    // yet all four lie within an arc of length 2 < pi. The average is at the
    // mean angle (0 + 0.05 + 0.1 + 2) / 4 = 0.5375.
    let mut g = Gen::new(43);
    let phis = [0.0, 0.05, 0.1, 2.0];
    let mean = phis.iter().sum::<f64>() / 4.0;
    for &dim in &DIMS {
        for i in 0..10 {
            let rot = if i == 0 {
                (0..dim)
                    .map(|r| (0..dim).map(|c| if r == c { 1.0 } else { 0.0 }).collect())
                    .collect()
            } else {
                g.rotation(dim)
            };
            let on_circle = |phi: f64| {
                let mut v = vec![0.0; dim];
                v[0] = phi.cos();
                v[1] = phi.sin();
                mat_vec(&rot, &v)
            };
            let pts: Vec<Vec<f64>> = phis.iter().map(|&p| on_circle(p)).collect();
            let w = [1.0; 4];
            assert!(
                mean_test_failures(&pts, &w) > 0,
                "test construction: the quick test should fail"
            );
            for params in [a2(), a1()] {
                let q = avg(&pts, &w, &params).point;
                let ctx = format!("dim {dim}, rotation {i}, {:?}", params.algorithm);
                assert_same_direction(&q, &on_circle(mean), RESIDUAL_BUDGET + 8.0 * EPS, &ctx);
            }
        }
    }
    // Random sets in a cap of radius 85 degrees, weighted so that the
    // Euclidean mean sits near one edge: keep those where the quick test
    // fails, and check the critical-point condition and, for A2, the
    // 192-bit reference.
    let mut refc = reference::Reference::new();
    let mut worst_ref: f64 = 0.0;
    let mut found = 0;
    for (di, &dim) in DIMS.iter().enumerate() {
        let mut tries = 0;
        while tries < 4000 && found < 5 * (di + 1) {
            tries += 1;
            let n = g.int(3, 8);
            let (_, pts) = g.cap(dim, n, 85f64.to_radians());
            let mut w = vec![1.0; n];
            w[0] = 50.0;
            if mean_test_failures(&pts, &w) == 0 {
                continue;
            }
            found += 1;
            let (r, _) = refc.average(&pts, &w);
            for params in [a2(), a1()] {
                let q = avg(&pts, &w, &params).point;
                let ctx = format!("quick test fails, {:?}, {pts:?} {w:?}", params.algorithm);
                let res = norm(&log_sum(&pts, &w, &q));
                assert_approx(res, 0.0, RESIDUAL_BUDGET, &ctx);
                if params.algorithm == Algorithm::A2 {
                    let err = assert_same_direction(
                        &q,
                        &r,
                        1e-15,
                        &format!("vs 192-bit reference, {ctx}"),
                    );
                    worst_ref = worst_ref.max(err);
                }
            }
        }
    }
    assert!(
        found >= 5 * DIMS.len(),
        "test construction: only {found} sets where the quick test fails"
    );
    println!("quick test fails: {found} random sets, A2 max error vs reference {worst_ref:.3e}");
}

#[test]
fn zero_weight_points_are_ignored() {
    // A zero-weight antipode does not make the problem ill posed, and does
    // not change the answer.
    for (i, c) in cases(44, 10).iter().enumerate() {
        let mut pts = c.points.clone();
        let mut w = c.weights.clone();
        pts.push(c.points[0].iter().map(|x| -x).collect());
        w.push(0.0);
        for params in [a2(), a1()] {
            let q = avg(&c.points, &c.weights, &params).point;
            let qz = avg(&pts, &w, &params).point;
            assert_same_direction(
                &qz,
                &q,
                1e-15,
                &format!("zero-weight antipode, {}", c.label(i)),
            );
        }
    }
    // An antipodal pair with weights (1, 0) averages to the first point.
    let p = vec![0.6, -0.8, 0.0];
    let q = avg(&[p.clone(), vec![-0.6, 0.8, 0.0]], &[1.0, 0.0], &a2()).point;
    assert_same_direction(&q, &p, 4.0 * EPS, "antipodal pair with weights (1, 0)");
    // Octahedron with weight only on +x, +y, +z: the answer is (1,1,1)/sqrt 3.
    let oct: Vec<Vec<f64>> = (0..6)
        .map(|i| {
            let mut v = vec![0.0; 3];
            v[i / 2] = if i % 2 == 0 { 1.0 } else { -1.0 };
            v
        })
        .collect();
    let w = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0];
    let s = 1.0 / 3f64.sqrt();
    for params in [a2(), a1()] {
        let q = avg(&oct, &w, &params).point;
        assert_same_direction(&q, &[s, s, s], 4.0 * EPS, "octahedron, three zero weights");
    }
}

// ---------------------------------------------------------------------------
// Bad input: one test per error kind
// ---------------------------------------------------------------------------

fn tri() -> Vec<Vec<f64>> {
    vec![
        vec![1.0, 0.0, 0.0],
        vec![0.0, 1.0, 0.0],
        vec![0.0, 0.0, 1.0],
    ]
}

#[track_caller]
fn err(points: &[Vec<f64>], weights: &[f64], params: &Iteration) -> Error {
    let e = weighted_average(points, weights, params).expect_err("expected an error");
    let e2 = weighted_average_general(points, weights, params)
        .expect_err("expected an error (general path)");
    assert_eq!(e, e2, "fast and general paths report the same error");
    e
}

#[test]
fn error_empty() {
    let none: Vec<Vec<f64>> = vec![];
    assert_eq!(err(&none, &[], &a2()), Error::Empty);
}

#[test]
fn error_length_mismatch() {
    assert_eq!(
        err(&tri(), &[1.0, 1.0], &a2()),
        Error::LengthMismatch {
            points: 3,
            weights: 2
        }
    );
    assert_eq!(
        err(&tri(), &[1.0, 1.0, 1.0, 1.0], &a2()),
        Error::LengthMismatch {
            points: 3,
            weights: 4
        }
    );
}

#[test]
fn error_dimension_mismatch() {
    let mut pts = tri();
    pts[2] = vec![0.0, 1.0];
    assert_eq!(
        err(&pts, &[1.0; 3], &a2()),
        Error::DimensionMismatch {
            index: 2,
            expected: 3,
            found: 2
        }
    );
    pts[2] = vec![0.0, 1.0, 0.0, 0.0];
    assert_eq!(
        err(&pts, &[1.0; 3], &a2()),
        Error::DimensionMismatch {
            index: 2,
            expected: 3,
            found: 4
        }
    );
}

#[test]
fn error_dimension_too_small() {
    assert_eq!(
        err(&[vec![1.0], vec![2.0]], &[1.0, 1.0], &a2()),
        Error::DimensionTooSmall { found: 1 }
    );
    assert_eq!(
        err(&[vec![]], &[1.0], &a2()),
        Error::DimensionTooSmall { found: 0 }
    );
}

#[test]
fn error_non_finite_point() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut pts = tri();
        pts[1][2] = bad;
        assert_eq!(
            err(&pts, &[1.0; 3], &a2()),
            Error::NonFinitePoint { index: 1 },
            "{bad}"
        );
        let mut pts = tri();
        pts[2][0] = bad;
        assert_eq!(
            err(&pts, &[1.0; 3], &a1()),
            Error::NonFinitePoint { index: 2 },
            "{bad}"
        );
    }
}

#[test]
fn error_zero_vector() {
    let mut pts = tri();
    pts[1] = vec![0.0; 3];
    assert_eq!(err(&pts, &[1.0; 3], &a2()), Error::ZeroVector { index: 1 });
    // A zero vector is an error even with weight zero.
    assert_eq!(
        err(&pts, &[1.0, 0.0, 1.0], &a2()),
        Error::ZeroVector { index: 1 }
    );
    let mut pts = tri();
    pts[0] = vec![-0.0, 0.0, -0.0];
    assert_eq!(err(&pts, &[1.0; 3], &a2()), Error::ZeroVector { index: 0 });
}

#[test]
fn error_non_finite_weight() {
    assert_eq!(
        err(&tri(), &[1.0, f64::NAN, 1.0], &a2()),
        Error::NonFiniteWeight { index: 1 }
    );
    assert_eq!(
        err(&tri(), &[1.0, 1.0, f64::INFINITY], &a2()),
        Error::NonFiniteWeight { index: 2 }
    );
    assert_eq!(
        err(&tri(), &[f64::NEG_INFINITY, 1.0, 1.0], &a2()),
        Error::NonFiniteWeight { index: 0 }
    );
}

#[test]
fn error_negative_weight() {
    assert_eq!(
        err(&tri(), &[1.0, -0.5, 1.0], &a2()),
        Error::NegativeWeight {
            index: 1,
            value: -0.5
        }
    );
    assert_eq!(
        err(&tri(), &[1.0, 1.0, -1e-300], &a1()),
        Error::NegativeWeight {
            index: 2,
            value: -1e-300
        }
    );
}

#[test]
fn error_zero_total_weight() {
    assert_eq!(err(&tri(), &[0.0; 3], &a2()), Error::ZeroTotalWeight);
    assert_eq!(
        err(&tri(), &[0.0, -0.0, 0.0], &a1()),
        Error::ZeroTotalWeight
    );
}

#[test]
fn error_no_convergence() {
    // Widely spread points: A1 contracts slowly and cannot reach 1e-15 in
    // two steps. (Not on S^1: there the tangent line is one-dimensional, the
    // A1 step is the exact weighted mean of the signed angles, and A1
    // converges in one step; checked below.)
    let mut g = Gen::new(45);
    for &dim in &DIMS[1..] {
        // The iteration starts from the normalised Euclidean mean when the
        // quick hemisphere test (centred on it) passes; pick such a set so
        // that the first two A1 iterates can be replayed here.
        let (pts, w) = loop {
            let (_, pts) = g.cap(dim, 8, 80f64.to_radians());
            let w = g.weights(8);
            if mean_test_failures(&pts, &w) == 0 {
                break (pts, w);
            }
        };
        let params = Iteration {
            max_iterations: 2,
            ..a1()
        };
        match err(&pts, &w, &params) {
            Error::NoConvergence {
                iterations,
                residual,
            } => {
                assert_eq!(iterations, 2);
                assert!(
                    residual.is_finite() && residual > params.tolerance,
                    "residual {residual:e}"
                );
                // The reported residual is that of the second iterate: check
                // it against the A1 iteration written out here.
                let mut q = vec![0.0; dim];
                let total: f64 = w.iter().sum();
                for (p, &wi) in pts.iter().zip(&w) {
                    let p = unit(p);
                    q.iter_mut()
                        .zip(&p)
                        .for_each(|(qk, pk)| *qk += wi / total * pk);
                }
                let mut q = unit(&q);
                for _ in 0..2 {
                    let gq = log_sum(&pts, &w, &q);
                    let a = norm(&gq);
                    let next: Vec<f64> = q
                        .iter()
                        .zip(&gq)
                        .map(|(qk, gk)| a.cos() * qk + a.sin() / a * gk)
                        .collect();
                    q = unit(&next);
                }
                assert_approx(
                    residual,
                    norm(&log_sum(&pts, &w, &q)),
                    1e-13,
                    &format!("reported residual, dim {dim}"),
                );
            }
            other => panic!("expected NoConvergence, got {other:?}"),
        }
        // A2 with a single iteration cannot reach 1e-15 from the mean either.
        let params = Iteration {
            max_iterations: 1,
            ..a2()
        };
        match err(&pts, &w, &params) {
            Error::NoConvergence {
                iterations,
                residual,
            } => {
                assert_eq!(iterations, 1, "iterations beyond the cap");
                assert!(
                    residual.is_finite() && residual > params.tolerance,
                    "residual {residual:e}"
                );
            }
            other => panic!("expected NoConvergence, got {other:?}"),
        }
    }
    for _ in 0..20 {
        let (_, pts) = g.cap(2, 8, 80f64.to_radians());
        let w = g.weights(8);
        for alg in [Algorithm::A1, Algorithm::A2] {
            let params = Iteration {
                max_iterations: 1,
                ..Iteration::with_algorithm(alg)
            };
            let out = avg(&pts, &w, &params);
            assert!(
                out.iterations <= 1 && out.residual <= params.tolerance,
                "S^1, {alg:?}: {out:?}"
            );
        }
    }
}

#[test]
fn error_invalid_parameter() {
    let pts = tri();
    let w = [1.0; 3];
    for tolerance in [0.0, -1e-3, f64::NAN, f64::INFINITY, -0.0] {
        let params = Iteration { tolerance, ..a2() };
        assert!(
            matches!(err(&pts, &w, &params), Error::InvalidParameter(_)),
            "tolerance {tolerance}"
        );
    }
    let params = Iteration {
        max_iterations: 0,
        ..a1()
    };
    assert!(matches!(err(&pts, &w, &params), Error::InvalidParameter(_)));
    // Parameters are checked even when the points are bad too.
    let params = Iteration {
        tolerance: 0.0,
        ..a2()
    };
    let none: Vec<Vec<f64>> = vec![];
    assert!(matches!(
        err(&none, &[], &params),
        Error::InvalidParameter(_)
    ));
    // A bad initial guess: wrong length, zero, not finite.
    for init in [vec![1.0, 0.0], vec![0.0; 3], vec![f64::NAN, 1.0, 0.0]] {
        assert!(
            matches!(
                weighted_average_from(&pts, &w, &init, &a2()),
                Err(Error::InvalidParameter(_))
            ),
            "initial {init:?}"
        );
    }
}

#[test]
fn error_ill_posed_reports_margin() {
    match err(&[vec![0.0, 1.0], vec![0.0, -1.0]], &[1.0, 1.0], &a2()) {
        Error::IllPosed { margin } => assert!((0.0..=1e-12).contains(&margin), "margin {margin:e}"),
        other => panic!("expected IllPosed, got {other:?}"),
    }
    // Nearly antipodal is still well posed: the pair at angles 0 and
    // pi - 0.01 averages to angle (pi - 0.01) / 2.
    let b = PI - 0.01;
    let q = avg(
        &[vec![1.0, 0.0], vec![b.cos(), b.sin()]],
        &[1.0, 1.0],
        &a2(),
    );
    let expected = [(b / 2.0).cos(), (b / 2.0).sin()];
    assert_same_direction(
        &q.point,
        &expected,
        RESIDUAL_BUDGET,
        "nearly antipodal pair on S^1",
    );
}

#[test]
fn iteration_cap_is_respected() {
    let mut g = Gen::new(46);
    let mut over = Vec::new();
    for &dim in &DIMS {
        for _ in 0..200 {
            let n = g.int(2, 12);
            let (c, pts) = g.cap(dim, n, 89f64.to_radians());
            let w = g.weights(n);
            // Also from a start far out in the cap, where Newton steps get
            // rejected and replaced by A1 steps.
            let start = g.near(&c, 89f64.to_radians());
            for alg in [Algorithm::A1, Algorithm::A2] {
                for (cap, initial) in (1..=6).flat_map(|k| [(k, None), (k, Some(start.clone()))]) {
                    let params = Iteration {
                        max_iterations: cap,
                        ..Iteration::with_algorithm(alg)
                    };
                    let run = match &initial {
                        None => weighted_average(&pts, &w, &params),
                        Some(start) => weighted_average_from(&pts, &w, start, &params),
                    };
                    let its = match run {
                        Ok(a) => a.iterations,
                        Err(Error::NoConvergence { iterations, .. }) => iterations,
                        Err(e) => panic!("{e}"),
                    };
                    if its > cap {
                        over.push((dim, alg, cap, its));
                    }
                }
            }
        }
    }
    assert!(
        over.is_empty(),
        "iterations beyond max_iterations (dim, algorithm, cap, iterations): {over:?}"
    );
}

/// Newton's method converges quadratically: the residual after `k + 1`
/// steps is at most a modest constant times the square of the residual
/// after `k` (read off `Error::NoConvergence` with growing caps). A1, or a
/// wrong Hessian, would give a ratio `r_(k+1) / r_k^2` growing like `1 / r_k`.
#[test]
fn a2_converges_quadratically() {
    let mut worst: f64 = 0.0;
    let mut pairs = 0;
    for (i, c) in cases(31, 50).iter().enumerate() {
        if c.dim == 2 {
            continue; // one step is exact on S^1
        }
        let mut res = Vec::new();
        for cap in 1..=10 {
            let params = Iteration {
                max_iterations: cap,
                ..a2()
            };
            match weighted_average(&c.points, &c.weights, &params) {
                Err(Error::NoConvergence { residual, .. }) => res.push(residual),
                Ok(a) => {
                    res.push(a.residual);
                    break;
                }
                Err(e) => panic!("{e}, {}", c.label(i)),
            }
        }
        assert!(
            res.len() <= 8,
            "A2 took more than 8 steps: residuals {res:?}, {}",
            c.label(i)
        );
        for k in 1..res.len() {
            let (a, b) = (res[k - 1], res[k]);
            if a < 0.1 && b > 1e-14 {
                pairs += 1;
                let ratio = b / (a * a);
                worst = worst.max(ratio);
                assert!(
                    ratio <= 2.0,
                    "not quadratic: residuals {res:?}, {}",
                    c.label(i)
                );
            }
        }
    }
    assert!(
        pairs >= 50,
        "test construction: only {pairs} residual pairs checked"
    );
    println!("A2: {pairs} consecutive residual pairs, max r_(k+1) / r_k^2 = {worst:.3}");
}

// ---------------------------------------------------------------------------
// Hard cases against the 192-bit reference: tight clusters, nearly
// antipodal sets, sets just off a great circle, A1, extreme weights
// ---------------------------------------------------------------------------

#[test]
fn clusters_of_1e_8_rad_match_the_reference_to_rounding() {
    // Points within 1e-8 rad of a centre: the small-angle paths (theta /
    // sin theta, the cot terms) carry the answer; it must be as accurate as
    // the rounding of the inputs, a few ulps, with both algorithms.
    let mut refc = reference::Reference::new();
    let mut g = Gen::new(90);
    let mut worst = [0.0f64; 2];
    for &dim in &DIMS {
        for radius in [1e-8, 1e-12] {
            for _ in 0..12 {
                let n = g.int(2, 12);
                let (_, pts) = g.cap(dim, n, radius);
                let w = g.weights(n);
                let (r, _) = refc.average(&pts, &w);
                for (slot, params) in [a2(), a1()].into_iter().enumerate() {
                    let got = avg(&pts, &w, &params);
                    let ctx = format!(
                        "cluster of {radius:e} rad, dim {dim}, {:?}: {pts:?} {w:?}\n  reference {r:?}",
                        params.algorithm
                    );
                    let err = assert_same_direction(&got.point, &r, 4.0 * EPS, &ctx);
                    worst[slot] = worst[slot].max(err);
                }
            }
        }
    }
    println!(
        "clusters: max error A2 {:.3e}, A1 {:.3e} rad",
        worst[0], worst[1]
    );
}

/// A point of `S^(dim-1)` at angle `phi` on the great circle of the first
/// two axes, rotated by `rot`.
fn on_circle(rot: &[Vec<f64>], phi: f64) -> Vec<f64> {
    let mut v = vec![0.0; rot.len()];
    v[0] = phi.cos();
    v[1] = phi.sin();
    mat_vec(rot, &v)
}

#[test]
fn nearly_antipodal_sets_are_well_posed_and_accurate() {
    // Pairs pi - gap apart (gap down to 1e-8 rad), with and without points
    // between them, on S^2 and S^3. The normalisation of the input alone
    // (an ulp or so per coordinate) turns the plane of the pair by up to
    // about eps / gap, so that is the accuracy the inputs allow: the
    // tolerance is eps / gap (the largest error seen is about 0.4 of it).
    let mut refc = reference::Reference::new();
    let mut g = Gen::new(91);
    let mut worst_ratio: f64 = 0.0;
    for &dim in &[3usize, 4] {
        for gap in [1e-4, 1e-6, 1e-8] {
            for i in 0..6 {
                let rot = g.rotation(dim);
                let mut pts = vec![on_circle(&rot, 0.0), on_circle(&rot, PI - gap)];
                let mut w = if i % 2 == 0 {
                    vec![1.0, 1.0]
                } else {
                    vec![g.uniform(0.2, 1.0), g.uniform(0.2, 1.0)]
                };
                if i >= 4 {
                    // Extra points on the same side, off the circle.
                    for _ in 0..2 {
                        let mid = on_circle(&rot, g.uniform(0.5, 2.5));
                        pts.push(g.near(&mid, 0.3));
                        w.push(g.uniform(0.1, 1.0));
                    }
                }
                let (r, _) = refc.average(&pts, &w);
                let tol = EPS / gap;
                for params in [a2(), a1()] {
                    let got = match weighted_average(&pts, &w, &params) {
                        Ok(a) => a,
                        Err(e) => panic!(
                            "gap {gap:e}, dim {dim}, {:?}: {e} for {pts:?} {w:?}",
                            params.algorithm
                        ),
                    };
                    let ctx = format!(
                        "gap {gap:e}, dim {dim}, {:?}, {pts:?} {w:?}\n  reference {r:?}",
                        params.algorithm
                    );
                    let err = assert_same_direction(&got.point, &r, tol, &ctx);
                    worst_ratio = worst_ratio.max(err / tol);
                }
            }
        }
    }
    println!("nearly antipodal: max error/tolerance {worst_ratio:.3}");
}

/// The smallest eigenvalue of the Hessian of `f` on the tangent plane at
/// `q`, `H = sum_i w_i [u_i u_i^T + theta_i cot theta_i (P - u_i u_i^T)]`
/// (normalised weights), computed here: the matrix in ambient coordinates
/// plus `q q^T` times a large shift (so the normal direction is not the
/// smallest), then cyclic Jacobi rotations.
fn hessian_lambda_min(points: &[Vec<f64>], weights: &[f64], q: &[f64]) -> f64 {
    let n = q.len();
    let total: f64 = weights.iter().sum();
    let mut h = vec![vec![0.0; n]; n];
    for (p, &w) in points.iter().zip(weights) {
        let p = unit(p);
        let c = dot(&p, q);
        let r: Vec<f64> = p.iter().zip(q).map(|(pk, qk)| pk - c * qk).collect();
        let s = norm(&r);
        let theta = s.atan2(c);
        let tc = if s == 0.0 { 1.0 } else { theta * c / s };
        let u: Vec<f64> = if s == 0.0 {
            vec![0.0; n]
        } else {
            r.iter().map(|x| x / s).collect()
        };
        for i in 0..n {
            for j in 0..n {
                let proj = if i == j { 1.0 } else { 0.0 } - q[i] * q[j];
                h[i][j] += w / total * (u[i] * u[j] + tc * (proj - u[i] * u[j]));
            }
        }
    }
    for i in 0..n {
        for j in 0..n {
            h[i][j] += 10.0 * q[i] * q[j];
        }
    }
    for _sweep in 0..50 {
        for p in 0..n {
            for r in p + 1..n {
                if h[p][r].abs() < 1e-300 {
                    continue;
                }
                let theta = (h[r][r] - h[p][p]) / (2.0 * h[p][r]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in h.iter_mut() {
                    let (a, b) = (row[p], row[r]);
                    row[p] = c * a - s * b;
                    row[r] = s * a + c * b;
                }
                let (hp, hr) = (h[p].clone(), h[r].clone());
                for k in 0..n {
                    h[p][k] = c * hp[k] - s * hr[k];
                    h[r][k] = s * hp[k] + c * hr[k];
                }
            }
        }
    }
    (0..n).map(|i| h[i][i]).fold(f64::INFINITY, f64::min)
}

#[test]
fn sets_just_off_a_great_sphere_are_well_posed_and_accurate() {
    // Points 1e-10 rad (or 1e-8) to one side of a great sphere (a great
    // circle on S^2), in directions along it that surround its centre,
    // with roughly equal weights: the hull passes 1e-10 from the origin,
    // the only hemisphere is the one on that side (the issue's "three
    // points 1e-10 rad above a great circle"), and the average lies near
    // its pole, where every point is about pi/2 away and the Hessian is
    // about the weighted covariance of the directions: well posed and
    // well conditioned. The tolerance uses the Hessian's smallest
    // eigenvalue computed here (the kappa bound of the module notes is
    // useless at pi/2).
    let mut refc = reference::Reference::new();
    let mut g = Gen::new(92);
    let mut worst: f64 = 0.0;
    for &dim in &[3usize, 4] {
        for lift in [1e-8f64, 1e-10, -1e-10] {
            for _ in 0..6 {
                let rot = g.rotation(dim);
                // Directions in the great sphere: perturbed regular
                // polygon (S^2) or tetrahedron / octahedron (S^3).
                let dirs: Vec<Vec<f64>> = if dim == 3 {
                    let n = g.int(3, 5);
                    (0..n)
                        .map(|i| {
                            let l = 2.0 * PI * i as f64 / n as f64 + g.uniform(-0.3, 0.3);
                            vec![l.cos(), l.sin()]
                        })
                        .collect()
                } else {
                    let s = 1.0 / 3f64.sqrt();
                    let base: Vec<Vec<f64>> = if g.uniform(0.0, 1.0) < 0.5 {
                        vec![
                            vec![s, s, s],
                            vec![s, -s, -s],
                            vec![-s, s, -s],
                            vec![-s, -s, s],
                        ]
                    } else {
                        (0..6)
                            .map(|i| {
                                let mut v = vec![0.0; 3];
                                v[i / 2] = if i % 2 == 0 { 1.0 } else { -1.0 };
                                v
                            })
                            .collect()
                    };
                    base.iter()
                        .map(|b| {
                            let j = g.gaussian(3);
                            unit(
                                &b.iter()
                                    .zip(&j)
                                    .map(|(x, e)| x + 0.1 * e)
                                    .collect::<Vec<_>>(),
                            )
                        })
                        .collect()
                };
                let n = dirs.len();
                let w: Vec<f64> = (0..n).map(|_| g.uniform(0.8, 1.2)).collect();
                let mut pole = vec![0.0; dim];
                pole[dim - 1] = lift.signum();
                let pole = mat_vec(&rot, &pole);
                let pts: Vec<Vec<f64>> = dirs
                    .iter()
                    .map(|d| {
                        let mut v: Vec<f64> = d.iter().map(|x| lift.cos() * x).collect();
                        v.push(lift.sin());
                        mat_vec(&rot, &v)
                    })
                    .collect();
                let (r, _) = refc.average_from(&pts, &w, Some(&pole));
                assert!(
                    dot(&r, &pole) > 0.5,
                    "test construction: reference far from the pole"
                );
                let lambda = hessian_lambda_min(&pts, &w, &r);
                assert!(lambda > 0.05, "test construction: lambda_min {lambda}");
                for params in [a2(), a1()] {
                    let got = match weighted_average(&pts, &w, &params) {
                        Ok(a) => a,
                        Err(e) => panic!("lift {lift:e}, dim {dim}, {:?}: {e}", params.algorithm),
                    };
                    let tol = 2.0 * RESIDUAL_BUDGET / lambda.min(1.0);
                    let ctx = format!(
                        "lift {lift:e}, dim {dim}, {:?}, lambda_min {lambda:.3}, {pts:?} {w:?}\n  reference {r:?}",
                        params.algorithm
                    );
                    worst = worst.max(assert_same_direction(&got.point, &r, tol, &ctx));
                }
            }
        }
    }
    println!("just off a great sphere: max error {worst:.3e} rad");
}

#[test]
fn a1_matches_high_precision_reference() {
    // A1 stops at a residual of 1e-15; its linear rate leaves it up to
    // kappa times that from the average.
    let mut refc = reference::Reference::new();
    let mut worst = by_dim();
    for (i, c) in cases(93, 12).iter().enumerate() {
        let (r, _) = refc.average(&c.points, &c.weights);
        let got = avg(&c.points, &c.weights, &a1());
        let k = kappa(&c.points, &c.weights, &r);
        let tol = RESIDUAL_BUDGET * k.max(1.0);
        let ctx = format!(
            "A1 vs 192-bit reference (kappa {k:.3}, {} iterations), {}\n  reference {r:?}",
            got.iterations,
            c.label(i)
        );
        let err = assert_same_direction(&got.point, &r, tol, &ctx);
        slot(&mut worst, c.dim).see(err, tol, k);
    }
    report("A1 vs 192-bit reference", &worst);
}

#[test]
fn subnormal_and_huge_weights_work() {
    // Weights are scaled by their largest before normalising, so weights of
    // 1e-310 (subnormal, whose reciprocal sum overflows) and of 1e308
    // (whose sum overflows) give the average of the weights' ratios,
    // checked against the 192-bit reference of the same (exact) weights.
    let mut refc = reference::Reference::new();
    for (i, c) in cases(94, 3).iter().enumerate() {
        for scale in [1e-310, 5e-324 * 1e6, 1e308] {
            let w: Vec<f64> = c.weights.iter().map(|x| x * scale).collect();
            assert!(w.iter().all(|x| *x > 0.0 && x.is_finite()));
            let (r, _) = refc.average(&c.points, &w);
            for params in [a2(), a1()] {
                let got = match weighted_average(&c.points, &w, &params) {
                    Ok(a) => a,
                    Err(e) => panic!("weights x {scale:e}, {:?}: {e}", params.algorithm),
                };
                let k = kappa(&c.points, &w, &r);
                let ctx = format!(
                    "weights x {scale:e}, {:?}, {}",
                    params.algorithm,
                    c.label(i)
                );
                assert_same_direction(&got.point, &r, 2.0 * RESIDUAL_BUDGET * k.max(1.0), &ctx);
            }
        }
    }
    // The smallest weights there are: the answer is their ratio's.
    let pts = [vec![1.0, 0.0, 0.0], vec![0.0, 1.0, 0.0]];
    let tiny = 5e-324;
    let q = avg(&pts, &[tiny, tiny], &a2()).point;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_same_direction(&q, &[h, h, 0.0], 4.0 * EPS, "weights 5e-324, 5e-324");
}

#[test]
fn sets_either_side_of_min_margin_are_accepted_and_refused() {
    use sphspline::hemisphere::MIN_MARGIN;
    use sphspline::hemisphere::{find_hemisphere, Hemisphere};
    // Two points (d, +-1, 0) (unit to rounding: d^2 is far below eps): their
    // hull is the segment through (d, 0, 0), so the margin is exactly d, and
    // so is the exact hemisphere's, centred on (1, 0, 0).
    for (d, accepted) in [(2e-12, true), (5e-13, false)] {
        assert_eq!(d > MIN_MARGIN, accepted, "the documented threshold moved");
        let points = [d, 1.0, 0.0, d, -1.0, 0.0];
        match find_hemisphere(&points, 3, |_| true, None) {
            Hemisphere::Open { centre, margin } => {
                assert!(accepted, "margin {d:e}: accepted (margin {margin:e})");
                assert!(
                    (margin - d).abs() <= 1e-3 * d,
                    "margin {d:e}: reported {margin:e}"
                );
                assert!(angle(&centre, &[1.0, 0.0, 0.0]) < 1e-3, "{centre:?}");
            }
            Hemisphere::None { margin } => {
                assert!(!accepted, "margin {d:e}: refused (margin {margin:e})");
                assert!(margin <= MIN_MARGIN, "{margin:e}");
            }
        }
        let pts = [vec![d, 1.0, 0.0], vec![d, -1.0, 0.0]];
        let r = weighted_average(&pts, &[1.0, 1.0], &Iteration::default());
        if accepted {
            // The midpoint of the half circle through (1, 0, 0).
            let a = r.unwrap_or_else(|e| panic!("margin {d:e}: {e}"));
            assert!(angle(&a.point, &[1.0, 0.0, 0.0]) < 1e-9, "{:?}", a.point);
        } else {
            let e = r.unwrap_err();
            assert!(
                matches!(e.root(), Error::IllPosed { .. }),
                "margin {d:e}: {e}"
            );
        }
    }
}
