//! Property tests of the speed-ups in the averaging kernel and the sweeps
//! (issue 10), over seeded random inputs from clusters of `1e-8` rad to
//! spreads of 90 degrees:
//! - A2 returns the end of its last Newton step without evaluating there
//!   when the quadratic-convergence bound certifies it: the answer must
//!   still sit at the rounding floor, checked by an independent Newton
//!   step written out here, and the reported residual must bound the
//!   recomputed one;
//! - the `S^1`/`S^2`/`S^3` fast paths agree with the general path;
//! - curve sweeps warm-started by cubic extrapolation (CPU engine and
//!   `SphereBSpline::sample`) agree with cold evaluations sample by sample.
//!
//! The 192-bit reference comparison of the averages is in `tests/numerics/average.rs`.

use crate::support;

use sphspline::average::weighted_average_general;
use sphspline::batch::CurveBatch;
use sphspline::cpu;
use sphspline::{weighted_average, Iteration, SphereBSpline};
use support::*;

const EPS: f64 = f64::EPSILON;

/// Angular spreads of the test caps, radians: clusters to 90 degrees.
const SPREADS: [f64; 6] = [
    1e-8,
    1e-5,
    1e-2,
    0.5,
    60.0 * (std::f64::consts::PI / 180.0),
    std::f64::consts::FRAC_PI_2,
];

/// `g = sum w_i l_q(p_i)` and `H + q q^T` (rows) at `q`, written out from
/// the definitions, for unit points and weights summing to 1.
fn gradient_hessian(points: &[Vec<f64>], w: &[f64], q: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>, f64) {
    let n = q.len();
    let mut g = vec![0.0; n];
    let mut h = vec![vec![0.0; n]; n];
    let mut lambda = 0.0;
    for (p, &wi) in points.iter().zip(w) {
        let c = dot(p, q);
        let r: Vec<f64> = p.iter().zip(q).map(|(pk, qk)| pk - c * qk).collect();
        let s = norm(&r);
        let theta = s.atan2(c);
        let f = if s > 0.0 { theta / s } else { 1.0 };
        let tc = c * f;
        lambda += wi * tc;
        for a in 0..n {
            g[a] += wi * f * r[a];
            for b in 0..n {
                let uu = if s > 0.0 { r[a] * r[b] / (s * s) } else { 0.0 };
                let proj = (a == b) as u8 as f64 - q[a] * q[b];
                h[a][b] += wi * (uu + tc * (proj - uu));
            }
        }
    }
    for a in 0..n {
        for b in 0..n {
            h[a][b] += q[a] * q[b];
        }
    }
    (g, h, lambda)
}

struct Case {
    label: String,
    points: Vec<Vec<f64>>,
    weights: Vec<f64>,
}

fn cases(seed: u64, per: usize) -> Vec<Case> {
    let mut g = Gen::new(seed);
    let mut out = Vec::new();
    for dim in 2..=5 {
        for spread in SPREADS {
            for k in 0..per {
                let n = g.int(2, 16);
                let (_, points) = g.cap(dim, n, spread);
                let mut weights = g.weights(n);
                let total: f64 = weights.iter().sum();
                weights.iter_mut().for_each(|w| *w /= total);
                out.push(Case {
                    label: format!("dim {dim}, spread {spread:e} rad, {n} points, case {k}"),
                    points,
                    weights,
                });
            }
        }
    }
    out
}

#[test]
fn a2_answers_sit_at_the_rounding_floor() {
    // From the returned point an independent f64 Newton step must be
    // negligible: at most a few ulps times the condition number
    // 1 / lambda_min(H). Stopping one step early would leave errors of
    // 1e-12 and more.
    let mut worst: f64 = 0.0;
    let mut worst_ratio: f64 = 0.0;
    for c in cases(1001, 40) {
        let a = weighted_average(&c.points, &c.weights, &Iteration::default())
            .unwrap_or_else(|e| panic!("{e}: {}", c.label));
        let pts: Vec<Vec<f64>> = c.points.iter().map(|p| unit(p)).collect();
        let (g, h, lambda) = gradient_hessian(&pts, &c.weights, &a.point);
        let step = solve(&h, &g).expect("Hessian invertible at the average");
        let kappa = 1.0 / lambda.max(1e-3);
        let tol = 4.0 * EPS * kappa.max(1.0);
        let err = norm(&step);
        assert!(
            err <= tol,
            "Newton step {err:e} > {tol:e} from the returned point ({}, {} iterations, kappa {kappa:.2})",
            c.label,
            a.iterations
        );
        // The reported residual is |g| or an upper estimate of it.
        let res = norm(&g);
        assert!(
            res <= a.residual + 4.0 * EPS,
            "recomputed residual {res:e} above the reported {:e} ({})",
            a.residual,
            c.label
        );
        worst = worst.max(err);
        worst_ratio = worst_ratio.max(err / tol);
    }
    println!(
        "largest independent Newton step {worst:e} (at most {worst_ratio:.3} of its tolerance)"
    );
}

#[test]
fn fast_paths_match_the_general_path() {
    let mut worst: f64 = 0.0;
    for c in cases(1002, 30) {
        if c.points[0].len() > 4 {
            continue;
        }
        let params = Iteration::default();
        let fast = weighted_average(&c.points, &c.weights, &params).unwrap();
        let general = weighted_average_general(&c.points, &c.weights, &params).unwrap();
        let err = assert_same_direction(&fast.point, &general.point, 4.0 * EPS, &c.label);
        assert_eq!(fast.iterations, general.iterations, "{}", c.label);
        worst = worst.max(err);
    }
    println!("fast vs general path: largest difference {worst:e} rad");
}

/// Curves along paths within `spread` of a centre, cubic, clamped.
fn curves(g: &mut Gen, dim: usize, spread: f64, count: usize) -> Vec<Vec<Vec<f64>>> {
    (0..count)
        .map(|_| {
            let c = g.unit(dim);
            let u = g.tangent(&c);
            (0..12)
                .map(|j| {
                    let a = spread * (j as f64 / 11.0 - 0.5) * 2.0;
                    let mut p: Vec<f64> = c
                        .iter()
                        .zip(&u)
                        .map(|(ck, uk)| a.cos() * ck + a.sin() * uk)
                        .collect();
                    // Sideways wobble, so that the curve bends.
                    let v = g.tangent(&p);
                    let b = spread * 0.2 * g.uniform(-1.0, 1.0);
                    p = p
                        .iter()
                        .zip(&v)
                        .map(|(pk, vk)| b.cos() * pk + b.sin() * vk)
                        .collect();
                    p
                })
                .collect()
        })
        .collect()
}

#[test]
fn warm_started_sweeps_match_cold_evaluations() {
    let mut g = Gen::new(1003);
    let mut worst: f64 = 0.0;
    for dim in [3, 4] {
        for spread in [1e-6, 0.2, 1.0] {
            let ctrl = curves(&mut g, dim, spread, 3);
            let mut batch = CurveBatch::new();
            for c in &ctrl {
                batch.push_curve(c, 3, None, 400).unwrap();
            }
            let out = cpu::evaluate_curves(&batch, &Iteration::default());
            for (ci, c) in ctrl.iter().enumerate() {
                let curve = SphereBSpline::new(c, 3, None).unwrap();
                let swept = curve.sample(400, &Iteration::default()).unwrap();
                for (j, (t, p)) in swept.iter().enumerate() {
                    // Cold: one sample alone, started from the mean.
                    let cold = curve.eval(*t).unwrap();
                    let ctx =
                        format!("dim {dim}, spread {spread}, curve {ci}, sample {j}, t = {t}");
                    let e1 =
                        assert_same_direction(p, &cold, 4.0 * EPS, &format!("sample(): {ctx}"));
                    let engine = &out.points[ci * 400 + j][..dim];
                    let e2 = assert_same_direction(
                        engine,
                        &cold,
                        4.0 * EPS,
                        &format!("CPU engine: {ctx}"),
                    );
                    worst = worst.max(e1).max(e2);
                }
            }
        }
    }
    println!("warm-started sweeps vs cold evaluations: largest difference {worst:e} rad");
}

#[test]
fn carried_angles_are_dropped_when_the_blended_points_change() {
    // Explicit samples alternating between a curve and a copy of it with
    // one control point moved by 0.5 rad, at the same parameters: where
    // that point's weight is small, each sample's start is within the
    // carry's reach of the previous answer, but the previous angles belong
    // to other points, one of them 0.5 rad away, beyond the range where the
    // incremental update is exact (`INCREMENTAL_STEP`, 0.1 rad). The CPU
    // engine must notice (it compares the blended points as it gathers
    // them) and agree with cold evaluations.
    let mut g = Gen::new(1004);
    let mut worst: f64 = 0.0;
    for dim in [3, 4] {
        for spread in [0.2, 1.0] {
            let a = curves(&mut g, dim, spread, 1).remove(0);
            let mut b = a.clone();
            let v = g.tangent(&b[5]);
            let e = 0.5f64;
            b[5] = b[5]
                .iter()
                .zip(&v)
                .map(|(pk, vk)| e.cos() * pk + e.sin() * vk)
                .collect();
            let mut batch = CurveBatch::new();
            batch.push_curve(&a, 3, None, 0).unwrap();
            batch.push_curve(&b, 3, None, 0).unwrap();
            let ts: Vec<f64> = (0..200).map(|j| 0.3 + 0.2 * j as f64 / 199.0).collect();
            for &t in &ts {
                batch.push_sample(0, t).unwrap();
                batch.push_sample(1, t).unwrap();
            }
            let out = cpu::evaluate_curves(&batch, &Iteration::default());
            let ca = SphereBSpline::new(&a, 3, None).unwrap();
            let cb = SphereBSpline::new(&b, 3, None).unwrap();
            for (j, &t) in ts.iter().enumerate() {
                for (k, curve) in [&ca, &cb].into_iter().enumerate() {
                    let cold = curve.eval(t).unwrap();
                    let got = &out.points[2 * j + k][..dim];
                    let ctx = format!("dim {dim}, spread {spread}, curve {k}, t = {t}");
                    worst = worst.max(assert_same_direction(got, &cold, 4.0 * EPS, &ctx));
                }
            }
        }
    }
    println!("alternating curves vs cold evaluations: largest difference {worst:e} rad");
}
