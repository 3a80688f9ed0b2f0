//! Curve-specific helpers for the integration tests, written independently
//! of `sphspline`: knot vector generators, the Cox-de Boor recursion and de
//! Boor's algorithm for Euclidean B-splines, Bernstein polynomials, random
//! walks on the sphere, the log map and the critical-point residual of a
//! spherical average.
//!
//! Nothing here calls into the crate, so tests that use these helpers check
//! the crate against an independent computation.

#![allow(dead_code)]

use crate::support::{dot, norm, unit, Gen};

/// Clamped uniform knots on `[lo, hi]` for `count` control points of degree
/// `degree`: `lo` and `hi` repeated `degree + 1` times, interior knots evenly
/// spaced.
pub fn clamped_uniform(count: usize, degree: usize, lo: f64, hi: f64) -> Vec<f64> {
    let interior = count - degree - 1;
    let mut u = vec![lo; degree + 1];
    for j in 1..=interior {
        u.push(lo + (hi - lo) * (j as f64 / (interior + 1) as f64));
    }
    u.extend(std::iter::repeat_n(hi, degree + 1));
    u
}

/// Random clamped knots on a random domain `[lo, hi]`: interior knots drawn
/// uniformly, and with probability `repeat` a drawn knot is repeated
/// (multiplicity at most `max_mult`, itself at most `degree`).
pub fn random_clamped(
    g: &mut Gen,
    count: usize,
    degree: usize,
    repeat: f64,
    max_mult: usize,
) -> Vec<f64> {
    let lo = g.uniform(-2.0, 2.0);
    let hi = lo + g.uniform(0.5, 3.0);
    let interior = count - degree - 1;
    let mut inner: Vec<f64> = Vec::with_capacity(interior);
    while inner.len() < interior {
        let u = g.uniform(lo, hi);
        if u <= lo {
            continue;
        }
        let mult = if max_mult > 1 && g.uniform(0.0, 1.0) < repeat {
            g.int(2, max_mult)
        } else {
            1
        };
        for _ in 0..mult.min(interior - inner.len()) {
            inner.push(u);
        }
    }
    inner.sort_by(f64::total_cmp);
    let mut u = vec![lo; degree + 1];
    u.extend(inner);
    u.extend(std::iter::repeat_n(hi, degree + 1));
    u
}

/// Random unclamped knots: `count + degree + 1` increasing values with
/// random gaps (some zero gaps, i.e. repeated knots of multiplicity at most
/// `degree`, away from the domain ends).
pub fn random_unclamped(g: &mut Gen, count: usize, degree: usize) -> Vec<f64> {
    let m = count + degree + 1;
    let mut u = vec![g.uniform(-1.0, 1.0)];
    let mut run = 1;
    while u.len() < m {
        let i = u.len();
        // Never repeat around the domain ends (indices degree and count),
        // and keep multiplicities at most `degree`.
        let near_end = (degree.saturating_sub(1)..=degree + 1).contains(&i)
            || (count.saturating_sub(1)..=count + 1).contains(&i);
        let last = *u.last().unwrap();
        if !near_end && run < degree && g.uniform(0.0, 1.0) < 0.2 {
            u.push(last);
            run += 1;
        } else {
            u.push(last + g.uniform(0.05, 0.6));
            run = 1;
        }
    }
    u
}

/// The domain `[u_k, u_(n+1)]` of `knots` for degree `k`.
pub fn domain(knots: &[f64], k: usize) -> (f64, f64) {
    let count = knots.len() - k - 1;
    (knots[k], knots[count])
}

/// The span `s` holding `t`, found by a linear scan: the largest `s` in
/// `k..=n` with `u_s <= t < u_(s+1)`, or, at the end of the domain, the last
/// non-empty span.
pub fn span_of(knots: &[f64], k: usize, t: f64) -> usize {
    let count = knots.len() - k - 1;
    let (_, hi) = domain(knots, k);
    let mut best = None;
    for s in k..count {
        if knots[s] < knots[s + 1] && (knots[s] <= t && (t < knots[s + 1] || t == hi)) {
            best = Some(s);
        }
    }
    best.expect("t in the domain")
}

/// `N_(j,k)(t)` by the Cox-de Boor recursion (with `0/0 = 0`); the degree-0
/// functions are the indicator of the span `span_of(knots, degree, t)`.
pub fn cox_de_boor(knots: &[f64], j: usize, k: usize, degree: usize, t: f64) -> f64 {
    if k == 0 {
        return if j == span_of(knots, degree, t) {
            1.0
        } else {
            0.0
        };
    }
    let mut v = 0.0;
    let d1 = knots[j + k] - knots[j];
    if d1 > 0.0 {
        v += (t - knots[j]) / d1 * cox_de_boor(knots, j, k - 1, degree, t);
    }
    let d2 = knots[j + k + 1] - knots[j + 1];
    if d2 > 0.0 {
        v += (knots[j + k + 1] - t) / d2 * cox_de_boor(knots, j + 1, k - 1, degree, t);
    }
    v
}

/// All `count` basis values `N_j(t)`, degree `k`, by [`cox_de_boor`].
pub fn basis_all(knots: &[f64], k: usize, t: f64) -> Vec<f64> {
    let count = knots.len() - k - 1;
    (0..count).map(|j| cox_de_boor(knots, j, k, k, t)).collect()
}

/// The Euclidean B-spline `sum_j N_j(t) p_j` by de Boor's algorithm
/// (repeated linear interpolation of the control points).
pub fn de_boor(knots: &[f64], k: usize, points: &[Vec<f64>], t: f64) -> Vec<f64> {
    let s = span_of(knots, k, t);
    let mut d: Vec<Vec<f64>> = (0..=k).map(|j| points[j + s - k].clone()).collect();
    for r in 1..=k {
        for j in (r..=k).rev() {
            let i = j + s - k;
            let a = (t - knots[i]) / (knots[i + 1 + k - r] - knots[i]);
            let (prev, cur) = d.split_at_mut(j);
            for (c, p) in cur[0].iter_mut().zip(&prev[j - 1]) {
                *c = (1.0 - a) * p + a * *c;
            }
        }
    }
    d.pop().unwrap()
}

/// Binomial coefficient `C(n, j)` as a float.
pub fn binomial(n: usize, j: usize) -> f64 {
    (0..j).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

/// The Bernstein polynomial `C(n, j) t^j (1 - t)^(n - j)`.
pub fn bernstein(n: usize, j: usize, t: f64) -> f64 {
    binomial(n, j) * t.powi(j as i32) * (1.0 - t).powi((n - j) as i32)
}

/// `exp_c(v)` for `v` tangent at the unit vector `c`, normalised.
pub fn exp_at(c: &[f64], v: &[f64]) -> Vec<f64> {
    let a = norm(v);
    if a == 0.0 {
        return c.to_vec();
    }
    let p: Vec<f64> = c
        .iter()
        .zip(v)
        .map(|(ck, vk)| a.cos() * ck + a.sin() / a * vk)
        .collect();
    unit(&p)
}

/// A random walk of `count` points on `S^(dim-1)`: each point is `step`
/// radians (times a factor uniform in `[0.5, 1]`) from the previous one, in
/// a direction that turns by a random amount.
pub fn walk(g: &mut Gen, dim: usize, count: usize, step: f64) -> Vec<Vec<f64>> {
    let mut p = g.unit(dim);
    let mut dir = g.tangent(&p);
    let mut out = vec![p.clone()];
    while out.len() < count {
        // Turn the heading a little: mix in a fresh tangent direction.
        let fresh = g.tangent(&p);
        let mix = g.uniform(0.0, 0.8);
        let mut h: Vec<f64> = dir
            .iter()
            .zip(&fresh)
            .map(|(a, b)| (1.0 - mix) * a + mix * b)
            .collect();
        let k = dot(&h, &p);
        h.iter_mut().zip(&p).for_each(|(x, pk)| *x -= k * pk);
        let h = unit(&h);
        let a = step * g.uniform(0.5, 1.0);
        let q = exp_at(&p, &h.iter().map(|x| a * x).collect::<Vec<_>>());
        // Heading at q: parallel transport of h along the geodesic.
        let nd: Vec<f64> = p
            .iter()
            .zip(&h)
            .map(|(pk, hk)| -a.sin() * pk + a.cos() * hk)
            .collect();
        dir = unit(&nd);
        p = q;
        out.push(p.clone());
    }
    out
}

/// `l_q(p)`: the tangent vector at `q` towards `p` of length `theta(p, q)`.
pub fn log_at(q: &[f64], p: &[f64]) -> Vec<f64> {
    let c = dot(p, q);
    let r: Vec<f64> = p.iter().zip(q).map(|(pk, qk)| pk - c * qk).collect();
    let s = norm(&r);
    if s == 0.0 {
        return vec![0.0; q.len()];
    }
    let theta = s.atan2(c);
    r.iter().map(|x| x * theta / s).collect()
}

/// `|sum_i w_i l_q(p_i)|`: zero exactly at the spherical weighted average
/// (the critical-point condition).
pub fn gradient_norm(points: &[Vec<f64>], weights: &[f64], q: &[f64]) -> f64 {
    let mut g = vec![0.0; q.len()];
    for (p, &w) in points.iter().zip(weights) {
        if w != 0.0 {
            for (gk, lk) in g.iter_mut().zip(log_at(q, p)) {
                *gk += w * lk;
            }
        }
    }
    norm(&g)
}

/// Rotates each point by `r` (rows).
pub fn rotate_all(r: &[Vec<f64>], points: &[Vec<f64>]) -> Vec<Vec<f64>> {
    points
        .iter()
        .map(|p| crate::support::mat_vec(r, p))
        .collect()
}

/// `a - b`.
pub fn sub(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

/// A step length for [`walk`] (at most `max`) that keeps the `k + 1` control
/// points of every span of a degree-`k` curve inside an open hemisphere:
/// every point of a span lies within `ceil(k / 2)` steps, so within
/// `ceil(k / 2) * step <= 85 degrees`, of the span's middle point.
pub fn safe_step(k: usize, max: f64) -> f64 {
    let half = k.div_ceil(2).max(1) as f64;
    max.min(85f64.to_radians() / half)
}

/// `N_(j,k)'(t) = k N_(j,k-1)(t) / (u_(j+k) - u_j) - k N_(j+1,k-1)(t) /
/// (u_(j+k+1) - u_(j+1))` (terms with a zero denominator dropped), from
/// [`cox_de_boor`]: the derivative of the span's polynomial piece.
pub fn basis_derivative(knots: &[f64], j: usize, k: usize, t: f64) -> f64 {
    if k == 0 {
        return 0.0;
    }
    let kf = k as f64;
    let mut v = 0.0;
    let d1 = knots[j + k] - knots[j];
    if d1 > 0.0 {
        v += kf * cox_de_boor(knots, j, k - 1, k, t) / d1;
    }
    let d2 = knots[j + k + 1] - knots[j + 1];
    if d2 > 0.0 {
        v -= kf * cox_de_boor(knots, j + 1, k - 1, k, t) / d2;
    }
    v
}

/// Condition numbers of a curve's velocity `s' = H^(-1) sum_j N_j' l_s(p_j)`
/// at `t` (span from [`span_of`]), from quantities computed here: `kappa =
/// 1 / sum_j N_j min(1, theta_j cot theta_j)` (a bound on `|H^(-1)|`, see
/// tests/numerics/average.rs) and `drive = sum_j |N_j'| theta_j`, the size of the
/// right-hand side before cancellation. An `f64` evaluation errs by a few
/// ulps of each term: about `eps kappa (drive + |s'|)` from the right-hand
/// side and `H`, times `kappa` again through the position error.
pub fn velocity_conditioning(
    points: &[Vec<f64>],
    knots: &[f64],
    k: usize,
    t: f64,
    s: &[f64],
) -> (f64, f64) {
    let span = span_of(knots, k, t);
    let mut lambda = 0.0;
    let mut drive = 0.0;
    for (j, p) in points.iter().enumerate().take(span + 1).skip(span - k) {
        let theta = angle_between_units(p, s);
        let tc = if theta == 0.0 {
            1.0
        } else {
            theta / theta.tan()
        };
        lambda += cox_de_boor(knots, j, k, k, t) * tc.min(1.0);
        drive += basis_derivative(knots, j, k, t).abs() * theta;
    }
    (1.0 / lambda, drive)
}

fn angle_between_units(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let s: Vec<f64> = a.iter().zip(b).map(|(x, y)| x + y).collect();
    2.0 * norm(&d).atan2(norm(&s))
}
