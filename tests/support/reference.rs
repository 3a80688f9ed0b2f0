//! References in 192-bit arithmetic (`astro-float`), written independently
//! of `sphspline`.
//!
//! The average: Newton's method on `g(q) = sum_i w_i l_q(p_i) = 0`, falling
//! back to the A1 step `q <- exp_q(g)` whenever Newton fails to reduce
//! `|g|`, until `|g| < 1e-40` (or a stricter stop). Correctness rests only
//! on the stopping test on `g`; the Hessian just makes it fast (a wrong one
//! would slow it down, not change the answer).
//!
//! Curves and their derivatives: the B-spline basis of one knot span by the
//! Cox-de Boor triangle (Piegl & Tiller, algorithm A2.2) in 192 bits, the
//! average of the span's control points with those weights, and central
//! differences of that with `h = 1e-20`. The span's polynomial piece is
//! differentiated, so a difference at a knot gives the one-sided
//! derivative of the piece chosen. With 58 digits, the difference has a
//! truncation error of order `h^2 = 1e-40` and a rounding error of order
//! `1e-57 / h`, both far below `f64` rounding.
//! Higher derivatives ([`Reference::piece_derivatives`], up to the
//! fourth), the acceleration and the angular acceleration take central
//! differences of larger steps; their errors are stated there.

pub use astro_float::BigFloat;
use astro_float::{Consts, Radix, RoundingMode};

const P: usize = 192;
const RM: RoundingMode = RoundingMode::ToEven;

pub struct Reference {
    cc: Consts,
    pi: BigFloat,
    half_pi: BigFloat,
}

pub fn num(x: f64) -> BigFloat {
    BigFloat::from_f64(x, P)
}
fn add(a: &BigFloat, b: &BigFloat) -> BigFloat {
    a.add(b, P, RM)
}
fn sub(a: &BigFloat, b: &BigFloat) -> BigFloat {
    a.sub(b, P, RM)
}
fn mul(a: &BigFloat, b: &BigFloat) -> BigFloat {
    a.mul(b, P, RM)
}
fn div(a: &BigFloat, b: &BigFloat) -> BigFloat {
    a.div(b, P, RM)
}
fn dot(a: &[BigFloat], b: &[BigFloat]) -> BigFloat {
    a.iter()
        .zip(b)
        .fold(num(0.0), |s, (x, y)| add(&s, &mul(x, y)))
}
fn norm(a: &[BigFloat]) -> BigFloat {
    dot(a, a).sqrt(P, RM)
}
fn normalised(a: &[BigFloat]) -> Vec<BigFloat> {
    let l = norm(a);
    a.iter().map(|x| div(x, &l)).collect()
}
fn less(a: &BigFloat, b: &BigFloat) -> bool {
    a.cmp(b).expect("comparison of non-NaN numbers") < 0
}

impl Reference {
    pub fn new() -> Self {
        let mut cc = Consts::new().expect("astro-float constants cache");
        let pi = cc.pi(P, RM);
        let half_pi = div(&pi, &num(2.0));
        Reference { cc, pi, half_pi }
    }

    /// `atan2(y, x)` for `y >= 0`, in `[0, pi]`.
    fn atan2(&mut self, y: &BigFloat, x: &BigFloat) -> BigFloat {
        let ax = x.abs();
        if !less(&ax, y) {
            if x.is_zero() {
                return num(0.0);
            }
            let t = div(y, &ax).atan(P, RM, &mut self.cc);
            if x.is_positive() {
                t
            } else {
                sub(&self.pi, &t)
            }
        } else {
            sub(&self.half_pi, &div(x, y).atan(P, RM, &mut self.cc))
        }
    }

    /// Nearest `f64`, through a decimal string of ~58 digits.
    fn round_to_f64(&mut self, x: &BigFloat) -> f64 {
        let s = x.format(Radix::Dec, RM, &mut self.cc).expect("format");
        s.parse::<f64>()
            .unwrap_or_else(|e| panic!("cannot parse {s:?}: {e}"))
    }

    /// `exp_q(v)`, normalised.
    fn exp(&mut self, q: &[BigFloat], v: &[BigFloat]) -> Vec<BigFloat> {
        let a = norm(v);
        if a.is_zero() {
            return q.to_vec();
        }
        let c = a.cos(P, RM, &mut self.cc);
        let s = div(&a.sin(P, RM, &mut self.cc), &a);
        let out: Vec<BigFloat> = q
            .iter()
            .zip(v)
            .map(|(qk, vk)| add(&mul(&c, qk), &mul(&s, vk)))
            .collect();
        normalised(&out)
    }

    /// `g(q)` and `H + q q^T` (row-major), with
    /// `H = sum_i w_i [u_i u_i^T + theta_i cot theta_i (I - q q^T - u_i u_i^T)]`.
    fn eval(
        &mut self,
        pts: &[Vec<BigFloat>],
        ws: &[BigFloat],
        q: &[BigFloat],
    ) -> (Vec<BigFloat>, Vec<BigFloat>) {
        let n = q.len();
        let mut g = vec![num(0.0); n];
        let mut h = vec![num(0.0); n * n];
        let mut sum_tc = num(0.0);
        for (p, w) in pts.iter().zip(ws) {
            if w.is_zero() {
                continue;
            }
            let c = dot(p, q);
            let r: Vec<BigFloat> = p
                .iter()
                .zip(q)
                .map(|(pk, qk)| sub(pk, &mul(&c, qk)))
                .collect();
            let s2 = dot(&r, &r);
            if s2.is_zero() {
                sum_tc = add(&sum_tc, w);
                continue;
            }
            let s = s2.sqrt(P, RM);
            let theta = self.atan2(&s, &c);
            let f = div(&theta, &s);
            let wf = mul(w, &f);
            for k in 0..n {
                g[k] = add(&g[k], &mul(&wf, &r[k]));
            }
            let tc = mul(&c, &f);
            sum_tc = add(&sum_tc, &mul(w, &tc));
            let a = div(&mul(w, &sub(&num(1.0), &tc)), &s2);
            for i in 0..n {
                let ar = mul(&a, &r[i]);
                for j in 0..n {
                    h[i * n + j] = add(&h[i * n + j], &mul(&ar, &r[j]));
                }
            }
        }
        let one_minus = sub(&num(1.0), &sum_tc);
        for i in 0..n {
            for j in 0..n {
                h[i * n + j] = add(&h[i * n + j], &mul(&one_minus, &mul(&q[i], &q[j])));
            }
            h[i * n + i] = add(&h[i * n + i], &sum_tc);
        }
        (g, h)
    }

    /// Solves `h x = b` by Gaussian elimination with partial pivoting.
    fn solve(h: &[BigFloat], b: &[BigFloat]) -> Option<Vec<BigFloat>> {
        let n = b.len();
        let mut m: Vec<Vec<BigFloat>> = (0..n)
            .map(|i| {
                let mut row = h[i * n..(i + 1) * n].to_vec();
                row.push(b[i].clone());
                row
            })
            .collect();
        for c in 0..n {
            let p = (c..n).max_by(|&i, &j| m[i][c].abs().cmp(&m[j][c].abs()).unwrap().cmp(&0))?;
            if m[p][c].is_zero() {
                return None;
            }
            m.swap(p, c);
            let pivot = m[c].clone();
            for (r, row) in m.iter_mut().enumerate() {
                if r != c {
                    let f = div(&row[c], &pivot[c]);
                    for (x, y) in row[c..].iter_mut().zip(&pivot[c..]) {
                        *x = sub(x, &mul(&f, y));
                    }
                }
            }
        }
        Some((0..n).map(|i| div(&m[i][n], &m[i][i])).collect())
    }

    /// The spherical weighted average of the exact (normalised) inputs,
    /// rounded to `f64`, and the number of iterations it took.
    pub fn average(&mut self, points: &[Vec<f64>], weights: &[f64]) -> (Vec<f64>, usize) {
        self.average_from(points, weights, None)
    }

    /// [`Reference::average`] started from `start` (normalised) instead
    /// of the normalised Euclidean mean: for sets whose mean is far from
    /// the average, where Newton's method from the mean could end on
    /// another critical point.
    pub fn average_from(
        &mut self,
        points: &[Vec<f64>],
        weights: &[f64],
        start: Option<&[f64]>,
    ) -> (Vec<f64>, usize) {
        let pts: Vec<Vec<BigFloat>> = points.iter().map(|p| big_unit(p)).collect();
        let total = weights.iter().fold(num(0.0), |s, &w| add(&s, &num(w)));
        let ws: Vec<BigFloat> = weights.iter().map(|&w| div(&num(w), &total)).collect();
        let start = start.map(big_unit);
        let (q, it) = self
            .average_big(&pts, &ws, start.as_deref(), 1e-40)
            .unwrap_or_else(|| {
                panic!(
                    "high-precision reference did not converge: points {points:?} weights {weights:?}"
                )
            });
        (q.iter().map(|x| self.round_to_f64(x)).collect(), it)
    }

    /// The average of unit `pts` with weights `ws` (summing to 1; tiny
    /// negative ones are allowed, as a polynomial piece evaluated just
    /// outside its span has them), from `start` or the normalised mean,
    /// until `|g| < stop`; `None` if 500 iterations do not get there.
    pub fn average_big(
        &mut self,
        pts: &[Vec<BigFloat>],
        ws: &[BigFloat],
        start: Option<&[BigFloat]>,
        stop: f64,
    ) -> Option<(Vec<BigFloat>, usize)> {
        let n = pts[0].len();
        let mut q = match start {
            Some(s) => normalised(s),
            None => {
                let mut q = vec![num(0.0); n];
                for (p, w) in pts.iter().zip(ws) {
                    for k in 0..n {
                        q[k] = add(&q[k], &mul(w, &p[k]));
                    }
                }
                normalised(&q)
            }
        };
        let stop = num(stop);
        let (mut g, mut h) = self.eval(pts, ws, &q);
        let mut res = norm(&g);
        for it in 0..500 {
            if less(&res, &stop) {
                return Some((q, it));
            }
            let mut accepted = false;
            if let Some(mut d) = Self::solve(&h, &g) {
                let off = dot(&d, &q);
                for k in 0..n {
                    d[k] = sub(&d[k], &mul(&off, &q[k]));
                }
                let qn = self.exp(&q, &d);
                let (gn, hn) = self.eval(pts, ws, &qn);
                let rn = norm(&gn);
                if less(&rn, &res) {
                    (q, g, h, res) = (qn, gn, hn, rn);
                    accepted = true;
                }
            }
            if !accepted {
                q = self.exp(&q, &g);
                (g, h) = self.eval(pts, ws, &q);
                res = norm(&g);
            }
        }
        None
    }

    /// `s(t)` of the polynomial piece of knot span `span` (degree `k`,
    /// `knots[span] < knots[span + 1]`) of the curve on the sphere with
    /// control points `ctrl`, at any `t` (also just outside the span).
    pub fn curve_piece(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: &BigFloat,
        start: Option<&[BigFloat]>,
    ) -> Vec<BigFloat> {
        let n = basis_big(knots, k, span, t);
        let total = n.iter().fold(num(0.0), |s, w| add(&s, w));
        let ws: Vec<BigFloat> = n.iter().map(|w| div(w, &total)).collect();
        let pts: Vec<Vec<BigFloat>> = ctrl[span - k..=span].iter().map(|p| big_unit(p)).collect();
        self.average_big(&pts, &ws, start, 1e-50)
            .unwrap_or_else(|| panic!("reference curve at span {span} did not converge"))
            .0
    }

    /// `s(t)` on the piece of span `span`, rounded to `f64`.
    pub fn curve_point(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
    ) -> Vec<f64> {
        let q = self.curve_piece(ctrl, knots, k, span, &num(t), None);
        q.iter().map(|x| self.round_to_f64(x)).collect()
    }

    /// `(s(t + h) - s(t - h)) / 2h` and `s(t +- h)` on the piece of span
    /// `span`, `h = 1e-20`.
    fn central(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
    ) -> (Vec<BigFloat>, Vec<BigFloat>, Vec<BigFloat>) {
        let h = num(1e-20);
        let t = num(t);
        let plus = self.curve_piece(ctrl, knots, k, span, &add(&t, &h), None);
        let minus = self.curve_piece(ctrl, knots, k, span, &sub(&t, &h), Some(&plus));
        let two_h = mul(&num(2.0), &h);
        let d = plus
            .iter()
            .zip(&minus)
            .map(|(a, b)| div(&sub(a, b), &two_h))
            .collect();
        (d, plus, minus)
    }

    /// The velocity `s'(t)` of the piece of span `span`, rounded to `f64`.
    pub fn velocity(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
    ) -> Vec<f64> {
        let (d, _, _) = self.central(ctrl, knots, k, span, t);
        d.iter().map(|x| self.round_to_f64(x)).collect()
    }

    /// The space-frame angular velocity of the orientation curve with
    /// quaternion control points `[x, y, z, w]`: the vector part of
    /// `q(t + h) conj(q(t - h))`, divided by `h` (that quaternion turns
    /// by `2 h |omega|` about `omega`, to order `h^3`). No derivative
    /// formula enters.
    pub fn angular_velocity(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
    ) -> [f64; 3] {
        let (_, a, b) = self.central(ctrl, knots, k, span, t);
        // a conj(b): vector part bw av - aw bv - av x bv.
        let (av, aw, bv, bw) = (&a[..3], &a[3], &b[..3], &b[3]);
        let cross = [
            sub(&mul(&av[1], &bv[2]), &mul(&av[2], &bv[1])),
            sub(&mul(&av[2], &bv[0]), &mul(&av[0], &bv[2])),
            sub(&mul(&av[0], &bv[1]), &mul(&av[1], &bv[0])),
        ];
        let h = num(1e-20);
        let mut out = [0.0; 3];
        for i in 0..3 {
            let v = sub(&sub(&mul(bw, &av[i]), &mul(aw, &bv[i])), &cross[i]);
            out[i] = self.round_to_f64(&div(&v, &h));
        }
        out
    }

    /// The derivatives of orders `0..=order` (`order <= 5`) of the
    /// polynomial piece of span `span` at `t`, in 192 bits: central
    /// differences of step `h` on the piece at `t + j h` (`|j| <= 3`; the
    /// piece is continued past its span where `t` is at a knot, so at a
    /// knot this is the one-sided derivative of that side),
    ///
    /// ```text
    /// D1 = (f_1 - f_-1) / 2h             D2 = (f_1 - 2 f_0 + f_-1) / h^2
    /// D3 = (f_2 - 2 f_1 + 2 f_-1 - f_-2) / 2h^3
    /// D4 = (f_2 - 4 f_1 + 6 f_0 - 4 f_-1 + f_-2) / h^4
    /// D5 = (f_3 - 4 f_2 + 5 f_1 - 5 f_-1 + 4 f_-2 - f_-3) / 2h^5.
    /// ```
    ///
    /// `D_r` errs by truncation `c_r h^2 |s^(r+2)|` (`c_r = 1/6, 1/12, 1/4,
    /// 1/6, 1/3`) and by `2^r e / h^r` from an error `e` of the points (the
    /// averages are solved to `|g| < 1e-50`, so `e` is about `1e-50` or
    /// less). No derivative formula enters.
    #[allow(clippy::too_many_arguments)]
    pub fn piece_derivatives(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
        order: usize,
        h: f64,
    ) -> Vec<Vec<BigFloat>> {
        assert!(order <= 5, "differences up to the fifth derivative");
        let reach: i32 = match order {
            0..=2 => 1,
            3 | 4 => 2,
            _ => 3,
        };
        let (tb, hb) = (num(t), num(h));
        let f0 = self.curve_piece(ctrl, knots, k, span, &tb, None);
        // f[j + 3] = s(t + j h).
        let mut f: Vec<Vec<BigFloat>> = vec![Vec::new(); 7];
        for j in -reach..=reach {
            f[(j + 3) as usize] = if j == 0 {
                f0.clone()
            } else {
                let at = add(&tb, &mul(&num(j as f64), &hb));
                self.curve_piece(ctrl, knots, k, span, &at, Some(&f0))
            };
        }
        let stencils: [&[(i32, f64)]; 6] = [
            &[(0, 1.0)],
            &[(1, 0.5), (-1, -0.5)],
            &[(1, 1.0), (0, -2.0), (-1, 1.0)],
            &[(2, 0.5), (1, -1.0), (-1, 1.0), (-2, -0.5)],
            &[(2, 1.0), (1, -4.0), (0, 6.0), (-1, -4.0), (-2, 1.0)],
            &[
                (3, 0.5),
                (2, -2.0),
                (1, 2.5),
                (-1, -2.5),
                (-2, 2.0),
                (-3, -0.5),
            ],
        ];
        let n = f0.len();
        let mut hr = num(1.0);
        let mut out = Vec::with_capacity(order + 1);
        for (r, stencil) in stencils.iter().enumerate().take(order + 1) {
            let d: Vec<BigFloat> = (0..n)
                .map(|i| {
                    let sum = stencil.iter().fold(num(0.0), |acc, &(j, c)| {
                        add(&acc, &mul(&num(c), &f[(j + 3) as usize][i]))
                    });
                    div(&sum, &hr)
                })
                .collect();
            out.push(d);
            if r < order {
                hr = mul(&hr, &hb);
            }
        }
        out
    }

    /// `|a|`, rounded to `f64`.
    pub fn length(&mut self, a: &[BigFloat]) -> f64 {
        let l = norm(a);
        self.round_to_f64(&l)
    }

    /// `|a - b|`, rounded to `f64`.
    pub fn distance(&mut self, a: &[BigFloat], b: &[BigFloat]) -> f64 {
        let d: Vec<BigFloat> = a.iter().zip(b).map(|(x, y)| sub(x, y)).collect();
        self.length(&d)
    }

    /// `a`, each coordinate rounded to `f64`.
    pub fn rounded(&mut self, a: &[BigFloat]) -> Vec<f64> {
        a.iter().map(|x| self.round_to_f64(x)).collect()
    }

    /// The acceleration `s''(t)` of the piece of span `span`: the central
    /// second difference `(s(t + h) - 2 s(t) + s(t - h)) / h^2` with `h =
    /// 1e-12` ([`Reference::piece_derivatives`]: truncation `1e-24 |s^(4)| /
    /// 12`, rounding about `4e-50 / 1e-24`, both far below `f64` rounding),
    /// rounded to `f64`.
    pub fn acceleration(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
    ) -> Vec<f64> {
        let d = self.piece_derivatives(ctrl, knots, k, span, t, 2, 1e-12);
        self.rounded(&d[2])
    }

    /// The angular acceleration of the orientation curve with quaternion
    /// control points `[x, y, z, w]` on the piece of span `span`, in the
    /// space frame (`body` false) or the body frame, from the orientations
    /// alone: with `r(a)` the rotation vector of the unit quaternion `a`
    /// (`2 atan2(|vec a|, a_w)` along `vec a`),
    ///
    /// ```text
    /// space: (r(q(t + h) conj q(t)) - r(q(t) conj q(t - h))) / h^2
    /// body:  (r(conj q(t) q(t + h)) - r(conj q(t - h) q(t))) / h^2
    /// ```
    ///
    /// with `h = 1e-12`. Each rotation vector is `h w + h^2 w' / 2 + h^3
    /// c_3 + O(h^4)` (the second's series is the first's at `-h`, negated),
    /// so the difference is `h^2 w' + O(h^4)`: a central second difference
    /// of the orientation, truncation about `1e-24`, rounding about `1e-50 /
    /// 1e-24`. No derivative formula enters.
    pub fn angular_acceleration(
        &mut self,
        ctrl: &[Vec<f64>],
        knots: &[f64],
        k: usize,
        span: usize,
        t: f64,
        body: bool,
    ) -> [f64; 3] {
        let h = num(1e-12);
        let tb = num(t);
        let q0 = self.curve_piece(ctrl, knots, k, span, &tb, None);
        let qp = self.curve_piece(ctrl, knots, k, span, &add(&tb, &h), Some(&q0));
        let qm = self.curve_piece(ctrl, knots, k, span, &sub(&tb, &h), Some(&q0));
        let (plus, minus) = if body {
            (quat_mul(&conj(&q0), &qp), quat_mul(&conj(&qm), &q0))
        } else {
            (quat_mul(&qp, &conj(&q0)), quat_mul(&q0, &conj(&qm)))
        };
        let (rp, rm) = (self.rotation_vector(&plus), self.rotation_vector(&minus));
        let h2 = mul(&h, &h);
        let mut out = [0.0; 3];
        for i in 0..3 {
            out[i] = self.round_to_f64(&div(&sub(&rp[i], &rm[i]), &h2));
        }
        out
    }

    /// The rotation vector `2 atan2(|v|, w) v / |v|` of the unit quaternion
    /// `[v, w]` (`w > 0` here: the rotations are near the identity).
    fn rotation_vector(&mut self, a: &[BigFloat]) -> Vec<BigFloat> {
        let v = &a[..3];
        let l = norm(v);
        if l.is_zero() {
            return vec![num(0.0); 3];
        }
        let angle = mul(&num(2.0), &self.atan2(&l, &a[3]));
        v.iter().map(|x| div(&mul(&angle, x), &l)).collect()
    }
}

/// The quaternion product `a b` of `[x, y, z, w]` quaternions:
/// `(a_w b_v + b_w a_v + a_v x b_v, a_w b_w - a_v . b_v)`.
fn quat_mul(a: &[BigFloat], b: &[BigFloat]) -> Vec<BigFloat> {
    let (av, aw, bv, bw) = (&a[..3], &a[3], &b[..3], &b[3]);
    let cross = [
        sub(&mul(&av[1], &bv[2]), &mul(&av[2], &bv[1])),
        sub(&mul(&av[2], &bv[0]), &mul(&av[0], &bv[2])),
        sub(&mul(&av[0], &bv[1]), &mul(&av[1], &bv[0])),
    ];
    let mut out: Vec<BigFloat> = (0..3)
        .map(|i| add(&add(&mul(aw, &bv[i]), &mul(bw, &av[i])), &cross[i]))
        .collect();
    out.push(sub(&mul(aw, bw), &dot(av, bv)));
    out
}

/// The conjugate `[-v, w]` of the quaternion `[v, w]`.
fn conj(a: &[BigFloat]) -> Vec<BigFloat> {
    let mut out: Vec<BigFloat> = a[..3].iter().map(|x| x.neg()).collect();
    out.push(a[3].clone());
    out
}

/// `p / |p|` in 192 bits.
pub fn big_unit(p: &[f64]) -> Vec<BigFloat> {
    normalised(&p.iter().map(|&x| num(x)).collect::<Vec<_>>())
}

/// The `k + 1` B-spline basis functions `N_(span-k..=span)` of degree
/// `k` at `t`, by the Cox-de Boor triangle of span `span` (Piegl &
/// Tiller, algorithm A2.2), in 192 bits.
pub fn basis_big(knots: &[f64], k: usize, span: usize, t: &BigFloat) -> Vec<BigFloat> {
    let u = |i: usize| num(knots[i]);
    let mut n = vec![num(1.0)];
    let mut left = vec![num(0.0); k + 1];
    let mut right = vec![num(0.0); k + 1];
    for j in 1..=k {
        left[j] = sub(t, &u(span + 1 - j));
        right[j] = sub(&u(span + j), t);
        let mut saved = num(0.0);
        let mut next = Vec::with_capacity(j + 1);
        for r in 0..j {
            let temp = div(&n[r], &add(&right[r + 1], &left[j - r]));
            next.push(add(&saved, &mul(&right[r + 1], &temp)));
            saved = mul(&left[j - r], &temp);
        }
        next.push(saved);
        n = next;
    }
    n
}
