//! Geometry of the unit sphere `S^d` in `R^(d+1)`: angles, the log and exp
//! maps and their derivatives, the tangent projection and tangent bases,
//! slerp. Every solver of the crate (averages, interpolation, fitting)
//! takes these maps from here.
//!
//! Points are slices of `d + 1` coordinates and are assumed to be unit
//! vectors unless a function says otherwise. Angles are in radians.
//!
//! Angles are computed as `atan2(|p - (p.q) q|, p.q)`, never with `acos`,
//! whose derivative is infinite at 0 and pi and so loses half the digits there.

use crate::dim::Dim;

/// Dot product `a . b`.
#[inline(always)]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Euclidean length `|a|`.
#[inline(always)]
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Scales `a` to unit length in place and returns its former length.
///
/// A zero (or subnormal-length) vector is left as it is; the caller decides
/// what that means (the input checks turn it into [`crate::Error::ZeroVector`]).
#[inline(always)]
pub fn normalize(a: &mut [f64]) -> f64 {
    let len = norm(a);
    if len > 0.0 && len.is_finite() {
        let inv = 1.0 / len;
        a.iter_mut().for_each(|x| *x *= inv);
    }
    len
}

/// Geodesic distance between unit vectors `p` and `q`, in `[0, pi]`:
/// `atan2(|p - (p.q) q|, p.q)`.
#[inline(always)]
pub fn angle(p: &[f64], q: &[f64]) -> f64 {
    let c = dot(p, q);
    let s2: f64 = p
        .iter()
        .zip(q)
        .map(|(pk, qk)| {
            let r = pk - c * qk;
            r * r
        })
        .sum();
    s2.sqrt().atan2(c)
}

/// `atan2(s, c)` for `s >= 0` (an angle in `[0, pi]` from its sine and
/// cosine, up to a common positive factor), without the library call.
///
/// The algorithm and coefficients are fdlibm's (`s_atan.c` and `e_atan2.c`,
/// Sun Microsystems 1993; "Permission to use, copy, modify, and distribute
/// this software is freely granted, provided that this notice is
/// preserved"): `x = s / |c|` is reduced to `|x| < 7/16` around one of
/// `0, 1/2, 1, 3/2, inf`, whose arctangents are stored in two parts, and
/// a degree-22 odd polynomial does the rest; the error is below 1 ulp. The
/// library's `atan2` (glibc's, correctly rounded in practice) costs three
/// times as much through its wrappers; the averages call it once per
/// point at their first evaluation. Unit tests compare the two.
#[inline]
#[allow(clippy::excessive_precision)]
pub(crate) fn atan2_nonneg(s: f64, c: f64) -> f64 {
    const PI_LO: f64 = 1.224_646_799_147_353_177_2e-16;
    if !(s > 0.0) {
        // 0, pi, or NaN: rare, exact in the library.
        return s.atan2(c);
    }
    if c > 0.0 {
        atan_nonneg(s / c)
    } else if c < 0.0 {
        std::f64::consts::PI - (atan_nonneg(s / -c) - PI_LO)
    } else {
        // c == 0 (pi / 2) or NaN.
        s.atan2(c)
    }
}

/// `atan(x)` for `x >= 0` (fdlibm's `s_atan.c`, see [`atan2_nonneg`]).
#[inline(always)]
// fdlibm's constants as fdlibm writes them, to be checked digit for digit.
#[allow(clippy::excessive_precision, clippy::approx_constant)]
fn atan_nonneg(x: f64) -> f64 {
    const ATAN_HI: [f64; 4] = [
        4.63647609000806093515e-01,
        7.85398163397448278999e-01,
        9.82793723247329054082e-01,
        1.57079632679489655800e+00,
    ];
    const ATAN_LO: [f64; 4] = [
        2.26987774529616870924e-17,
        3.06161699786838301793e-17,
        1.39033110312309984516e-17,
        6.12323399573676603587e-17,
    ];
    const AT: [f64; 11] = [
        3.33333333333329318027e-01,
        -1.99999999998764832476e-01,
        1.42857142725034663711e-01,
        -1.11111104054623557880e-01,
        9.09088713343650656196e-02,
        -7.69187620504482999495e-02,
        6.66107313738753120669e-02,
        -5.83357013379057348645e-02,
        4.97687799461593236017e-02,
        -3.65315727442169155270e-02,
        1.62858201153657823623e-02,
    ];
    let (id, x) = if x < 0.4375 {
        if x < 7.450_580_596_923_828e-9 {
            // 2^-27: atan x = x to rounding.
            return x;
        }
        (4, x)
    } else if x < 0.6875 {
        (0, (2.0 * x - 1.0) / (2.0 + x))
    } else if x < 1.1875 {
        (1, (x - 1.0) / (x + 1.0))
    } else if x < 2.4375 {
        (2, (x - 1.5) / (1.0 + 1.5 * x))
    } else if x < 7.378_697_629_483_821e19 {
        // 2^66
        (3, -1.0 / x)
    } else {
        // Also x = inf; NaN cannot reach here (s > 0, c != 0).
        return ATAN_HI[3] + ATAN_LO[3];
    };
    let z = x * x;
    let w = z * z;
    let s1 = z * (AT[0] + w * (AT[2] + w * (AT[4] + w * (AT[6] + w * (AT[8] + w * AT[10])))));
    let s2 = w * (AT[1] + w * (AT[3] + w * (AT[5] + w * (AT[7] + w * AT[9]))));
    if id == 4 {
        x - x * (s1 + s2)
    } else {
        ATAN_HI[id] - ((x * (s1 + s2) - ATAN_LO[id]) - x)
    }
}

/// Angle between two vectors of any length, `2 atan2(|a - b|, |a + b|)` after
/// normalising both: accurate to rounding over all of `[0, pi]`.
///
/// This is the measure of error used in the tests and in GPU/CPU validation.
pub fn angle_between(a: &[f64], b: &[f64]) -> f64 {
    let (na, nb) = (norm(a), norm(b));
    let (mut d2, mut s2) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (x / na, y / nb);
        d2 += (x - y) * (x - y);
        s2 += (x + y) * (x + y);
    }
    2.0 * d2.sqrt().atan2(s2.sqrt())
}

/// Log map (inverse exponential map) at `q`: writes into `out` the tangent
/// vector at `q` that points towards `p` with length `theta(p, q)`,
/// `l_q(p) = theta / sin(theta) * (p - (p.q) q)`.
///
/// Undefined at `p = -q`, where every direction is a shortest path; there it
/// writes the zero vector.
pub fn log_map(q: &[f64], p: &[f64], out: &mut [f64]) {
    log_map_by(q, p, out, f64::atan2);
}

/// [`log_map`] on `D`'s length (so that its loops unroll) with the crate's
/// `atan2_nonneg` (within 1 ulp of the library's `atan2`, a third of its
/// cost) in place of the library's; returns `|out| = theta(p, q)`. For the
/// solvers' residuals, evaluated at every point of every iteration.
#[inline(always)]
pub(crate) fn log_map_fast<D: Dim>(d: D, q: &[f64], p: &[f64], out: &mut [f64]) -> f64 {
    let n = d.n();
    let out = &mut out[..n];
    log_map_by(&q[..n], &p[..n], out, atan2_nonneg);
    norm(out)
}

/// [`log_map`] with the angle `atan2(s, c)` computed by `atan2`.
#[inline(always)]
fn log_map_by(q: &[f64], p: &[f64], out: &mut [f64], atan2: impl Fn(f64, f64) -> f64) {
    let c = dot(p, q);
    for ((o, pk), qk) in out.iter_mut().zip(p).zip(q) {
        *o = pk - c * qk;
    }
    let s = norm(out);
    let f = theta_over_sin(s, c, atan2);
    out.iter_mut().for_each(|o| *o *= f);
}

/// `theta / sin(theta)` for `theta = atan2(s, c)` (computed by `atan2`),
/// given `s = sin(theta)` and `c = cos(theta)` up to a common positive
/// factor. It is 1 at `s = 0, c > 0` and, as a convention, 0 at the
/// antipode `s = 0, c <= 0` (where the log map has no direction).
#[inline(always)]
fn theta_over_sin(s: f64, c: f64, atan2: impl Fn(f64, f64) -> f64) -> f64 {
    if s > 0.0 {
        atan2(s, c) / s * (s * s + c * c).sqrt()
    } else if c > 0.0 {
        1.0
    } else {
        0.0
    }
}

/// The angle from a base point `q` to a unit vector `p`, with its sine and
/// cosine (`s = |p - (p.q) q|`, `c = p.q`): what the log map at `q` and its
/// derivatives are made of. The averages keep one per point from one
/// evaluation to the next.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Angle {
    /// The angle, radians.
    pub theta: f64,
    /// Its sine, `|p - (p.q) q|`.
    pub s: f64,
    /// Its cosine, `p.q`.
    pub c: f64,
}

impl Angle {
    /// `(theta cot(theta), theta / sin(theta))`, the gains of the log map's
    /// derivatives across the geodesic; `(1, 1)` at `theta = 0`.
    #[inline(always)]
    pub(crate) fn gains(&self) -> (f64, f64) {
        if self.s > 0.0 {
            (self.theta * self.c / self.s, self.theta / self.s)
        } else {
            (1.0, 1.0)
        }
    }
}

/// The angle from `q` to `p` (unit vectors, the library's `atan2`) and in
/// `u` the unit direction at `q` towards `p`, `(p - (p.q) q) / sin(theta)`
/// (zero when `p = q`).
#[inline(always)]
pub(crate) fn direction(q: &[f64], p: &[f64], u: &mut [f64]) -> Angle {
    let c = dot(q, p);
    u.iter_mut()
        .zip(p.iter().zip(q))
        .for_each(|(o, (pk, qk))| *o = pk - c * qk);
    let s = norm(u);
    if s > 0.0 {
        u.iter_mut().for_each(|x| *x /= s);
    }
    Angle {
        theta: s.atan2(c),
        s,
        c,
    }
}

/// Removes from `v` its component along the unit vector `q`: the
/// projection `v - (v.q) q` onto the tangent plane at `q`.
#[inline(always)]
pub(crate) fn project_tangent(v: &mut [f64], q: &[f64]) {
    let off = dot(v, q);
    v.iter_mut().zip(q).for_each(|(x, qk)| *x -= off * qk);
}

/// An orthonormal basis of the tangent plane at the unit vector `p`, written
/// as `n - 1` columns of `n` entries into `out` (`out[c * n + a]`): the
/// columns of the Householder reflection taking `p` to a coordinate axis,
/// less that axis.
pub(crate) fn tangent_basis(p: &[f64], out: &mut [f64]) {
    let n = p.len();
    let i = (0..n)
        .max_by(|&a, &b| p[a].abs().total_cmp(&p[b].abs()))
        .unwrap_or(0);
    let sign = if p[i] >= 0.0 { 1.0 } else { -1.0 };
    let mut v = p.to_vec();
    v[i] += sign;
    let vv = 2.0 * (1.0 + p[i].abs());
    for (c, l) in (0..n).filter(|&l| l != i).enumerate() {
        for a in 0..n {
            let e = if a == l { 1.0 } else { 0.0 };
            out[c * n + a] = e - 2.0 * v[a] * v[l] / vv;
        }
    }
}

/// The derivatives of the log map `l_s(p)` (the tangent vector at `s`
/// towards `p`, of length `theta = theta(s, p)`).
///
/// With `u` the unit direction at `s` towards `p` and `u_p = cos(theta) u -
/// sin(theta) s` the same geodesic's direction at `p`:
///
/// ```text
/// d l_s(p) / dp = D = u u_p^T + theta / sin(theta) (I - u_p u_p^T - p p^T)
/// ```
///
/// on tangent vectors at `p` (`1` along the geodesic, carrying `p`'s
/// outward direction to `s`'s, `theta / sin(theta)` across it), and minus
/// the covariant derivative in the base point,
///
/// ```text
/// -nabla_s l_s(p) = K = u u^T + theta cot(theta) (I - s s^T - u u^T)
/// ```
///
/// on tangent vectors at `s` (see [`log_base_derivative_apply`]). `D` is
/// written out as an ambient `(d+1) x (d+1)` matrix by this function and
/// applied to tangent columns by [`log_derivative_apply`]; both from the
/// same `u`, `u_p` and gain.
///
/// This one adds `w D` to `out` (row-major, `D`'s length), for `angle` the
/// angle from `s` to `p` with its sine and cosine, already at hand.
#[inline(always)]
pub(crate) fn log_derivative_add<D: Dim>(
    d: D,
    s: &[f64],
    p: &[f64],
    angle: &Angle,
    w: f64,
    out: &mut [f64],
) {
    let n = d.n();
    let out = &mut out[..n * n];
    let (s, p) = (&s[..n], &p[..n]);
    let (theta, sn, c) = (angle.theta, angle.s, angle.c);
    let gain = if sn > 0.0 { theta / sn } else { 1.0 };
    let wg = w * gain;
    for a in 0..n {
        for b in 0..n {
            out[a * n + b] += wg * ((a == b) as u8 as f64 - p[a] * p[b]);
        }
    }
    if sn > 1e-300 {
        let mut u = d.vector();
        let u = &mut u.as_mut()[..n];
        let mut up = d.vector();
        let up = &mut up.as_mut()[..n];
        let inv = 1.0 / sn;
        for a in 0..n {
            u[a] = (p[a] - c * s[a]) * inv;
            up[a] = c * u[a] - sn * s[a];
        }
        for a in 0..n {
            let (wu, wgu) = (w * u[a], wg * up[a]);
            for b in 0..n {
                out[a * n + b] += wu * up[b] - wgu * up[b];
            }
        }
    }
}

/// `out = scale D B`: the derivative `D` of `l_s(p)` with respect to `p`
/// (see [`log_derivative_add`]) applied to the `n - 1` tangent columns `b`
/// at `p` (`b[col * n + x]`), given the unit direction `u` at `s` towards
/// `p` and `angle` (from [`direction`]). `b` is tangent, so `D b = u a^T +
/// gain (b - u_p a^T)` with `a = b^T u_p`.
#[inline(always)]
pub(crate) fn log_derivative_apply(
    s: &[f64],
    u: &[f64],
    angle: &Angle,
    b: &[f64],
    scale: f64,
    out: &mut [f64],
) {
    let n = s.len();
    let (sn, c) = (angle.s, angle.c);
    let (_, gain) = angle.gains();
    for col in 0..n - 1 {
        let bc = &b[col * n..(col + 1) * n];
        let mut a = 0.0;
        for x in 0..n {
            a += bc[x] * (c * u[x] - sn * s[x]);
        }
        for x in 0..n {
            let up = c * u[x] - sn * s[x];
            out[col * n + x] = scale * (u[x] * a + gain * (bc[x] - up * a));
        }
    }
}

/// `v <- K v` in place for tangent columns `v` at the base point `s` (each
/// of `u`'s length), `K = u u^T + cc (I - u u^T)` on the tangent plane with
/// `cc = theta cot(theta)`: minus the covariant derivative of `l_s(p)` with
/// respect to `s` (see [`log_derivative_add`]), `u` the unit direction at
/// `s` towards `p`.
#[inline(always)]
pub(crate) fn log_base_derivative_apply(u: &[f64], cc: f64, v: &mut [f64]) {
    let n = u.len();
    for col in v.chunks_exact_mut(n) {
        let a = dot(u, col);
        col.iter_mut()
            .zip(u)
            .for_each(|(x, uk)| *x = cc * *x + (1.0 - cc) * uk * a);
    }
}

/// Exponential map at `q`: writes into `out` the point reached by walking
/// from `q` along the tangent vector `v` for `|v|` radians,
/// `exp_q(v) = cos|v| q + sin|v| / |v| v`, renormalised (rounding drifts off
/// the sphere). `v` must be tangent at `q` (`v . q = 0`).
///
/// Always inlined: in the averages' iteration the lengths are then
/// compile-time constants and the loops unroll (as a call it cost about
/// 200 instructions a step of a 4-point average on `S^2`).
#[inline(always)]
pub fn exp_map(q: &[f64], v: &[f64], out: &mut [f64]) {
    let (cos_a, sinc_a) = cos_sinc(norm(v));
    for ((o, qk), vk) in out.iter_mut().zip(q).zip(v) {
        *o = cos_a * qk + sinc_a * vk;
    }
    normalize(out);
}

/// [`exp_map`] in place, `p <- exp_p(v)`, given `len = |v|` (already at
/// hand), renormalised by dividing by the norm: the solvers' moves of their
/// control points, which have always divided (where [`exp_map`], the
/// averages' step, multiplies by the inverse). The two differ in the last
/// bit at most; each keeps the results its tests measured.
#[inline(always)]
pub(crate) fn exp_map_in_place(p: &mut [f64], v: &[f64], len: f64) {
    let (cos_a, sinc_a) = cos_sinc(len);
    p.iter_mut()
        .zip(v)
        .for_each(|(pk, vk)| *pk = cos_a * *pk + sinc_a * vk);
    let l = norm(p);
    p.iter_mut().for_each(|x| *x /= l);
}

/// Moves each point `p_j` of `points` (flat, unit, `D`'s length each) by
/// `alpha` times its correction `step_j`, projected onto `p_j`'s tangent
/// plane, along the great circle: `p_j <- exp_(p_j)(alpha (x_j - (x_j.p_j)
/// p_j))`. Returns the longest move (radians). The solvers' update of
/// their control points.
pub(crate) fn exp_step_all<D: Dim>(d: D, points: &mut [f64], step: &[f64], alpha: f64) -> f64 {
    let n = d.n();
    let mut e = d.vector();
    let e = &mut e.as_mut()[..n];
    let mut longest = 0.0f64;
    for (p, x) in points.chunks_exact_mut(n).zip(step.chunks_exact(n)) {
        let (p, x) = (&mut p[..n], &x[..n]);
        let off = alpha * dot(x, p);
        e.iter_mut()
            .zip(x.iter().zip(p.iter()))
            .for_each(|(ek, (xk, pk))| *ek = alpha * xk - off * pk);
        let a = norm(e);
        longest = longest.max(a);
        exp_map_in_place(p, e, a);
    }
    longest
}

/// `(cos a, sin a / a)`, with Taylor series for tiny `a` where the quotient
/// would lose digits (the series error is below `a^6 / 720 < 1e-27` there).
#[inline(always)]
pub(crate) fn cos_sinc(a: f64) -> (f64, f64) {
    if a < 1e-4 {
        let a2 = a * a;
        (
            1.0 - a2 * (0.5 - a2 / 24.0),
            1.0 - a2 * (1.0 / 6.0 - a2 / 120.0),
        )
    } else {
        let (s, c) = a.sin_cos();
        (c, s / a)
    }
}

/// Spherical linear interpolation (Shoemake): the point a fraction `t` of the
/// way along the shorter great-circle arc from unit vector `a` to unit vector
/// `b`, written into `out`. This is the closed form of the two-point spherical
/// average with weights `1 - t` and `t`.
///
/// When `a = -b` the arc is not unique and `out` is left unchanged; the
/// function returns `false` then and `true` otherwise.
pub fn slerp(a: &[f64], b: &[f64], t: f64, out: &mut [f64]) -> bool {
    let theta = angle(a, b);
    let s = theta.sin();
    if theta == 0.0 {
        out.copy_from_slice(a);
        return true;
    }
    if s <= 0.0 || theta >= std::f64::consts::PI {
        return false;
    }
    let (wa, wb) = (((1.0 - t) * theta).sin() / s, (t * theta).sin() / s);
    for ((o, ak), bk) in out.iter_mut().zip(a).zip(b) {
        *o = wa * ak + wb * bk;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn atan2_nonneg_is_within_one_ulp_of_the_library() {
        // Angles across [0, pi] (dense near the reduction boundaries
        // atan x = 7/16, 11/16, 19/16, 39/16 and near 0 and pi), from
        // sines and cosines of several common scales.
        let mut worst = 0.0f64;
        let mut check = |s: f64, c: f64| {
            let (got, want) = (atan2_nonneg(s, c), s.atan2(c));
            // One unit in the last place of the library's result.
            let ulp = f64::from_bits(want.to_bits() + 1) - want;
            let err = (got - want).abs() / ulp;
            assert!(
                err <= 1.0,
                "atan2({s:e}, {c:e}): {got:e} vs {want:e}, {err} ulp"
            );
            worst = worst.max(err);
        };
        for i in 0..=200_000 {
            let t = PI * i as f64 / 200_000.0;
            for scale in [1.0, 3.7e-3, 2.1e5] {
                check(scale * t.sin(), scale * t.cos());
            }
        }
        for x in [0.4375f64, 0.6875, 1.1875, 2.4375] {
            for k in -50..=50 {
                let x = x * (1.0 + k as f64 * 1e-15);
                check(x, 1.0);
                check(x, -1.0);
            }
        }
        for e in [1e-300, 1e-30, 1e-12, 7.45e-9, 7.46e-9, 1e-5] {
            check(e, 1.0);
            check(e, -1.0);
            check(1.0, e);
            check(1.0, -e);
        }
        assert_eq!(atan2_nonneg(0.0, 1.0), 0.0);
        assert_eq!(atan2_nonneg(0.0, -1.0), PI);
        assert_eq!(atan2_nonneg(1.0, 0.0), FRAC_PI_2);
        assert!(atan2_nonneg(f64::NAN, 1.0).is_nan() && atan2_nonneg(1.0, f64::NAN).is_nan());
        eprintln!("worst {worst} ulp");
    }

    #[test]
    fn angle_is_accurate_near_zero_and_pi() {
        let e = 1e-9f64;
        let p = [e.cos(), e.sin(), 0.0];
        assert!((angle(&p, &[1.0, 0.0, 0.0]) - e).abs() < 1e-24);
        let p = [-(e.cos()), e.sin(), 0.0];
        assert!((angle(&p, &[1.0, 0.0, 0.0]) - (PI - e)).abs() < 4e-16);
        assert!((angle_between(&[2.0, 0.0], &[0.0, 3.0]) - FRAC_PI_2).abs() < 1e-16);
    }

    #[test]
    fn exp_inverts_log() {
        let q = [0.0, 0.0, 1.0];
        let mut p = [0.3, -0.5, 0.2];
        normalize(&mut p);
        let mut v = [0.0; 3];
        log_map(&q, &p, &mut v);
        assert!((norm(&v) - angle(&p, &q)).abs() < 1e-15);
        let mut back = [0.0; 3];
        exp_map(&q, &v, &mut back);
        assert!(angle_between(&back, &p) < 1e-15);
    }

    #[test]
    fn log_at_antipode_is_zero() {
        let mut v = [1.0; 3];
        log_map(&[0.0, 0.0, 1.0], &[0.0, 0.0, -1.0], &mut v);
        assert_eq!(v, [0.0; 3]);
    }

    #[test]
    fn cos_sinc_series_matches_libm_at_the_switch() {
        for a in [0.99e-4, 1.01e-4] {
            let (c, s) = cos_sinc(a);
            // Within 3 ulps of libm's own (1-ulp) values.
            assert!((c - a.cos()).abs() <= 3.0 * f64::EPSILON);
            assert!((s - a.sin() / a).abs() <= 3.0 * f64::EPSILON);
        }
    }

    #[test]
    fn slerp_midpoint_of_quarter_circle() {
        let mut out = [0.0; 2];
        assert!(slerp(&[1.0, 0.0], &[0.0, 1.0], 0.5, &mut out));
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((out[0] - h).abs() < 4e-16 && (out[1] - h).abs() < 4e-16);
        assert!(!slerp(&[1.0, 0.0], &[-1.0, 0.0], 0.5, &mut out));
    }

    use rand::{Rng, SeedableRng};

    #[test]
    fn tangent_basis_is_orthonormal_and_tangent() {
        for p in [[0.0, 0.0, 1.0], [0.6, -0.8, 0.0], [-0.48, 0.6, -0.64]] {
            let mut b = [0.0; 6];
            tangent_basis(&p, &mut b);
            for c in 0..2 {
                let bc = &b[c * 3..c * 3 + 3];
                assert!(dot(bc, &p).abs() < 1e-15);
                assert!((norm(bc) - 1.0).abs() < 1e-15);
            }
            assert!(dot(&b[0..3], &b[3..6]).abs() < 1e-15);
        }
    }

    /// A random unit vector of `n` coordinates.
    fn unit(g: &mut impl rand::Rng, n: usize) -> Vec<f64> {
        let mut v: Vec<f64> = (0..n).map(|_| g.random_range(-1.0..1.0)).collect();
        normalize(&mut v);
        v
    }

    /// `(l_s(p_+) - l_s(p_-)) / 2h` along the tangent direction `v` at
    /// `p`, `p_(+-) = exp_p(+-h v)`: the directional derivative of the log
    /// map in its argument, by central differences (error `O(h^2)`).
    fn log_difference_in_p(s: &[f64], p: &[f64], v: &[f64], h: f64) -> Vec<f64> {
        let n = s.len();
        let (mut pp, mut pm, mut lp, mut lm) =
            (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let hv: Vec<f64> = v.iter().map(|x| h * x).collect();
        let mhv: Vec<f64> = v.iter().map(|x| -h * x).collect();
        exp_map(p, &hv, &mut pp);
        exp_map(p, &mhv, &mut pm);
        log_map(s, &pp, &mut lp);
        log_map(s, &pm, &mut lm);
        lp.iter()
            .zip(&lm)
            .map(|(a, b)| (a - b) / (2.0 * h))
            .collect()
    }

    #[test]
    fn log_derivatives_match_finite_differences() {
        let mut g = rand::rngs::StdRng::seed_from_u64(22);
        for n in 2..=6 {
            for _ in 0..40 {
                let s = unit(&mut g, n);
                let mut p = unit(&mut g, n);
                // Keep p within 2.5 rad of s (the maps' derivatives blow up
                // towards the antipode, and so do the differences' errors).
                if angle(&s, &p) > 2.5 {
                    p.iter_mut().zip(&s).for_each(|(x, y)| *x += 2.0 * y);
                    normalize(&mut p);
                }
                let mut v = unit(&mut g, n);
                project_tangent(&mut v, &p);
                normalize(&mut v);
                let h = 1e-5;
                let want = log_difference_in_p(&s, &p, &v, h);
                let tol = 1e-8;
                // D as a matrix (log_derivative_add, twice: w = 0.25 + 0.75).
                let mut u = vec![0.0; n];
                let a = direction(&s, &p, &mut u);
                let mut m = vec![0.0; n * n];
                log_derivative_add(crate::dim::Dyn(n), &s, &p, &a, 0.25, &mut m);
                log_derivative_add(crate::dim::Dyn(n), &s, &p, &a, 0.75, &mut m);
                let got: Vec<f64> = (0..n).map(|r| dot(&m[r * n..(r + 1) * n], &v)).collect();
                for (x, y) in got.iter().zip(&want) {
                    assert!((x - y).abs() < tol, "D v: {got:?} vs {want:?}");
                }
                // D applied to tangent columns: a basis at p, scaled by 2.
                let mut b = vec![0.0; n * (n - 1)];
                tangent_basis(&p, &mut b);
                let mut db = vec![0.0; n * (n - 1)];
                log_derivative_apply(&s, &u, &a, &b, 2.0, &mut db);
                for col in 0..n - 1 {
                    let bc = &b[col * n..(col + 1) * n];
                    let want = log_difference_in_p(&s, &p, bc, h);
                    for x in 0..n {
                        let got = db[col * n + x];
                        assert!(
                            (got - 2.0 * want[x]).abs() < 2.0 * tol,
                            "D b: {got} vs {}",
                            2.0 * want[x]
                        );
                    }
                }
                // K: minus the covariant derivative in the base point, the
                // tangent part at s of d/dt l_(exp_s(t w))(p) (the induced
                // connection of the sphere in R^n).
                let mut w = unit(&mut g, n);
                project_tangent(&mut w, &s);
                normalize(&mut w);
                let mut lpm = Vec::new();
                for sign in [1.0, -1.0] {
                    let hw: Vec<f64> = w.iter().map(|x| sign * h * x).collect();
                    let mut moved = vec![0.0; n];
                    exp_map(&s, &hw, &mut moved);
                    let mut l = vec![0.0; n];
                    log_map(&moved, &p, &mut l);
                    lpm.push(l);
                }
                let mut cov: Vec<f64> = (0..n)
                    .map(|q| (lpm[0][q] - lpm[1][q]) / (2.0 * h))
                    .collect();
                project_tangent(&mut cov, &s);
                let mut kw = w.clone();
                log_base_derivative_apply(&u, a.gains().0, &mut kw);
                for (x, y) in kw.iter().zip(&cov) {
                    assert!((x + y).abs() < tol, "K w: {kw:?} vs -{cov:?}");
                }
            }
        }
    }

    #[test]
    fn log_map_fast_is_the_log_map_to_an_ulp_or_two() {
        let mut g = rand::rngs::StdRng::seed_from_u64(23);
        for _ in 0..1000 {
            let (q, p) = (unit(&mut g, 4), unit(&mut g, 4));
            let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
            log_map(&q, &p, &mut a);
            let len = log_map_fast(crate::dim::Const::<4>, &q, &p, &mut b);
            assert_eq!(len, norm(&b));
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (x - y).abs() <= 4.0 * f64::EPSILON * norm(&a),
                    "{a:?} vs {b:?}"
                );
            }
        }
    }

    #[test]
    fn exp_step_all_moves_along_the_projected_step() {
        let mut g = rand::rngs::StdRng::seed_from_u64(24);
        let mut pts: Vec<f64> = (0..5).flat_map(|_| unit(&mut g, 3)).collect();
        let before = pts.clone();
        let step: Vec<f64> = (0..15).map(|_| g.random_range(-0.3..0.3)).collect();
        let longest = exp_step_all(crate::dim::Const::<3>, &mut pts, &step, 0.5);
        let mut most = 0.0f64;
        for j in 0..5 {
            let (p, x) = (&before[j * 3..j * 3 + 3], &step[j * 3..j * 3 + 3]);
            let mut t: Vec<f64> = x.iter().map(|v| 0.5 * v).collect();
            project_tangent(&mut t, p);
            // The closed form of the geodesic: cos|t| p + sin|t| t / |t|.
            let a = norm(&t);
            let want: Vec<f64> = (0..3)
                .map(|q| a.cos() * p[q] + a.sin() * t[q] / a)
                .collect();
            assert!(angle_between(&pts[j * 3..j * 3 + 3], &want) < 1e-15);
            assert!((angle(p, &pts[j * 3..j * 3 + 3]) - a).abs() < 1e-14);
            most = most.max(a);
        }
        assert!((longest - most).abs() < 1e-15);
    }
}
