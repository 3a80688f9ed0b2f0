//! Geometry of the unit sphere `S^d` in `R^(d+1)`: angles, the log and exp
//! maps, slerp.
//!
//! Points are slices of `d + 1` coordinates and are assumed to be unit
//! vectors unless a function says otherwise. Angles are in radians.
//!
//! Angles are computed as `atan2(|p - (p.q) q|, p.q)`, never with `acos`,
//! whose derivative is infinite at 0 and pi and so loses half the digits there.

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
    let c = dot(p, q);
    for ((o, pk), qk) in out.iter_mut().zip(p).zip(q) {
        *o = pk - c * qk;
    }
    let s = norm(out);
    let f = theta_over_sin(s, c);
    out.iter_mut().for_each(|o| *o *= f);
}

/// `theta / sin(theta)` for `theta = atan2(s, c)`, given `s = sin(theta)` and
/// `c = cos(theta)` up to a common positive factor. It is 1 at `s = 0, c > 0`
/// and, as a convention, 0 at the antipode `s = 0, c <= 0` (where the log map
/// has no direction).
#[inline(always)]
pub(crate) fn theta_over_sin(s: f64, c: f64) -> f64 {
    if s > 0.0 {
        s.atan2(c) / s * (s * s + c * c).sqrt()
    } else if c > 0.0 {
        1.0
    } else {
        0.0
    }
}

/// Exponential map at `q`: writes into `out` the point reached by walking
/// from `q` along the tangent vector `v` for `|v|` radians,
/// `exp_q(v) = cos|v| q + sin|v| / |v| v`, renormalised (rounding drifts off
/// the sphere). `v` must be tangent at `q` (`v . q = 0`).
pub fn exp_map(q: &[f64], v: &[f64], out: &mut [f64]) {
    let (cos_a, sinc_a) = cos_sinc(norm(v));
    for ((o, qk), vk) in out.iter_mut().zip(q).zip(v) {
        *o = cos_a * qk + sinc_a * vk;
    }
    normalize(out);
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
}
