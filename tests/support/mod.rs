//! Shared helpers for the integration tests: a seeded random generator of
//! point sets on `S^d`, random weights and rotations, and assertions that
//! print both sides, the tolerance and the difference when they fail.
//!
//! `reference` holds the 192-bit references (averages, curves, velocities).
//!
//! Nothing here calls into `sphspline`: the helpers are independent of the
//! code under test, so that tests never compare the crate against itself.

#![allow(dead_code)]

pub mod reference;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// A seeded random generator with the samplers the tests need.
pub struct Gen {
    rng: StdRng,
}

impl Gen {
    /// A generator with a fixed seed: every run sees the same cases.
    pub fn new(seed: u64) -> Self {
        Gen {
            rng: StdRng::seed_from_u64(seed),
        }
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.rng.random_range(lo..hi)
    }

    /// Uniform integer in `lo..=hi`.
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        self.rng.random_range(lo..=hi)
    }

    /// A standard normal sample.
    pub fn normal(&mut self) -> f64 {
        self.rng.sample(StandardNormal)
    }

    /// A vector of `n` independent standard normal samples.
    pub fn gaussian(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.normal()).collect()
    }

    /// A uniformly distributed unit vector in `R^n`.
    pub fn unit(&mut self, n: usize) -> Vec<f64> {
        loop {
            let mut v = self.gaussian(n);
            let l = norm(&v);
            if l > 1e-3 {
                v.iter_mut().for_each(|x| *x /= l);
                return v;
            }
        }
    }

    /// A random unit vector tangent to `S^(n-1)` at the unit vector `c`.
    pub fn tangent(&mut self, c: &[f64]) -> Vec<f64> {
        loop {
            let mut v = self.gaussian(c.len());
            let k = dot(&v, c);
            v.iter_mut().zip(c).for_each(|(x, ck)| *x -= k * ck);
            let l = norm(&v);
            if l > 1e-3 {
                v.iter_mut().for_each(|x| *x /= l);
                return v;
            }
        }
    }

    /// A random centre on `S^(dim-1)` and `count` points at geodesic distance
    /// uniform in `[0, max_angle)` from it, in uniformly random directions.
    /// The points are unit vectors up to rounding.
    pub fn cap(&mut self, dim: usize, count: usize, max_angle: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
        let c = self.unit(dim);
        let pts = (0..count).map(|_| self.near(&c, max_angle)).collect();
        (c, pts)
    }

    /// A point at geodesic distance uniform in `[0, max_angle)` from the unit
    /// vector `c`, in a uniformly random direction.
    pub fn near(&mut self, c: &[f64], max_angle: f64) -> Vec<f64> {
        let t = self.uniform(0.0, max_angle);
        let u = self.tangent(c);
        c.iter()
            .zip(&u)
            .map(|(ck, uk)| t.cos() * ck + t.sin() * uk)
            .collect()
    }

    /// `n` positive weights spread over two decades, `10^U(-2, 0)`.
    pub fn weights(&mut self, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| 10f64.powf(self.uniform(-2.0, 0.0)))
            .collect()
    }

    /// A random rotation of `R^n` (orthogonal, determinant +1): Gram-Schmidt
    /// (applied twice, for orthogonality to rounding) on a Gaussian matrix,
    /// with the first column negated if the determinant came out negative.
    /// Returned as rows: `r[i][j]`.
    pub fn rotation(&mut self, n: usize) -> Vec<Vec<f64>> {
        loop {
            let mut cols: Vec<Vec<f64>> = (0..n).map(|_| self.gaussian(n)).collect();
            let mut ok = true;
            for j in 0..n {
                for _pass in 0..2 {
                    for k in 0..j {
                        let (a, b) = cols.split_at_mut(j);
                        let proj = dot(&a[k], &b[0]);
                        b[0].iter_mut().zip(&a[k]).for_each(|(x, y)| *x -= proj * y);
                    }
                }
                let l = norm(&cols[j]);
                if l < 1e-6 {
                    ok = false;
                    break;
                }
                cols[j].iter_mut().for_each(|x| *x /= l);
            }
            if !ok {
                continue;
            }
            let mut rows: Vec<Vec<f64>> = (0..n)
                .map(|i| (0..n).map(|j| cols[j][i]).collect())
                .collect();
            if determinant(&rows) < 0.0 {
                rows.iter_mut().for_each(|r| r[0] = -r[0]);
            }
            return rows;
        }
    }

    /// A random permutation of `0..n` (Fisher-Yates).
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut p: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = self.int(0, i);
            p.swap(i, j);
        }
        p
    }
}

/// `a . b`.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `|a|`.
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// `a / |a|`.
pub fn unit(a: &[f64]) -> Vec<f64> {
    let l = norm(a);
    a.iter().map(|x| x / l).collect()
}

/// `m v` for `m` given as rows.
pub fn mat_vec(m: &[Vec<f64>], v: &[f64]) -> Vec<f64> {
    m.iter().map(|row| dot(row, v)).collect()
}

/// Determinant by Gaussian elimination with partial pivoting.
pub fn determinant(m: &[Vec<f64>]) -> f64 {
    let n = m.len();
    let mut a: Vec<Vec<f64>> = m.to_vec();
    let mut det = 1.0;
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        if a[p][c] == 0.0 {
            return 0.0;
        }
        if p != c {
            a.swap(p, c);
            det = -det;
        }
        det *= a[c][c];
        let pivot = a[c].clone();
        for row in a.iter_mut().skip(c + 1) {
            let f = row[c] / pivot[c];
            for (x, y) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * y;
            }
        }
    }
    det
}

/// Angle between the directions of `a` and `b` (any non-zero lengths),
/// `2 atan2(|a' - b'|, |a' + b'|)` with `a'`, `b'` the normalised vectors:
/// accurate to rounding over all of `[0, pi]`.
pub fn angle(a: &[f64], b: &[f64]) -> f64 {
    let (a, b) = (unit(a), unit(b));
    let d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x - y).collect();
    let s: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
    2.0 * norm(&d).atan2(norm(&s))
}

/// Asserts `|a - b| <= tol`, printing both values, the tolerance and the
/// difference (and `ctx`) otherwise.
#[track_caller]
pub fn assert_approx(a: f64, b: f64, tol: f64, ctx: &str) {
    let diff = (a - b).abs();
    assert!(
        diff <= tol,
        "{ctx}\n  left:  {a:e}\n  right: {b:e}\n  tolerance: {tol:e}\n  difference: {diff:e}"
    );
}

/// Asserts that the directions of `a` and `b` differ by at most `tol`
/// radians (measured with [`angle`]), printing both vectors, the tolerance
/// and the angle (and `ctx`) otherwise. Returns the angle.
#[track_caller]
pub fn assert_same_direction(a: &[f64], b: &[f64], tol: f64, ctx: &str) -> f64 {
    assert_eq!(a.len(), b.len(), "{ctx}: lengths differ");
    let diff = angle(a, b);
    assert!(
        diff <= tol,
        "{ctx}\n  left:  {a:?}\n  right: {b:?}\n  tolerance: {tol:e} rad\n  difference: {diff:e} rad"
    );
    diff
}

/// Solves `a x = b` by Gaussian elimination with partial pivoting; `None`
/// when a pivot vanishes. `a` is given as rows.
pub fn solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = a
        .iter()
        .zip(b)
        .map(|(row, &bi)| {
            let mut r = row.clone();
            r.push(bi);
            r
        })
        .collect();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c] == 0.0 {
            return None;
        }
        m.swap(p, c);
        let pivot = m[c].clone();
        for (r, row) in m.iter_mut().enumerate() {
            if r != c {
                let f = row[c] / pivot[c];
                for (x, y) in row[c..].iter_mut().zip(&pivot[c..]) {
                    *x -= f * y;
                }
            }
        }
    }
    Some((0..n).map(|i| m[i][n] / m[i][i]).collect())
}
